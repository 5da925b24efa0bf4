"""What the library guarantees on bad input and failed fits: bad input is a typed error (an
``MCElmapError``) that says what is wrong, straight demonstrations give a straight map, a
failed fit leaves the previous fit whole, and an EM stopped unsettled says so with a
``ConvergenceWarning``."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mcelmap import (
    WEIGHTINGS,
    BallConstraint,
    ConfigurationError,
    Constraint,
    ConstraintError,
    ConvergenceWarning,
    DemonstrationError,
    MCElmap,
    MCElmapError,
    SingularSystemError,
)
from mcelmap.authors import AuthorsMCElmap
from mcelmap.baselines import ALL_METHODS, METHODS, make_method

# ------------------------------------------------------------------------------------------
# Library: bad input and failed fits
# ------------------------------------------------------------------------------------------

# For tests of other guarantees whose fits stop the EM unsettled (the default 10 iterations,
# or MCCB's GMMs of a degenerate space): the ConvergenceWarning saying so is expected there.
UNSETTLED_FITS = pytest.mark.filterwarnings("ignore::mcelmap.ConvergenceWarning")
BASELINES = ("mccb", "lte", "dmp", "promp")  # dmp and promp when movement_primitives is there
_T = np.linspace(0.0, 1.0, 200)
STRAIGHT = {
    "3-D linspace": [np.stack([_T, 2 * _T, -_T], axis=1)],
    "1-D linspace": [np.linspace(-3.0, 5.0, 200)],
    "3 samples": [np.array([[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]])],
    "two parallel lines": [np.stack([_T, _T], axis=1), np.stack([_T, _T + 0.01], axis=1)],
}


def _positions_along(path: np.ndarray, start: np.ndarray, goal: np.ndarray):
    """Each node's position along start -> goal (0 at start, 1 at goal) and its distance
    from that line, both in units of the line's length."""
    length = np.linalg.norm(goal - start)
    offset = (path - start) / length
    along = offset @ ((goal - start) / length)
    return along, np.linalg.norm(offset - along[:, None] * (goal - start) / length, axis=1)


@pytest.mark.filterwarnings("ignore::mcelmap.SingleDemonstrationWarning")
@pytest.mark.parametrize("case", STRAIGHT)
@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_straight_demonstrations_give_a_straight_map(weighting, case):
    # A straight line has a bending energy of 0, up to rounding (1e-30): eq. (calc-mu)
    # divided by it and made mu 1e30, which collapsed the map onto a point or made the
    # M-step singular.
    demos = STRAIGHT[case]
    first = demos[0].reshape(len(demos[0]), -1)
    start, goal = first[0], first[-1]
    model = MCElmap(n_nodes=20, weighting=weighting).fit(demos)
    path = model.reproduce([Constraint(0, start), Constraint(-1, goal)])
    along, off = _positions_along(path, start, goal)
    spread = 0.011  # the two parallel lines are 0.01 apart
    assert off.max() < (spread if len(demos) > 1 else 1e-12)
    assert np.all(np.diff(along) > 0), "the nodes run from start to goal in order"
    assert np.diff(along).max() < 2 * (1 / 19), "no node is more than twice the even spacing"
    if weighting != "authors":  # whose every-iteration smoothing contracts an unpinned map
        along, off = _positions_along(model.nodes_, start, goal)
        assert off.max() < (spread if len(demos) > 1 else 1e-12)
        assert np.ptp(along) > 0.25, "the fitted map spans the line, not a point of it"


@UNSETTLED_FITS
@pytest.mark.filterwarnings("ignore::mcelmap.SingleDemonstrationWarning")  # one demo: untuned
@pytest.mark.parametrize("case", STRAIGHT)
@pytest.mark.parametrize("name", [name for name in METHODS if name in BASELINES])
def test_baselines_on_straight_demonstrations_give_a_straight_path_or_say_why_not(name, case):
    demos = STRAIGHT[case]
    first = demos[0].reshape(len(demos[0]), -1)
    start, goal = first[0], first[-1]
    model = make_method(name, n_nodes=20)
    if name == "mccb" and len(demos) == 1:
        # Its scaling divides by each space's mean cost, which a line's gradient and
        # Laplacian GMRs match to rounding error (the GMM fit itself raised LinAlgError).
        with pytest.raises(DemonstrationError, match=r"gradient GMR to rounding error"):
            model.fit(demos)
        return
    path = model.fit(demos).reproduce([Constraint(0, start), Constraint(-1, goal)])
    along, off = _positions_along(path, start, goal)
    assert off.max() < (0.011 if len(demos) > 1 else 1e-8)  # ProMP holds the line to 1e-9
    assert along[0] == pytest.approx(0.0, abs=1e-12) and along[-1] == pytest.approx(1, abs=0.01)


