"""Property-based checks of the library's inputs (Hypothesis): demonstrations and constraint
points of random shapes, dtypes and values (NaN, inf, complex, object, strings, booleans) given
to ``fit`` / ``reproduce`` of MCElmap, AuthorsMCElmap and every baseline.  Every bad input is
an :class:`~mcelmap.MCElmapError` whose message names the argument, never another exception
type; whatever is accepted gives a finite path."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from mcelmap import Constraint, MCElmap, MCElmapError
from mcelmap.authors import AuthorsMCElmap
from mcelmap.baselines import ALL_METHODS, METHODS, make_method
from mcelmap.errors import ConstraintError, DemonstrationError

N_NODES = 12
#: The methods whose fit takes milliseconds (the others: seconds, in the slow tests).
CHEAP = tuple(m for m in ALL_METHODS if m not in ("mccb", "dmp", "promp"))
HEAVY = tuple(m for m in METHODS if m in ("mccb", "dmp", "promp"))
_T = np.linspace(0.0, 1.0, 25)
GOOD = [np.c_[_T, np.sin(3 * _T) + 0.01 * k] for k in range(3)]
PINS = [Constraint(0, [0.0, 0.0]), Constraint(-1, [1.0, 0.15])]

BAD_DTYPES = st.sampled_from([np.complex128, np.complex64, object, "U4", np.bool_])
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
NON_FINITE = st.sampled_from([np.nan, np.inf, -np.inf])


def bad_array(draw, shape: tuple[int, ...]) -> np.ndarray:
    """An array of ``shape`` of a dtype the library refuses."""
    dtype = draw(BAD_DTYPES)
    size = int(np.prod(shape))
    if dtype is object:
        anything = st.one_of(ANY_FLOAT, st.none(), st.text(max_size=2))
        values = draw(st.lists(anything, min_size=size, max_size=size))
        array = np.empty(size, dtype=object)
        array[:] = values
        return array.reshape(shape)
    if dtype == "U4":
        return draw(hnp.arrays("U4", shape))
    if np.dtype(dtype).kind == "c":
        return draw(hnp.arrays(dtype, shape, elements=st.complex_numbers(
            allow_nan=True, allow_infinity=True, width=np.dtype(dtype).itemsize * 8)))  # fmt: skip
    return draw(hnp.arrays(dtype, shape))


@st.composite
def bad_demonstrations(draw):
    """Good demonstrations with one spoiled: a refused dtype, a non-finite value, a wrong
    shape or too few samples, or a container that is not a list of arrays."""
    demos = [d.copy() for d in GOOD]
    i = draw(st.integers(0, len(demos) - 1))
    how = draw(st.sampled_from(["dtype", "non-finite", "shape", "short", "container"]))
    if how == "dtype":
        demos[i] = bad_array(draw, draw(st.sampled_from([demos[i].shape, (25,), (25, 3)])))
    elif how == "non-finite":
        demo = demos[i].copy()
        demo[draw(st.integers(0, 24)), draw(st.integers(0, 1))] = draw(NON_FINITE)
        demos[i] = demo if draw(st.booleans()) else demo.tolist()
    elif how == "shape":
        demos[i] = draw(hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=4,
                                                                  max_side=4)))  # fmt: skip
        if demos[i].ndim in (1, 2) and demos[i].shape[0] >= 3 and i == 0:
            demos[i] = np.zeros((5, 7))  # an acceptable shape for the first: d mismatch then
        elif demos[i].ndim == 2 and demos[i].shape[0] >= 3 and demos[i].shape[1] == 2:
            demos[i] = np.zeros((2, 2))
        elif demos[i].ndim == 1 and demos[i].shape[0] >= 3:
            demos[i] = np.zeros((1, 2))
    elif how == "short":
        demos[i] = demos[i][: draw(st.integers(0, 2))]
    else:
        return draw(st.sampled_from([[], None, 3.0, "demo", np.zeros(4), np.zeros((2, 2, 2, 2))]))
    return demos


@st.composite
def bad_points(draw):
    """A constraint point the library refuses: a refused dtype, non-finite, wrong size."""
    how = draw(st.sampled_from(["dtype", "non-finite", "size"]))
    if how == "dtype":
        return bad_array(draw, draw(st.sampled_from([(2,), (1,), ()])))
    if how == "non-finite":
        point = [0.5, 0.5]
        point[draw(st.integers(0, 1))] = draw(NON_FINITE)
        return point
    return draw(hnp.arrays(np.float64, st.sampled_from([(0,), (3,), (2, 2), (5,)])))


def fitter(name: str):
    if name == "AuthorsMCElmap":
        return AuthorsMCElmap(n_nodes=N_NODES)
    if name == "MCElmap":
        return MCElmap(n_nodes=N_NODES, max_iter=3)
    return make_method(name, n_nodes=N_NODES)


def check_refused(call, argument: str):
    """``call()`` raises an MCElmapError naming ``argument`` (and nothing else)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", np.exceptions.ComplexWarning)  # no silent cast
        warnings.simplefilter("ignore", UserWarning)
        try:
            call()
        except MCElmapError as exc:
            assert argument in str(exc).lower(), str(exc)
            return exc
    raise AssertionError(f"accepted a bad {argument}")


