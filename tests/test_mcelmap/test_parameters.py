"""Declared parameters (mcelmap.parameters): the constraint types, every class's declaration,
the check in ``fit``, and ``check_method_params`` checking them without building a model."""

from __future__ import annotations

import functools
import inspect
import sys
import types
from numbers import Integral, Real

import numpy as np
import pytest
from synthetic import random_demos

from mcelmap import ConfigurationError, MCElmap
from mcelmap.authors import AuthorsMCElmap
from mcelmap.baselines import (
    ALL_METHODS,
    MOVEMENT_PRIMITIVES_AVAILABLE,
    check_method_params,
    make_method,
)
from mcelmap.baselines import _method_class as method_class
from mcelmap.baselines.lte import LTE
from mcelmap.baselines.mccb import MCCB
from mcelmap.parameters import (
    Array,
    Boolean,
    Interval,
    Options,
    PositiveReals,
    WeightTriple,
    declared_constraints,
    parameter_problem,
)

CLASSES = [MCElmap, AuthorsMCElmap, MCCB, LTE]
if MOVEMENT_PRIMITIVES_AVAILABLE:
    from mcelmap.baselines.dmp import DMP
    from mcelmap.baselines.promp import ProMP

    CLASSES += [DMP, ProMP]

DEMOS = random_demos(np.random.default_rng(0), 2, 40, 2)


def numeric_parameters(cls: type) -> list[str]:
    """The parameters of ``cls`` that an integer or real interval admits."""
    return [
        name
        for name, constraints in declared_constraints(cls).items()
        if any(isinstance(c, Interval) for c in constraints)
    ]


# ------------------------------------------------------------------ the constraint types
@pytest.mark.parametrize(
    ("closed", "inside"),
    [("left", [0, 0.5]), ("right", [0.5, 1]), ("both", [0, 0.5, 1]), ("neither", [0.5])],
)
def test_interval_bounds_are_open_or_closed(closed, inside):
    interval = Interval(Real, 0, 1, closed=closed)
    for value in (0, 0.5, 1):
        assert interval.is_satisfied_by(value) is (value in inside)
    assert not interval.is_satisfied_by(-0.1) and not interval.is_satisfied_by(1.1)


def test_bool_is_never_an_integer_or_a_real():
    for kind in (Integral, Real):
        interval = Interval(kind, None, None, closed="neither")
        for value in (True, False, np.bool_(True)):
            assert not interval.is_satisfied_by(value)
    assert Interval(Integral, 1, None, closed="left").is_satisfied_by(np.int64(3))
    assert Interval(Real, 0, None, closed="neither").is_satisfied_by(np.float32(0.5))
    assert Interval(Real, 0, None, closed="neither").is_satisfied_by(2)  # an int is a real
    assert not Interval(Integral, 0, None, closed="left").is_satisfied_by(2.0)
    assert not WeightTriple().is_satisfied_by((True, False, False))
    assert not PositiveReals().is_satisfied_by([True])
    assert Boolean().is_satisfied_by(np.bool_(False)) and not Boolean().is_satisfied_by(1)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, 10**400, "1.0", None, [1.0]])
def test_a_real_interval_takes_only_finite_real_numbers(value):
    assert not Interval(Real, None, None, closed="neither").is_satisfied_by(value)


def test_options_weights_sequences_and_arrays():
    options = Options(("mean", "first"), deprecated=("old",))
    assert options.is_satisfied_by("first") and options.is_satisfied_by("old")
    assert not options.is_satisfied_by("random") and not options.is_satisfied_by(["mean"])
    assert not options.is_satisfied_by(np.array(["mean", "first"]))
    assert str(options) == "one of ('mean', 'first')" and str(Options(("auto",))) == "'auto'"
    triple = WeightTriple()
    assert triple.is_satisfied_by((1, 0, 0)) and triple.is_satisfied_by(np.array([0.2, 0.3, 0.5]))
    for bad in ((1.0, -1.0, 0.0), (0, 0, 0), (1.0, 1.0), ("a", "b", "c"), {"w_X": 1.0}, "abc"):
        assert not triple.is_satisfied_by(bad)
    assert PositiveReals().is_satisfied_by((0.1, 1)) and not PositiveReals().is_satisfied_by(())
    assert not PositiveReals().is_satisfied_by([[1.0]]) and not PositiveReals().is_satisfied_by(0.1)
    assert Array().is_satisfied_by(np.zeros((3, 2))) and not Array().is_satisfied_by(object())


def test_the_message_names_the_parameter_what_it_may_be_and_the_value():
    constraints = [None, Interval(Real, 0, 1, closed="neither")]
    assert parameter_problem("alpha_tol", 0.5, constraints) is None
    assert parameter_problem("alpha_tol", None, constraints) is None
    assert parameter_problem("alpha_tol", 2.0, constraints) == (
        "alpha_tol must be None or a number in (0, 1), got 2.0"
    )
    integer = [Interval(Integral, 3, None, closed="left")]
    assert parameter_problem("n_nodes", 2, integer) == "n_nodes must be an integer >= 3, got 2"
    dt = [Interval(Real, 0, 0.1, closed="right")]
    assert parameter_problem("dt", 1.0, dt) == "dt must be a number in (0, 0.1], got 1.0"