def test_a_singular_m_step_names_its_actual_cause():
    curve = np.stack([_T, _T**2], axis=1)
    with pytest.raises(SingularSystemError, match=r"w_X = 0 and no constraint pins a node"):
        MCElmap(n_nodes=10, weighting=(0.0, 1.0, 1.0)).fit([curve])
    with pytest.raises(SingularSystemError, match=r"have no samples and lambda = mu = 0") as info:
        MCElmap(n_nodes=100, weighting="cartesian", stretch=0, bend=0).fit([curve[:20]])
    assert "w_X = 0" not in str(info.value)
    # Re-tuned at every iteration, mu grows as the map straightens until the data terms
    # are below the rounding of H.
    line = np.linspace([0.0, 0.0, 0.0], [1.0, 2.0, -1.0], 1000)
    with pytest.raises(SingularSystemError, match=r"outweigh the data terms") as info:
        MCElmap(
            n_nodes=20, weighting="uniform", smoothing_update="every-iteration", tol=0.0
        ).fit([line])
    assert "w_X = 0" not in str(info.value)


@UNSETTLED_FITS
@pytest.mark.parametrize("name", ALL_METHODS)
def test_huge_or_non_finite_coordinates_are_refused_and_the_largest_accepted_fit(name):
    # At 1e200 a squared distance overflows: the map came out all NaN with only overflow
    # warnings. The bound, 1e100, leaves room for the fit's sums of squares times counts.
    curve = np.stack([_T, np.sin(3 * _T)], axis=1)
    demos = [curve, curve + 0.01]
    for value, match in ((1e200, r"value of 1e\+200 at sample 7"), (np.nan, "non-finite")):
        bad = demos[1].copy()
        bad[7, 1] = value
        with pytest.raises(DemonstrationError, match=match):
            make_method(name, n_nodes=20).fit([demos[0], bad])
    largest = [demo * 1e98 for demo in demos]  # up to 1e98 * sin(3) > 1e97
    if name.startswith("promp"):  # the library's EM fails from about 1e10 on, dividing by 0
        with pytest.raises(DemonstrationError, match=r"movement_primitives' EM failed"):
            with np.errstate(divide="ignore", invalid="ignore"):
                make_method("promp/default", n_nodes=20).fit(largest)
        largest = [demo * 1e8 for demo in demos]
    ends = [Constraint(0, largest[0][0]), Constraint(-1, largest[0][-1])]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow on the way
        path = make_method(name, n_nodes=20).fit(largest).reproduce(ends)
    assert np.isfinite(path).all()
    assert np.abs(path).max() == pytest.approx(np.abs(largest[0]).max(), rel=0.1)
    with pytest.raises(ConstraintError, match=r"beyond \+-1e\+100"):
        make_method(name, n_nodes=20).fit(demos).reproduce([Constraint(0, [1e200, 0.0])])


def _fit_with_failing_imitation(model):
    from movement_primitives.dmp import DMP

    def fail(*args, **kwargs):
        raise MCElmapError("imitation failed")

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(DMP, "imitate", fail)
        model.fit([np.linspace([0.0, 0.0, 0.0], [1.0, 2.0, -1.0], 50)])


