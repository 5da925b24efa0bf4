"""The held-out tuner (mcelmap.tuner) and the baselines' grids."""

from __future__ import annotations

import warnings
from numbers import Real

import numpy as np
import pytest

from mcelmap import Constraint, MCElmap
from mcelmap.baselines import (
    ALL_METHODS,
    TUNED_METHODS,
    UNTUNED_METHODS,
    check_method_params,
    make_method,
    tuning_grid,
)
from mcelmap.demonstrations import resample
from mcelmap.errors import ConfigurationError, NotFittedError
from mcelmap.metrics import jerk
from mcelmap.parameters import Interval
from mcelmap.tuner import (
    HeldOutTuned,
    check_grid,
    folds,
    grid_settings,
    sample_agreement,
    tune,
    without,
)
from mcelmap.validation import SingleDemonstrationWarning

N_NODES = 50


def arc(amplitude: float, offset: float = 0.0, n: int = 120) -> np.ndarray:
    """(n, 2) a half-sine bump of ``amplitude`` over [0, 1], lifted by ``offset``."""
    s = np.linspace(0.0, 1.0, n)
    return np.stack([s, offset + amplitude * np.sin(np.pi * s)], axis=1)


class ScaledMean:
    """A toy method with a known best setting: the demonstrations' mean deviation from their
    chord, times ``gain``, added to the chord between the pins. ``fit_calls`` counts fits."""

    _parameter_constraints = {"gain": [Interval(Real, 0, None, closed="left")],
                              "lift": [Interval(Real, 0, None, closed="left")]}  # fmt: skip
    _reproduce_parameters = ("lift",)
    fit_calls = 0

    def __init__(self, n_nodes: int = N_NODES, gain: float = 1.0, lift: float = 0.0) -> None:
        self.n_nodes, self.gain, self.lift = n_nodes, gain, lift

    def fit(self, demos):
        if self.gain > 5:
            raise ConfigurationError("gain > 5 cannot be fitted")  # a candidate that fails
        type(self).fit_calls += 1
        paths = np.stack([resample(d, self.n_nodes) for d in demos])
        chords = np.linspace(paths[:, 0], paths[:, -1], self.n_nodes, axis=1)
        self.deviation_ = (paths - chords).mean(axis=0)
        return self

    def reproduce(self, constraints):
        start, goal = (np.asarray(c.point, dtype=float) for c in constraints)
        chord = np.linspace(start, goal, self.n_nodes)
        return chord + self.gain * self.deviation_ + [0.0, self.lift]


@pytest.fixture
def arcs():
    # Five demonstrations of one shape at different heights: the shape is learnt exactly by
    # gain 1, and any gain scales its bump away from the held-out one.
    return [arc(0.2, offset) for offset in (0.0, 0.1, -0.1, 0.3, 0.05)]


def test_the_tuner_finds_the_known_best_setting(arcs):
    result = tune(ScaledMean(), {"gain": (0.0, 0.5, 1.0, 2.0)}, arcs, n_nodes=N_NODES)
    assert result.params == {"gain": 1.0}
    scores = dict((s["gain"], score) for s, score in result.scores)
    # Only the nodes' spacing (1/49) parts the held-out samples from the best reproduction.
    assert scores[1.0] < 0.01 < scores[0.5] < scores[0.0]
    assert scores[2.0] > scores[1.0]


def test_the_first_of_equal_scores_wins(arcs):
    result = tune(ScaledMean(), {"lift": (0.0, 0.0), "gain": (1.0,)}, arcs, n_nodes=N_NODES)
    assert result.scores[0][1] == result.scores[1][1]
    assert result.params == {"lift": 0.0, "gain": 1.0}


def test_reproduce_only_parameters_do_not_refit(arcs):
    ScaledMean.fit_calls = 0
    result = tune(ScaledMean(), {"gain": (0.5, 1.0), "lift": (0.0, 0.1, 0.2)}, arcs, N_NODES)
    n_folds = len(folds(len(arcs)))
    assert result.n_fits == ScaledMean.fit_calls == 2 * n_folds  # not 6 x folds
    assert result.params == {"gain": 1.0, "lift": 0.0}


def test_a_setting_that_cannot_fit_is_out(arcs):
    result = tune(ScaledMean(), {"gain": (10.0, 0.0)}, arcs, n_nodes=N_NODES)
    assert result.scores[0][1] == np.inf
    assert result.params == {"gain": 0.0}


def test_with_no_setting_that_fits_the_method_keeps_its_own(arcs):
    model = HeldOutTuned(ScaledMean(gain=1.0), {"gain": (10.0, 20.0)}).fit(arcs)
    assert model.best_params_ == {} and model.validation_score_ == np.inf
    assert model.best_estimator_.gain == 1.0


def test_one_demonstration_is_not_tuned(arcs):
    with pytest.warns(SingleDemonstrationWarning, match="nothing to hold out"):
        model = HeldOutTuned(ScaledMean(gain=0.5), {"gain": (1.0, 2.0)}).fit(arcs[:1])
    assert model.best_params_ == {} and not model.tuning_.held_out
    assert model.best_estimator_.gain == 0.5