# ------------------------------------------------------------------ every class declares
@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_constructor_parameter_is_declared(cls):
    declared = declared_constraints(cls)
    assert declared is not None
    assert list(declared) == [p for p in inspect.signature(cls).parameters]


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_the_defaults_satisfy_the_declaration(cls):
    model = cls()
    for name, constraints in declared_constraints(cls).items():
        assert parameter_problem(name, getattr(model, name), constraints) is None, name


@pytest.mark.parametrize(
    ("cls", "name"),
    [(cls, name) for cls in CLASSES for name in numeric_parameters(cls)],
    ids=lambda x: x if isinstance(x, str) else x.__name__,
)
def test_fit_rejects_a_bool_for_every_integer_and_real_parameter(cls, name):
    with pytest.raises(ConfigurationError, match=rf"^{name} must be .*, got True$"):
        cls(**{name: True}).fit(DEMOS)


def test_mcelmap_rejects_the_bools_it_used_to_take():
    for name in ("max_iter", "stretch_gain", "bend_gain", "n_nodes", "alpha_divisions"):
        with pytest.raises(ConfigurationError, match=name):
            MCElmap(**{"n_nodes": 10, name: True}).fit(DEMOS)


# ------------------------------------------------------------------ check_method_params
@pytest.fixture
def nothing_is_built_or_fitted(monkeypatch):
    """Every method class's constructor and fit raise if called (signatures kept)."""
    classes = {method_class(name)[0] for name in ALL_METHODS}
    for cls in classes:
        for attribute in ("__init__", "fit"):
            original = getattr(cls, attribute)

            @functools.wraps(original)
            def refuse(*args, _name=f"{cls.__name__}.{attribute}", **kwargs):
                raise AssertionError(f"check_method_params called {_name}")

            monkeypatch.setattr(cls, attribute, refuse)


@pytest.mark.parametrize("name", ALL_METHODS)
def test_check_method_params_builds_and_fits_nothing(name, nothing_is_built_or_fitted):
    kwargs = check_method_params(name, {"n_nodes": 12})
    assert kwargs["n_nodes"] == 12
    cls, preset = method_class(name)
    assert kwargs.items() >= preset.items()
    with pytest.raises(ConfigurationError, match=rf"{name}: bad value n_nodes=True"):
        check_method_params(name, {"n_nodes": True})


@pytest.mark.parametrize(
    ("name", "key"),
    [(name, key) for name in ALL_METHODS for key in numeric_parameters(method_class(name)[0])],
)
def test_check_method_params_rejects_a_bool_for_every_numeric_parameter(name, key):
    with pytest.raises(ConfigurationError) as info:
        check_method_params(name, {key: True})
    message = str(info.value)
    assert message.startswith(f"{name}: bad value {key}=True: {key} must be ")
    assert "allowed parameters: " in message


@pytest.mark.parametrize("name", ALL_METHODS)
def test_check_method_params_agrees_with_fit(name):
    """What check_method_params rejects, fit rejects with the same words."""
    cls, _ = method_class(name)
    key = numeric_parameters(cls)[0]
    with pytest.raises(ConfigurationError) as checked:
        check_method_params(name, {key: -1})
    with pytest.raises(ConfigurationError) as fitted:
        make_method(name, params={key: -1}).fit(DEMOS)
    assert str(fitted.value) in str(checked.value)


def test_the_node_count_and_seed_arguments_are_checked_too():
    with pytest.raises(ConfigurationError, match="bad value n_nodes=2"):
        check_method_params("lte", n_nodes=2)
    with pytest.raises(ConfigurationError, match="bad value seed=-1"):
        check_method_params("mccb", seed=-1)
    assert "seed" not in check_method_params("lte", seed=-1)  # LTE takes no seed


class _Required:
    """A plug-in without declarations whose constructor needs ``width``."""

    def __init__(self, width, n_nodes=100):
        self.width, self.n_nodes = width, n_nodes

    def fit(self, demos):
        return self

    def reproduce(self, constraints):
        return np.zeros((self.n_nodes, 2))


class _Declared(_Required):
    """A plug-in that declares its parameters."""

    _parameter_constraints = {
        "width": [Interval(Real, 0, None, closed="neither")],
        "n_nodes": [Interval(Integral, 2, None, closed="left")],
    }


@pytest.fixture
def plugins(monkeypatch):
    module = types.ModuleType("fake_plugins")
    module.Required, module.Declared = _Required, _Declared
    monkeypatch.setitem(sys.modules, "fake_plugins", module)


def test_a_plug_in_without_declarations_is_checked_by_its_signature(plugins):
    assert check_method_params("fake_plugins:Required", {"width": "any"}) == {
        "n_nodes": 100,
        "width": "any",
    }
    with pytest.raises(ConfigurationError, match="do not fit its constructor.*width"):
        check_method_params("fake_plugins:Required")


def test_a_plug_in_with_declarations_is_checked_by_them(plugins):
    assert check_method_params("fake_plugins:Declared", {"width": 2.0}, n_nodes=5) == {
        "n_nodes": 5,
        "width": 2.0,
    }
    with pytest.raises(ConfigurationError, match="bad value width=0"):
        check_method_params("fake_plugins:Declared", {"width": 0})