def _failed_refits():
    """(name, model, good fit, bad fit): each bad fit passes validation and fails later."""
    good = [np.stack([_T, np.sin(3 * _T) + 0.01 * k * _T], axis=1) for k in range(3)]
    ends = [Constraint(0, good[0][0]), Constraint(-1, good[0][-1])]
    line = [np.linspace([0.0, 0.0, 0.0], [1.0, 2.0, -1.0], 1000)]
    yield (
        "mc-elmap, mu grown past the data by M-step 5",
        MCElmap(n_nodes=20, weighting="uniform", smoothing_update="every-iteration",
                max_iter=10, tol=0.0),
        lambda model: model.fit(good),
        lambda model: model.fit(line),
    )
    yield (
        "mc-elmap validated, singular final solve",
        MCElmap(n_nodes=20, stretch=0, bend=0),
        lambda model: model.fit(good),
        lambda model: model.fit([demo[::20] for demo in good]),  # 10 samples, 20 nodes
    )
    yield (
        "authors, first M-step singular",
        AuthorsMCElmap(n_nodes=20, weighting=(0.0, 1.0, 1.0)),
        lambda model: model.fit(good, ends),
        lambda model: model.fit(line),
    )
    yield (
        "mccb, scaling undefined after the GMMs",
        make_method("mccb/default", n_nodes=20),
        lambda model: model.fit(good),
        lambda model: model.fit(line),
    )
    yield (
        "mccb tuned, no setting fits and its own fails",
        make_method("mccb", n_nodes=20),
        lambda model: model.fit(good),
        lambda model: model.fit([*line, line[0] + 0.0]),
    )
    if "dmp" in METHODS:  # nothing after validation fails on its own: make the library fail
        yield (
            "dmp, library imitation fails",
            make_method("dmp/default", n_nodes=20),
            lambda model: model.fit(good),
            _fit_with_failing_imitation,
        )
    if "promp" in METHODS:
        yield (
            "promp, library EM fails",
            make_method("promp/default", n_nodes=20),
            lambda model: model.fit(good),
            lambda model: model.fit([demo * 1e10 for demo in good]),
        )



@UNSETTLED_FITS
@pytest.mark.parametrize(
    ("model", "fit_good", "fit_bad"),
    [pytest.param(*case, id=name) for name, *case in _failed_refits()],
)
def test_a_failed_refit_keeps_the_previous_fit_whole(model, fit_good, fit_bad):
    start, goal = [0.0, 0.1], [1.0, np.sin(3.0)]
    fit_good(model)
    before = model.reproduce([Constraint(0, start), Constraint(-1, goal)])
    state = {key: value for key, value in vars(model).items() if key.endswith("_")}
    with pytest.raises(MCElmapError), np.errstate(divide="ignore", invalid="ignore"):
        fit_bad(model)
    after = model.reproduce([Constraint(0, start), Constraint(-1, goal)])
    assert after.tobytes() == before.tobytes()
    assert {key: value for key, value in vars(model).items() if key.endswith("_")}.keys() == (
        state.keys()
    )
    for key, value in state.items():
        assert getattr(model, key) is value, f"{key} was replaced by the failed fit"


@UNSETTLED_FITS
@pytest.mark.parametrize("name", ALL_METHODS)
def test_one_constraint_not_in_a_list_is_a_constraint_error(name):
    model = make_method(name, n_nodes=20).fit(
        [np.stack([_T, np.sin(3 * _T) + k], 1) for k in (0, 1)]
    )
    with pytest.raises(ConstraintError, match=r"list of constraints, got one Constraint: pass \["):
        model.reproduce(Constraint(0, [0.0, 0.0]))
    with pytest.raises(ConstraintError, match=r"list of constraints or None, got int"):
        model.reproduce(3)


def test_an_em_stopped_unsettled_warns_and_a_settled_one_does_not():
    demos = [np.stack([_T, np.sin(3 * _T) + 0.01 * k * _T], axis=1) for k in range(3)]
    for weighting in ("validated", "cartesian", (0.5, 0.3, 0.2)):
        stopped = r"stopped at max_iter=2 unconverged: .* and \d+ of 600"
        with pytest.warns(ConvergenceWarning, match=stopped):
            model = MCElmap(n_nodes=20, weighting=weighting, max_iter=2).fit(demos)
        assert not model.converged_
        with warnings.catch_warnings():
            warnings.simplefilter("error", ConvergenceWarning)
            model = MCElmap(n_nodes=20, weighting=weighting).fit(demos)
        assert model.converged_ and model.n_iter_ < 30
    with warnings.catch_warnings():  # their EM runs its iterations without a test
        warnings.simplefilter("error", ConvergenceWarning)
        assert not MCElmap(n_nodes=20, weighting="authors").fit(demos).converged_
    with pytest.warns(ConvergenceWarning, match=r"GMM EM of the \w+ space stopped") as record:
        make_method("mccb", n_nodes=20, params={"gmm_max_iter": 2}).fit(demos)
    assert [str(w.message).split()[6] for w in record] == ["position", "gradient", "laplacian"]
    assert issubclass(ConvergenceWarning, UserWarning)


