"""One tuning rule for every method: hyperparameters chosen by leaving one demonstration out.

The rule is the held-out criterion of :mod:`mcelmap.validation` (which chooses MC-Elmap's own
alpha, gain and node power), applied to any method through its ``fit`` and ``reproduce``:
for every setting of a grid and every training demonstration D_j, the method is fitted to
the other demonstrations and reproduces the skill pinned at D_j's first and last samples
(with more than :data:`MAX_FOLDS` demonstrations, D_j is held out with every
:data:`MAX_FOLDS`-th other one, so a grid costs at most that many fits per setting); the
setting scores

    C = sum_j sum_{s in D_j} kappa(s) min_i || y^(-j)_i - x_s ||^2  /  sum_s kappa(s)

(:attr:`TuningResult.score` is sqrt(C), an RMS distance in the data's units), and the lowest
wins, ties going to the first setting of the grid. As :mod:`mcelmap.validation`'s, the
criterion is time-free (a sample is compared with the reproduction's node nearest it, so a
method is not scored on its timing) and weighs a sample by kappa in (0, 1], how well the
demonstrations agree in Cartesian space where it lies (:func:`sample_agreement`: read on the
clustering of one Cartesian elastic map of all the training demonstrations, so every method
is scored with the same weights). It sees the training demonstrations only (task-blind).
For MC-Elmap's batched form the node a sample is compared with is the one it is clustered to
(the nearest of the settled map), which is the nearest node of a reproduction near that map.

The elastic maps are not tuned here but in that batched form (``MCElmap(tune_gain=True)``):
refitted by their EM at each candidate gain, as this module does, they are scored only at
the samples' nearest nodes, so nodes that swing away between the samples cost nothing, and
the search picked their smallest gain on 22 of 25 LASA shapes, whose maps zigzag (Fréchet
4.80 mm against 3.20 untuned; on the pilot's settled clustering 3.49, see
``docs/baselines.md``).

Grids are declared beside each method, as the class attribute ``_tuning_grid`` (a mapping of
a parameter name to its candidate values, or of a tuple of names to tuples of values that
move together, e.g. ``("stretch_gain", "bend_gain")``; settings are the grid's product). A
class may also name ``_reproduce_parameters``: parameters that ``reproduce`` alone reads
(e.g. ProMP's conditioning prior); the tuner then fits once per setting of the others and
reproduces under each of theirs, which is what makes a grid over them cheap.

>>> model = HeldOutTuned(ProMP(), ProMP._tuning_grid).fit(demos)
>>> model.best_params_, model.tuning_.score
"""

from __future__ import annotations

import copy
import inspect
import itertools
import logging
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import cdist

from mcelmap.constraints import Constraint
from mcelmap.demonstrations import validate_demonstrations
from mcelmap.errors import ConfigurationError, ConvergenceWarning, MCElmapError, NotFittedError
from mcelmap.parameters import declared_constraints, parameter_problem, validate_parameters
from mcelmap.validation import SingleDemonstrationWarning

logger = logging.getLogger(__name__)

#: A grid: a parameter name -> candidate values, or a tuple of names -> tuples of values.
Grid = Mapping[str | tuple[str, ...], Sequence[object]]


@dataclass(frozen=True)
class TuningResult:
    """What the held-out search found.

    ``params`` is the chosen setting, ``score`` its held-out RMS distance (data units; inf
    when no setting could fit and reproduce every fold), ``scores`` every setting with its
    score in grid order, ``n_fits`` the fits run (settings of the fit parameters x folds) and
    ``held_out`` False when a single demonstration left nothing to hold out (then nothing
    is searched: ``params`` is empty and the method keeps its own values)."""

    params: dict[str, object]
    score: float
    scores: tuple[tuple[dict[str, object], float], ...]
    n_fits: int
    held_out: bool = True


def grid_settings(grid: Grid) -> list[dict[str, object]]:
    """Every setting of ``grid`` (the product of its entries, in order) as a dict of names to
    values; a tuple key sets its names together from each of its tuple values."""
    axes = []
    for key, values in grid.items():
        names = key if isinstance(key, tuple) else (key,)
        axis = []
        for value in values:
            parts = value if isinstance(key, tuple) else (value,)
            if len(parts) != len(names):
                raise ConfigurationError(f"tuning grid entry {key!r}: value {value!r} does "
                                         f"not give one value per name")  # fmt: skip
            axis.append(dict(zip(names, parts, strict=True)))
        axes.append(axis)
    return [{k: v for part in combo for k, v in part.items()} for combo in itertools.product(*axes)]


