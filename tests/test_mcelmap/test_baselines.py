"""The baselines' registry (mcelmap.baselines): names, make_method, and every method behind the
PathMethod interface on LASA and on random problems."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from synthetic import assert_holds, dmp_goal_tolerance, random_demos

from mcelmap import (
    BallConstraint,
    BoxConstraint,
    ConfigurationError,
    Constraint,
    ConstraintError,
    ConvergenceWarning,
    DemonstrationError,
    MCElmap,
    NotFittedError,
    WorkspaceBounds,
)
from mcelmap.baselines import (
    ALL_METHODS,
    METHODS,
    MOVEMENT_PRIMITIVES_AVAILABLE,
    TUNED_METHODS,
    PathMethod,
    check_method_params,
    make_method,
    method_parameters,
)
from mcelmap.lasa import paper_constraints

N_NODES = 100
ELMAP_METHODS = ("mc-elmap", "mc-elmap/paper-alpha", "authors", "beta-only", "uniform", "cartesian")
BASELINES = tuple(m for m in METHODS if m not in ELMAP_METHODS)
# Methods that take pins of any node (via-points) and of some dimensions only.
VIA_METHODS = tuple(m for m in METHODS if m != "dmp")


def test_methods_are_listed_in_order():
    assert METHODS[:8] == (*ELMAP_METHODS, "mccb", "lte")
    assert METHODS[8:] == (("dmp", "promp") if MOVEMENT_PRIMITIVES_AVAILABLE else ())


@pytest.mark.parametrize("name", METHODS)
def test_make_method_gives_an_unfitted_path_method(name):
    model = make_method(name, n_nodes=40)
    assert isinstance(model, PathMethod)
    assert model.n_nodes == 40


def test_elmap_names_map_to_the_library_weightings():
    expected = {
        "mc-elmap": ("validated", "per-node"),
        "mc-elmap/paper-alpha": ("auto", "as-printed"),
        "authors": ("authors", "per-node"),
        "beta-only": ("beta-only", "as-printed"),
        "uniform": ("uniform", "as-printed"),
        "cartesian": ("cartesian", "per-node"),
    }
    for name, (weighting, scale) in expected.items():
        model = make_method(name)
        model = getattr(model, "estimator", model)  # cartesian and uniform are tuned
        assert type(model) is MCElmap and model.weighting == weighting
        assert model.coordinate_scale == scale


@pytest.mark.parametrize("name", ["nope", "MCCB", "", None, 3])
def test_unknown_method_names_the_valid_ones(name):
    with pytest.raises(
        ConfigurationError, match="valid methods: mc-elmap, mc-elmap/paper-alpha"
    ) as info:
        make_method(name)
    assert all(m in str(info.value) for m in METHODS)


@pytest.mark.parametrize("name", METHODS)
def test_lasa_reproduction_holds_the_paper_constraints(name, fitted, nshape):
    constraints = paper_constraints(nshape)
    path = fitted(name).reproduce(constraints)
    assert path.shape == (N_NODES, 2) and path.dtype == np.float64
    assert np.isfinite(path).all()
    if name == "dmp":
        assert_holds(path, constraints[:1])
        assert_holds(path, constraints[1:], tol=dmp_goal_tolerance(nshape))
    else:
        assert_holds(path, constraints)


@pytest.mark.parametrize("name", VIA_METHODS)
def test_lasa_via_point_and_partial_pins_hold(name, fitted, nshape):
    constraints = [
        *paper_constraints(nshape),
        Constraint(50, nshape[3][480] + 1.0),
        Constraint(20, [nshape[1][200, 0] - 2.0], dims=(0,)),
        Constraint(-10, [nshape[2][900, 1]], dims=(1,)),
    ]
    path = fitted(name).reproduce(constraints)
    assert path.shape == (N_NODES, 2) and np.isfinite(path).all()
    assert_holds(path, constraints)


@pytest.mark.parametrize("name", METHODS)
def test_refit_is_bitwise_deterministic(name, fitted, nshape):
    constraints = paper_constraints(nshape)
    again = make_method(name, n_nodes=N_NODES).fit(nshape).reproduce(constraints)
    assert np.array_equal(again, fitted(name).reproduce(constraints))
    # Reproducing does not change the fitted model.
    assert np.array_equal(again, fitted(name).reproduce(constraints))


@pytest.mark.parametrize("name", METHODS)
def test_three_dimensional_random_problem(name):
    if name.startswith("beta-only"):
        # beta-only re-scales its weights by the betas at every M-step, which can cycle: on
        # this random problem its nodes still move 2 % of the spread at M-step 100.
        warnings.simplefilter("ignore", ConvergenceWarning)
    rng = np.random.default_rng(7)
    demos = random_demos(rng, n_demos=4, length=150, dims=3)
    start, goal = demos[0][0] + 0.1, demos[1][-1] - 0.1
    constraints = [Constraint(0, start), Constraint(-1, goal)]
    path = make_method(name, n_nodes=60).fit(demos).reproduce(constraints)
    assert path.shape == (60, 3) and np.isfinite(path).all()
    if name == "dmp":
        assert_holds(path, constraints[:1])
        assert_holds(path, constraints[1:], tol=dmp_goal_tolerance(demos, relative=5e-2))
    else:
        assert_holds(path, constraints)
    if name in VIA_METHODS:
        via = [*constraints, Constraint(30, demos[2][75]), Constraint(45, [0.5], dims=(2,))]
        assert_holds(make_method(name, n_nodes=60).fit(demos).reproduce(via), via)


@pytest.mark.parametrize("name", METHODS)
def test_bad_demonstrations_raise_demonstration_error(name):
    method = make_method(name, n_nodes=20)
    good = np.cumsum(np.ones((30, 2)), axis=0)
    nan = good.copy()
    nan[4, 1] = np.nan
    for demos in ([], [nan], [good, good[:, :1]], [good[:2]], "abc"):
        with pytest.raises(DemonstrationError):
            method.fit(demos)


@pytest.mark.parametrize("name", BASELINES)
def test_reproduce_before_fit_raises_not_fitted(name):
    with pytest.raises(NotFittedError, match="not fitted"):
        make_method(name).reproduce([Constraint(0, [0.0, 0.0])])


@pytest.mark.parametrize("name", BASELINES)
@pytest.mark.parametrize(
    "constraint",
    [
        BallConstraint(10, [0.0, 0.0], radius=1.0),
        BoxConstraint(10, [0.0, 0.0], half_width=1.0),
        WorkspaceBounds([-1.0, -1.0], [1.0, 1.0]),
        "start",
    ],
)
def test_baselines_reject_other_constraint_kinds_by_class(name, constraint, fitted, nshape):
    with pytest.raises(ConstraintError, match=type(constraint).__name__):
        fitted(name).reproduce([*paper_constraints(nshape), constraint])


@pytest.mark.parametrize("name", BASELINES)
def test_baselines_reject_bad_pins(name, fitted):
    model = fitted(name)
    for bad in (
        Constraint(N_NODES, [0.0, 0.0]),  # out of range
        Constraint(0, [0.0, 0.0, 0.0]),  # wrong dimension
        Constraint(0, [np.inf, 0.0]),  # not finite
        Constraint(0, [0.0], dims=(5,)),  # no such dimension
    ):
        with pytest.raises(ConstraintError):
            model.reproduce([bad])
    with pytest.raises(ConstraintError, match="already pinned"):
        model.reproduce([Constraint(0, [0.0, 0.0]), Constraint(0, [1.0, 0.0])])


def test_per_node_variants_are_mc_elmap_with_rescaled_coordinates():
    from mcelmap import MCElmap
    from mcelmap.baselines import ALL_METHODS, PER_NODE_METHODS, UNTUNED_METHODS

    assert ALL_METHODS == (*METHODS, *PER_NODE_METHODS, *UNTUNED_METHODS)
    for name in PER_NODE_METHODS:
        model = make_method(f"{name}/default" if name in TUNED_METHODS else name, n_nodes=20)
        assert isinstance(model, MCElmap) and model.coordinate_scale == "per-node"
    assert make_method("beta-only/per-node").weighting == "beta-only"


def test_seed_reaches_mccb_only():
    assert make_method("mccb", seed=7).estimator.seed == 7
    assert not hasattr(make_method("lte", seed=7), "seed")


# ---------------------------------------------------------------------- make_method(params=...)
def test_params_override_the_preset_the_node_count_and_the_seed():
    model = make_method("cartesian/default", n_nodes=50,
                        params={"weighting": "uniform", "n_nodes": 150})  # fmt: skip
    assert isinstance(model, MCElmap)
    assert (model.weighting, model.n_nodes) == ("uniform", 150)
    # Both gains given: nothing is left to tune.
    per_node = make_method("uniform/per-node", params={"stretch_gain": 1, "bend_gain": 1})
    assert (per_node.coordinate_scale, per_node.stretch_gain) == ("per-node", 1)
    assert make_method("mccb/default", seed=3).seed == 3
    assert make_method("mccb", seed=3, params={"seed": 5, "n_components": 2}).n_components == 2
    assert make_method("mccb", seed=3, params={"seed": 5}).estimator.seed == 5


@pytest.mark.parametrize("name", ALL_METHODS)
def test_every_method_takes_its_class_parameters(name):
    allowed = method_parameters(name)
    assert "n_nodes" in allowed and "self" not in allowed
    assert make_method(name, params={"n_nodes": 7}).n_nodes == 7


def test_unknown_key_names_the_key_and_the_allowed_ones():
    with pytest.raises(ConfigurationError) as info:
        make_method("lte", params={"stretch_gain": 1})
    assert "lte" in str(info.value) and "'stretch_gain'" in str(info.value)
    assert "allowed: n_nodes" in str(info.value)


@pytest.mark.parametrize(
    ("name", "params", "key"),
    [
        ("mc-elmap", {"stretch_gain": -1}, "stretch_gain"),
        ("mc-elmap", {"n_nodes": 150, "stretch_gain": "abc"}, "stretch_gain"),  # TypeError inside
        ("mc-elmap", {"weighting": "best"}, "weighting"),
        ("mccb", {"n_components": 0}, "n_components"),
        ("lte", {"n_nodes": 2}, "n_nodes"),  # LTE checks in fit: a probe fit catches it
        ("promp", {"n_iter": 0}, "n_iter"),
        ("dmp", {"dt": 1.0}, "dt"),
    ],
)
def test_bad_value_is_caught_before_fit_and_names_the_key(name, params, key):
    if name not in ALL_METHODS:
        pytest.skip(f"{name} is not installed")
    with pytest.raises(ConfigurationError) as info:
        check_method_params(name, params)
    message = str(info.value)
    assert f"bad value {key}=" in message and "allowed parameters: " in message
    assert "n_nodes" in message.split("allowed parameters: ")[1]


def test_good_values_pass_the_check_and_come_back_as_the_constructor_arguments():
    kwargs = check_method_params("mc-elmap", {"weighting": (1, 0, 0), "n_nodes": 150})
    assert kwargs == {"n_nodes": 150, "weighting": (1, 0, 0)}
    assert check_method_params("lte", {"n_nodes": 30}) == {"n_nodes": 30}
    assert check_method_params("cartesian", n_nodes=40) == {
        "n_nodes": 40, "weighting": "cartesian", "tune_gain": True
    }
    assert check_method_params("cartesian/default", n_nodes=40) == {
        "n_nodes": 40, "weighting": "cartesian"
    }
    assert check_method_params("mccb", seed=3) == {"n_nodes": 100, "seed": 3}