def _bad_calls():
    """(what, call, error type): calls on bad input that raised numpy's or Python's own
    TypeError / ValueError / OverflowError before."""
    from mcelmap import metrics, operators

    curve = np.stack([_T, np.sin(3 * _T)], axis=1)
    demos = [curve, curve + 0.01]

    def fit_with(*constraints):
        return MCElmap(n_nodes=20, weighting="cartesian").fit(demos, list(constraints))

    def mccb():
        return make_method("mccb/default", n_nodes=20).fit(demos)

    yield "dims=1", lambda: fit_with(Constraint(0, [0.0], dims=1)), ConstraintError
    yield "dims=(0.5,)", lambda: fit_with(Constraint(0, [0.0], dims=(0.5,))), ConstraintError
    yield "radius='wide'", lambda: fit_with(BallConstraint(3, [0, 0], "wide")), ConstraintError
    for key, value in (
        ("stretch", None),
        ("bend_gain", "2"),
        ("stretch_gain", [1.0, 2.0]),
        ("coordinate_scale", np.array(["per-node", "as-printed"])),
        ("smoothing_update", ["initial"]),
        ("weighting", {"w_X": 1.0}),
        ("init", object()),
    ):
        model = MCElmap(n_nodes=20, **{"weighting": "cartesian", key: value})
        yield f"MCElmap({key}={value!r})", lambda model=model: model.fit(demos), ConfigurationError
    yield "make_method(array)", lambda: make_method(np.array(["lte"])), ConfigurationError
    yield "make_method(params=[1])", lambda: make_method("lte", params=[1]), ConfigurationError
    yield "MCCB.costs('path')", lambda: mccb().costs("path"), DemonstrationError
    yield "MCCB.quadratic_form([1, 2])", lambda: mccb().quadratic_form([1, 2]), ConfigurationError
    yield "edge_matrix(None)", lambda: operators.edge_matrix(None), MCElmapError
    yield "laplacian_matrix(nan)", lambda: operators.laplacian_matrix(np.nan), MCElmapError
    yield "frechet('ab', curve)", lambda: metrics.frechet("ab", curve), metrics.MetricInputError


@pytest.mark.parametrize(
    ("call", "error"), [pytest.param(call, error, id=what) for what, call, error in _bad_calls()]
)
def test_bad_input_raises_a_library_error(call, error):
    assert issubclass(error, MCElmapError)
    with pytest.raises(error):
        call()


def test_every_exception_class_is_a_library_error_and_odd_valid_input_no_error():
    import importlib
    import inspect
    import pkgutil

    import mcelmap

    for module in pkgutil.walk_packages(mcelmap.__path__, "mcelmap."):
        for _, cls in inspect.getmembers(importlib.import_module(module.name), inspect.isclass):
            ours = cls.__module__.startswith("mcelmap")
            if ours and issubclass(cls, Exception) and not issubclass(cls, Warning):
                assert issubclass(cls, MCElmapError), f"{cls.__module__}.{cls.__name__}"
    # An explicit weighting may be an array: no element-wise == with the weighting names.
    model = MCElmap(n_nodes=20, weighting=np.array([0.5, 0.3, 0.2]), max_iter=100)
    assert model.fit([np.stack([_T, np.sin(3 * _T)], axis=1)]).converged_
    # dt**3 overflowed for dt > 5.6e102 (OverflowError); the jerk is 0 to double precision.
    from mcelmap.metrics import jerk

    assert jerk(np.stack([_T, _T**3], axis=1), dt=1e200) == 0.0