def check_grid(cls: type, grid: Grid) -> None:
    """Raise :class:`ConfigurationError` unless every setting of ``grid`` names parameters of
    ``cls``'s constructor with values its declared constraints allow."""
    allowed = set(inspect.signature(cls).parameters) - {"self"}
    declared = declared_constraints(cls) or {}
    for setting in grid_settings(grid):
        for name, value in setting.items():
            if name not in allowed:
                raise ConfigurationError(
                    f"{cls.__name__} tuning grid: {name!r} is not a parameter; it has "
                    f"{', '.join(sorted(allowed))}"
                )
            problem = parameter_problem(name, value, declared[name]) if name in declared else None
            if problem is not None:
                raise ConfigurationError(
                    f"{cls.__name__} tuning grid: {name}={value!r}: {problem}"
                )


def without(grid: Grid, fixed: Sequence[str]) -> dict:
    """``grid`` without the entries that set any of the names ``fixed`` (given by the user)."""
    fixed = set(fixed)
    return {key: values for key, values in grid.items()
            if not fixed & set(key if isinstance(key, tuple) else (key,))}  # fmt: skip


def sample_agreement(demos: Sequence[np.ndarray], n_nodes: int = 100) -> list[np.ndarray]:
    """Per demonstration, (T_j,) kappa of each of its samples: the agreement of the
    demonstrations (:func:`mcelmap.node_weights.agreement`) at the node of one Cartesian
    elastic map of all of them that the sample is clustered to."""
    from mcelmap.clustering import cluster_statistics, nearest_nodes
    from mcelmap.demonstrations import stack_demonstrations
    from mcelmap.elastic_map import MCElmap
    from mcelmap.node_weights import agreement

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # only its clustering is read, converged or not
        reference = MCElmap(n_nodes=n_nodes, weighting="cartesian").fit(demos)
    data = stack_demonstrations(demos, n_nodes, "per-node")
    labels = nearest_nodes(data.points, reference.nodes_)
    stats = cluster_statistics(data, labels, n_nodes)
    kappa = agreement(stats.demo_counts, stats.demo_sums)[labels]
    return [kappa[data.demo_index == j] for j in range(len(demos))]


def _parameters(estimator: object) -> dict[str, object]:
    """The constructor arguments of ``estimator``, read back from its attributes."""
    names = [p for p in inspect.signature(type(estimator)).parameters if p != "self"]
    return {name: getattr(estimator, name) for name in names if hasattr(estimator, name)}


def _with(estimator: object, setting: Mapping[str, object]) -> object:
    """A new unfitted estimator of the same class: its parameters, then ``setting``."""
    return type(estimator)(**{**_parameters(estimator), **setting})


#: A candidate that raises one of these, warns ConvergenceWarning or reproduces a path that
#: is not finite is out of the search; anything else is a bug and propagates.
_CANDIDATE_FAILURES = (MCElmapError, np.linalg.LinAlgError, FloatingPointError)


def _squared_distances(demo: np.ndarray, path: np.ndarray) -> np.ndarray:
    """(T,) squared distance of each sample of ``demo`` (T, d) to its nearest node of
    ``path`` (M, d)."""
    return cdist(demo, path, "sqeuclidean").min(axis=1)


#: At most this many folds: with more demonstrations, fold f holds out every demonstration
#: j with j % MAX_FOLDS == f (the fits dominate the tuner's cost; see the module doc).
MAX_FOLDS = 4


def folds(n_demos: int, max_folds: int = MAX_FOLDS) -> list[np.ndarray]:
    """The held-out demonstrations of each fold: one each while ``n_demos <= max_folds``
    (leave one out), else every ``max_folds``-th."""
    k = min(n_demos, max_folds)
    return [np.arange(f, n_demos, k) for f in range(k)]


def tune(estimator: object, grid: Grid, demos: Sequence[np.ndarray], n_nodes: int = 100,
         max_folds: int = MAX_FOLDS) -> TuningResult:  # fmt: skip
    """The setting of ``grid`` whose held-out score (module doc) is lowest for ``estimator``'s
    class, its other parameters as ``estimator`` has them. ``demos``: list of (T_i, d); the
    held-out demonstrations are :func:`folds`' (leave one out up to ``max_folds`` of them).

    With one demonstration nothing can be held out: nothing is searched (a
    :class:`~mcelmap.validation.SingleDemonstrationWarning` says so)."""
    demos = validate_demonstrations(demos)
    settings = grid_settings(grid)
    if len(demos) < 2:
        message = f"{type(estimator).__name__}: one demonstration, nothing to hold out; not tuned"
        warnings.warn(message, SingleDemonstrationWarning, stacklevel=3)
        return TuningResult({}, float("nan"), (), 0, held_out=False)
    weights = sample_agreement(demos, n_nodes)
    late = frozenset(getattr(type(estimator), "_reproduce_parameters", ()))
    totals = np.zeros(len(settings))
    n_fits = 0
    for held_out in folds(len(demos), max_folds):
        left_out = set(held_out.tolist())
        others = [d for i, d in enumerate(demos) if i not in left_out]
        fitted: dict[tuple, object | None] = {}
        for index, setting in enumerate(settings):
            if not np.isfinite(totals[index]):
                continue
            early = {k: v for k, v in setting.items() if k not in late}
            key = tuple(sorted(early.items(), key=lambda kv: kv[0]))
            if key not in fitted:
                n_fits += 1
                fitted[key] = _candidate_fit(_with(estimator, early), others)
            candidate = _reproducing_with(fitted[key], {k: setting[k] for k in late & set(setting)})
            for j in held_out:
                squared = _held_out_distances(candidate, demos[j])
                if squared is None:
                    totals[index] = np.inf
                    break
                totals[index] += float(weights[j] @ squared)
    scores = np.sqrt(totals / float(sum(w.sum() for w in weights)))
    scored = tuple(zip(settings, scores.tolist(), strict=True))
    best = int(np.argmin(scores))  # the first of equal scores
    if not np.isfinite(scores[best]):
        logger.warning("%s: no setting of its grid fits and reproduces every held-out "
                       "demonstration; it keeps its own values", type(estimator).__name__)
        return TuningResult({}, float("inf"), scored, n_fits)
    return TuningResult(settings[best], float(scores[best]), scored, n_fits)