_FITTED: dict[str, object] = {}


def fitted(name: str):
    if name not in _FITTED:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _FITTED[name] = fitter(name).fit(GOOD)
    return _FITTED[name]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(demos=bad_demonstrations(),
       name=st.sampled_from(("MCElmap", "AuthorsMCElmap", *ALL_METHODS)))  # fmt: skip
def test_bad_demonstrations_are_an_mcelmap_error_naming_them(demos, name):
    exc = check_refused(lambda: fitter(name).fit(demos), "demonstration")
    assert isinstance(exc, DemonstrationError)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(point=bad_points(), index=st.sampled_from([0, -1, 5]), name=st.sampled_from(CHEAP))
def test_bad_constraint_points_are_an_mcelmap_error_naming_them(point, index, name):
    model = fitted(name)
    exc = check_refused(lambda: model.reproduce([Constraint(index, point)]), "constraint")
    assert isinstance(exc, ConstraintError)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(point=bad_points())
def test_bad_constraint_points_inside_the_fit_are_refused(point):
    for make in (lambda: MCElmap(n_nodes=N_NODES, max_iter=2),
                 lambda: AuthorsMCElmap(n_nodes=N_NODES)):  # fmt: skip
        check_refused(lambda make=make: make().fit(GOOD, [Constraint(0, point)]), "constraint")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    scale=st.sampled_from([1e-6, 1.0, 1e3, 1e6]),
    offset=st.floats(-1e6, 1e6),
    dtype=st.sampled_from([np.float64, np.float32, np.int64]),
    name=st.sampled_from(CHEAP),
)
def test_accepted_demonstrations_give_a_finite_path(scale, offset, dtype, name):
    demos = [(d * scale + offset).astype(dtype) for d in GOOD]
    start, end = demos[0][0].astype(float), demos[0][-1].astype(float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        try:
            path = fitter(name).fit(demos).reproduce([Constraint(0, start), Constraint(-1, end)])
        except MCElmapError as exc:  # e.g. integer demonstrations that collapse to a point
            assert str(exc), exc
            return
    assert path.shape == (N_NODES, 2) and np.isfinite(path).all()


@pytest.mark.slow
@pytest.mark.parametrize("name", HEAVY)
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(point=bad_points(), index=st.sampled_from([0, -1]))
def test_the_heavy_baselines_refuse_bad_constraint_points(name, point, index):
    model = fitted(name)
    check_refused(lambda: model.reproduce([Constraint(index, point)]), "constraint")


@pytest.mark.parametrize(
    ("value", "found"),
    [
        (np.array([[1 + 1j, 2], [3, 4], [5, 6]]), "complex"),
        (np.array([[1.0, 2], [3, 4], [5, 6]], dtype=object), "object"),
        ([["1.5", "2"], ["3", "4"], ["5", "6"]], "string"),
        (np.ones((3, 2), dtype=bool), "boolean"),
    ],
)
def test_the_message_says_what_was_refused(value, found):
    with pytest.raises(DemonstrationError, match=f"demonstration 1 .*{found} values"):
        MCElmap(n_nodes=N_NODES).fit([GOOD[0], value])
    with pytest.raises(ConstraintError, match=f"constraint 0 .*point .*{found} values"):
        fitted("cartesian").reproduce([Constraint(0, np.asarray(value)[0])])