def test_folds_leave_one_out_up_to_four_then_every_fourth():
    assert [f.tolist() for f in folds(3)] == [[0], [1], [2]]
    assert [f.tolist() for f in folds(10)] == [[0, 4, 8], [1, 5, 9], [2, 6], [3, 7]]


def test_agreement_weights_every_sample_in_zero_one(arcs):
    weights = sample_agreement(arcs, N_NODES)
    assert [w.shape for w in weights] == [d.shape[:1] for d in arcs]
    assert all(((w > 0) & (w <= 1)).all() for w in weights)


def test_tied_grid_entries_move_together():
    settings = grid_settings({("a", "b"): ((1, 2), (3, 4)), "c": (5, 6)})
    assert settings == [{"a": 1, "b": 2, "c": 5}, {"a": 1, "b": 2, "c": 6},
                        {"a": 3, "b": 4, "c": 5}, {"a": 3, "b": 4, "c": 6}]  # fmt: skip
    with pytest.raises(ConfigurationError, match="one value per name"):
        grid_settings({("a", "b"): ((1,),)})
    assert without({("a", "b"): ((1, 2),), "c": (5,)}, ["b"]) == {"c": (5,)}


def test_a_grid_is_checked_against_the_declared_constraints():
    with pytest.raises(ConfigurationError, match="'nope' is not a parameter"):
        check_grid(ScaledMean, {"nope": (1,)})
    with pytest.raises(ConfigurationError, match="gain=-1"):
        check_grid(ScaledMean, {"gain": (1.0, -1.0)})


@pytest.mark.parametrize("name", TUNED_METHODS)
def test_every_baseline_grid_is_valid_and_the_plain_name_is_tuned(name):
    cls = type(make_method(f"{name}/default"))
    grid = tuning_grid(name)
    check_grid(cls, grid)
    assert len(grid_settings(grid)) >= 2
    tuned = make_method(name)
    if cls is MCElmap:  # the maps tune their gain in MC-Elmap's batched form
        assert type(tuned) is MCElmap and tuned.tune_gain
        assert [(g, g) for g in tuned.gains] == list(grid[("stretch_gain", "bend_gain")])
        assert not make_method(f"{name}/default").tune_gain
    else:
        assert isinstance(tuned, HeldOutTuned) and type(tuned.estimator) is cls
    assert tuning_grid(f"{name}/default") is None
    assert f"{name}/default" in ALL_METHODS


def test_a_parameter_given_leaves_the_grid():
    model = make_method("mccb", params={"n_components": 4})
    assert not isinstance(model, HeldOutTuned) and model.n_components == 4
    assert not make_method("cartesian", params={"stretch_gain": 0.1}).tune_gain
    assert make_method("cartesian", params={"gains": (0.1, 1.0)}).tune_gain
    dmp = make_method("dmp", params={"n_weights_per_dim": 20})
    assert list(dmp.grid) == [("alpha_y", "beta_y")]
    assert check_method_params("promp/default", {"prior": 0.1})["prior"] == 0.1
    with pytest.raises(ConfigurationError, match="prior"):
        check_method_params("promp", {"prior": -1.0})


def test_untuned_names_are_the_tuned_names_with_default():
    assert UNTUNED_METHODS == tuple(f"{name}/default" for name in TUNED_METHODS)


def test_a_tuned_method_reproduces_with_its_chosen_model(arcs):
    model = make_method("lte", n_nodes=N_NODES).fit(arcs)
    pins = [Constraint(0, [0.0, 0.0]), Constraint(-1, [1.0, 0.0])]
    np.testing.assert_array_equal(model.reproduce(pins), model.best_estimator_.reproduce(pins))
    assert set(model.best_params_) == {"reference"}
    assert np.isfinite(model.validation_score_)
    assert model.grid_names == ("reference",)
    with pytest.raises(NotFittedError):
        make_method("lte").reproduce(pins)


def test_candidate_warnings_stay_inside_the_tuner(arcs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_method("mccb", n_nodes=N_NODES).fit(arcs)


def test_refitted_maps_at_the_held_out_gain_zigzag_where_the_batched_choice_does_not(lasa):
    # Why the elastic maps tune their gain in MC-Elmap's batched form (tune_gain) and not
    # through HeldOutTuned: refitted by their EM, the held-out score reads each held-out
    # sample at its nearest node only, so a map that swings away between samples costs
    # nothing; it takes the grid's smallest gain and the map zigzags.
    demos = lasa("NShape")
    refitted = HeldOutTuned(make_method("cartesian/default"), tuning_grid("cartesian")).fit(demos)
    batched = make_method("cartesian").fit(demos)
    pins = [Constraint(0, demos[0][0]), Constraint(-1, demos[0][-1])]
    assert refitted.best_params_["stretch_gain"] == min(batched.gains)
    assert jerk(refitted.reproduce(pins)) > 10 * jerk(batched.reproduce(pins))