def _candidate_fit(model: object, demos: list[np.ndarray]) -> object | None:
    """``model`` fitted to ``demos``, or None when the fit fails or its EM does not converge
    (a setting the method cannot fit reliably is out); its other warnings are kept from the
    caller, whose own fit warns for itself."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model.fit(demos)
        except _CANDIDATE_FAILURES:
            return None
    if any(issubclass(w.category, ConvergenceWarning) for w in caught):
        return None
    return model


def _reproducing_with(model: object | None, setting: Mapping[str, object]) -> object | None:
    """A shallow copy of the fitted ``model`` with its reproduce-only parameters ``setting``
    (the fitted state shared, not copied), or None for no model."""
    if model is None:
        return None
    candidate = copy.copy(model)
    for name, value in setting.items():
        setattr(candidate, name, value)
    return candidate


def _held_out_distances(model: object | None, demo: np.ndarray) -> np.ndarray | None:
    """(T,) squared distances of ``demo``'s samples to ``model``'s reproduction pinned at its
    ends (:func:`_squared_distances`), or None if there is no model or its reproduction
    fails or is not finite."""
    if model is None:
        return None
    try:
        path = model.reproduce([Constraint(0, demo[0]), Constraint(-1, demo[-1])])
    except _CANDIDATE_FAILURES:
        return None
    path = np.asarray(path, dtype=np.float64)
    return _squared_distances(demo, path) if np.isfinite(path).all() else None


class HeldOutTuned:
    """A method whose ``grid`` parameters are chosen at every fit by :func:`tune` on the
    training demonstrations, then fitted to all of them with the chosen setting.

    Parameters
    ----------
    estimator:
        The unfitted method; its parameters outside the grid are kept.
    grid:
        The candidate settings (:data:`Grid`), checked against the class's declared
        parameter constraints at ``fit``.

    Attributes
    ----------
    best_params_ : dict, the chosen setting ({} when not tuned).
    best_estimator_ : the method with the chosen setting, fitted to all demonstrations.
    tuning_ : :class:`TuningResult`.
    validation_score_ : the chosen setting's held-out RMS distance (data units).
    """

    def __init__(self, estimator: object, grid: Grid) -> None:
        self.estimator = estimator
        self.grid = grid

    @property
    def n_nodes(self) -> int:
        """The nodes of a reproduction: the estimator's (100 for one that does not say)."""
        return getattr(self.estimator, "n_nodes", 100)

    @property
    def grid_names(self) -> tuple[str, ...]:
        """The grid's entries as names, ``"stretch_gain = bend_gain"`` for names set together."""
        return tuple(" = ".join(k) if isinstance(k, tuple) else k for k in self.grid)

    def fit(self, demos: Sequence[np.ndarray]) -> HeldOutTuned:
        """Search the grid on ``demos`` (list of (T_i, d)), then fit the chosen setting."""
        validate_parameters(self.estimator)
        check_grid(type(self.estimator), self.grid)
        result = tune(self.estimator, self.grid, demos, self.n_nodes)
        model = _with(self.estimator, result.params).fit(demos)
        self.tuning_ = result
        self.best_params_ = dict(result.params)
        self.validation_score_ = result.score
        self.best_estimator_ = model
        return self

    def reproduce(self, constraints: Sequence[Constraint] | None = None) -> np.ndarray:
        """The chosen model's reproduction (its ``reproduce``)."""
        if not hasattr(self, "best_estimator_"):
            raise NotFittedError("this HeldOutTuned is not fitted yet: call fit(demos) first")
        return self.best_estimator_.reproduce(constraints)

    def __repr__(self) -> str:
        return f"HeldOutTuned({type(self.estimator).__name__}, over {', '.join(self.grid_names)})"
