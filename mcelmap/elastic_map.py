"""The MC-Elmap estimator: Algorithm 1 of the paper (EM over clustering and map)."""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mcelmap.clustering import ClusterStatistics, NodeAssignment, cluster_statistics
from mcelmap.constraints import AnyConstraint, ConstraintSet, compile_constraints
from mcelmap.demonstrations import (
    COORDINATE_SCALES,
    resample,
    stack_demonstrations,
    validate_demonstrations,
)
from mcelmap.energies import (
    Energies,
    approximation_residuals,
    demonstration_residuals,
    edge_energy,
    energies,
    rib_energy,
)
from mcelmap.errors import ConfigurationError, NotFittedError, SingularSystemError
from mcelmap.problem import (
    ALL,
    ConicSolver,
    EqualitySolver,
    NodeOperators,
    make_solver,
    node_operators,
)
from mcelmap.tuning import (
    minimize_on_simplex,
    scaling_factors,
    smoothing_coefficients,
    weights_from_alphas,
)

logger = logging.getLogger(__name__)

#: Named weightings: "auto" searches alpha (eq. alphas); "beta-only" keeps alpha = 1/3 and
#: scales by beta, which is what the authors' published code does; the others are fixed w.
WEIGHTINGS = ("auto", "beta-only", "uniform", "cartesian")
_FIXED_WEIGHTS = {"uniform": (1 / 3, 1 / 3, 1 / 3), "cartesian": (1.0, 0.0, 0.0)}
INITS = ("mean", "first")
SMOOTHING_UPDATES = ("initial", "every-iteration")


@dataclass(frozen=True)
class IterationRecord:
    """One EM iteration: the hyperparameters used by its M-step and what came of it.

    ``energies`` are the terms of eq. (opt) at the new map, for the clustering the M-step
    used; ``n_reassigned`` is how many samples changed node in the E-step that followed
    (0 means converged). ``alphas`` is None for fixed weightings.
    """

    iteration: int
    energies: Energies
    n_reassigned: int
    weights: np.ndarray
    stretch: float
    bend: float
    alphas: np.ndarray | None
    alpha_evaluations: int


class _ClusteredProblem:
    """H and b of eq. (opt) per coordinate for one clustering, so any weights combine cheaply.

    Only the coordinates in ``used`` are assembled: a coordinate of weight 0 adds nothing.
    """

    def __init__(
        self, ops: NodeOperators, stats: ClusterStatistics, used: Sequence[int] = ALL
    ) -> None:
        self.ops = ops
        self.used = list(used)
        counts = stats.counts
        self.grams = ops.gram_bands(counts**2, used)  # (k, 3, M)
        self.rhs = ops.apply_transpose(counts[:, None] * stats.sums[self.used], used)  # (k, M, d)

    def band(self, weights: np.ndarray, stretch: float, bend: float) -> np.ndarray:
        return (
            np.tensordot(weights[self.used], self.grams, axes=1)
            + stretch * self.ops.stretch_band
            + bend * self.ops.bend_band
        )

    def rhs_for(self, weights: np.ndarray) -> np.ndarray:
        return np.tensordot(weights[self.used], self.rhs, axes=1)


class MCElmap:
    """Multi-Coordinate Elastic Map (Hertel & Azadeh), fitted to N >= 1 demonstrations.

    Parameters
    ----------
    n_nodes:
        M, the number of nodes of the map (>= 3).
    weighting:
        ``"auto"`` (beta scaling and the alpha search of eq. alphas), ``"beta-only"``
        (alpha fixed at 1/3 with beta scaling: what the authors' published code computes),
        ``"uniform"`` (w = 1/3 each), ``"cartesian"`` (w = (1, 0, 0)), or explicit
        (w_X, w_T, w_L) >= 0 with a positive sum.
    stretch, bend:
        lambda and mu: ``"auto"`` for eqs. (calc-lambda), (calc-mu) at every iteration, or
        fixed non-negative numbers.
    stretch_gain, bend_gain:
        lambda_0 and mu_0 of those equations. The paper asks only for "a small constant > 1";
        the authors' code multiplies by 10 (with norms rather than squared norms). We use 2:
        smoothing energies twice the approximation energy, which keeps corners of the LASA
        shapes while removing the jitter of the demonstrations. Ignored for fixed values.
    smoothing_update:
        Where eqs. (calc-lambda), (calc-mu) read the map. ``"initial"`` (default): at the
        initial guess, as the paper's text says ("we use an initial guess for y"); the
        energies and norms are taken at the first iteration and held, while the weights may
        still change. ``"every-iteration"``: at the current map, as line 18 of Algorithm 1
        places CALC-SMOOTHING. The latter feeds back: a straighter map has a smaller
        ||R y||^2, hence a larger mu, hence a straighter map, and on many inputs mu grows
        without bound (1e20 and more within ten iterations on LASA with beta scaling).
    init:
        Initial nodes: ``"mean"`` (each demonstration resampled to M points by normalised
        sample index, averaged), ``"first"`` (the first demonstration resampled; the authors'
        code starts from the first demonstration too), or an (M, d) array. Pinned
        coordinates are set to their values before the first E-step.
    coordinate_scale:
        ``"as-printed"`` (default, the paper's equations) or ``"per-node"`` (differential
        coordinates of a demonstration of T_i samples rescaled to a map of M nodes; see
        :mod:`mcelmap.demonstrations`).
    max_iter:
        Bound on EM iterations (M-steps); ``converged_`` says whether the clustering settled.
    alpha_divisions, alpha_tol:
        The alpha search's initial grid (steps of 1 / alpha_divisions) and final step.

    Attributes
    ----------
    nodes_ : (M, d) the fitted map.
    weights_ : (3,) (w_X, w_T, w_L) of the final M-step (normalised to sum 1 when tuned).
    alphas_ : (3,) or None; betas_ : (3,) the scaling factors at the last iteration.
    stretch_, bend_ : lambda and mu of the final M-step.
    n_iter_ : M-steps run; converged_ : True if the clustering stopped changing.
    energies_ : :class:`Energies` of the final map; history_ : list of :class:`IterationRecord`.
    n_features_in_ : d.
    """

    def __init__(
        self,
        n_nodes: int = 100,
        weighting: str | Sequence[float] = "auto",
        stretch: float | str = "auto",
        bend: float | str = "auto",
        stretch_gain: float = 2.0,
        bend_gain: float = 2.0,
        smoothing_update: str = "initial",
        init: str | np.ndarray = "mean",
        coordinate_scale: str = "as-printed",
        max_iter: int = 10,
        alpha_divisions: int = 10,
        alpha_tol: float = 1e-3,
    ) -> None:
        self.n_nodes = n_nodes
        self.weighting = weighting
        self.stretch = stretch
        self.bend = bend
        self.stretch_gain = stretch_gain
        self.bend_gain = bend_gain
        self.smoothing_update = smoothing_update
        self.init = init
        self.coordinate_scale = coordinate_scale
        self.max_iter = max_iter
        self.alpha_divisions = alpha_divisions
        self.alpha_tol = alpha_tol

    # ------------------------------------------------------------------ validation
    def _check_params(self) -> None:
        if not isinstance(self.n_nodes, int | np.integer) or self.n_nodes < 3:
            raise ConfigurationError(f"n_nodes must be an integer >= 3, got {self.n_nodes!r}")
        if isinstance(self.weighting, str):
            if self.weighting not in WEIGHTINGS:
                raise ConfigurationError(
                    f"weighting must be one of {WEIGHTINGS} or (w_X, w_T, w_L), "
                    f"got {self.weighting!r}"
                )
        else:
            w = np.asarray(self.weighting, dtype=np.float64)
            if w.shape != (3,) or not np.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
                raise ConfigurationError(
                    f"explicit weighting must be three finite weights >= 0 with a positive "
                    f"sum, got {self.weighting!r}"
                )
        for name in ("stretch", "bend"):
            value = getattr(self, name)
            if isinstance(value, str):
                if value != "auto":
                    raise ConfigurationError(f"{name} must be 'auto' or a number, got {value!r}")
            elif not (np.isfinite(value) and value >= 0):
                raise ConfigurationError(f"{name} must be 'auto' or a number >= 0, got {value!r}")
        for name in ("stretch_gain", "bend_gain"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigurationError(f"{name} must be a number > 0, got {value!r}")
        if self.smoothing_update not in SMOOTHING_UPDATES:
            raise ConfigurationError(
                f"smoothing_update must be one of {SMOOTHING_UPDATES}, "
                f"got {self.smoothing_update!r}"
            )
        if self.coordinate_scale not in COORDINATE_SCALES:
            raise ConfigurationError(
                f"coordinate_scale must be one of {COORDINATE_SCALES}, "
                f"got {self.coordinate_scale!r}"
            )
        if isinstance(self.init, str) and self.init not in INITS:
            raise ConfigurationError(f"init must be one of {INITS} or an array, got {self.init!r}")
        if not isinstance(self.max_iter, int | np.integer) or self.max_iter < 1:
            raise ConfigurationError(f"max_iter must be an integer >= 1, got {self.max_iter!r}")
        if not isinstance(self.alpha_divisions, int | np.integer) or self.alpha_divisions < 1:
            raise ConfigurationError(
                f"alpha_divisions must be an integer >= 1, got {self.alpha_divisions!r}"
            )
        if not (0 < self.alpha_tol < 1):
            raise ConfigurationError(f"alpha_tol must be in (0, 1), got {self.alpha_tol!r}")

    def _initial_nodes(self, demos: list[np.ndarray]) -> np.ndarray:
        m, d = self.n_nodes, demos[0].shape[1]
        if isinstance(self.init, str):
            if self.init == "first":
                return resample(demos[0], m)
            return np.mean([resample(demo, m) for demo in demos], axis=0)
        nodes = np.array(self.init, dtype=np.float64)
        if nodes.shape != (m, d) or not np.isfinite(nodes).all():
            raise ConfigurationError(
                f"init array must be finite with shape ({m}, {d}), got shape {nodes.shape}"
            )
        return nodes

    # ------------------------------------------------------------------ public API
    def fit(
        self,
        demos: Sequence[np.ndarray] | np.ndarray,
        constraints: Iterable[AnyConstraint] | None = None,
    ) -> MCElmap:
        """Fit the map to demonstrations (a list of (T_i, d) arrays) under ``constraints``.

        Runs Algorithm 1: E-step (nearest-node clustering), hyperparameter tuning (betas,
        alphas, weights, lambda, mu, as configured), M-step (eq. opt), until the clustering
        no longer changes or ``max_iter`` M-steps have run.
        """
        self._check_params()
        demos = validate_demonstrations(demos)
        n_dims = demos[0].shape[1]
        cons = compile_constraints(constraints, self.n_nodes, n_dims)
        initial = cons.apply(self._initial_nodes(demos))
        self._data = stack_demonstrations(demos, self.n_nodes, self.coordinate_scale)
        self._ops = node_operators(self.n_nodes)
        self.n_features_in_ = n_dims
        assignment = NodeAssignment(self._data.points)
        result = self._expectation_maximization(initial, cons, assignment, held=None)
        self.nodes_ = result.nodes
        self.history_ = result.history
        self.n_iter_ = len(result.history)
        self.converged_ = result.converged
        last = result.history[-1]
        self.weights_ = last.weights
        self.alphas_ = last.alphas
        self.betas_ = result.betas
        self.stretch_ = last.stretch
        self.bend_ = last.bend
        self.energies_ = last.energies
        # The assignment's bounds are relative to nodes_: reproduce() starts from them.
        self._assignment = assignment
        return self

    def reproduce(self, constraints: Iterable[AnyConstraint] | None = None) -> np.ndarray:
        """A new (M, d) map under new constraints (start pose, goal, via-points, tolerances).

        Runs the EM of :meth:`fit` again from the fitted map, with the fitted weights, lambda
        and mu held (no re-tuning), on the demonstrations kept from :meth:`fit`; the
        clustering bounds of the fit are reused, so only samples near a moved node are
        re-examined.
        """
        if not hasattr(self, "nodes_"):
            raise NotFittedError("this MCElmap is not fitted yet: call fit(demos) first")
        cons = compile_constraints(constraints, self.n_nodes, self.n_features_in_)
        last = self.history_[-1]
        held = _Hyperparameters(last.weights, last.stretch, last.bend, last.alphas, 0)
        result = self._expectation_maximization(
            cons.apply(self.nodes_), cons, self._assignment.copy(), held=held
        )
        return result.nodes

    # ------------------------------------------------------------------ the algorithm
    def _expectation_maximization(
        self,
        nodes: np.ndarray,
        cons: ConstraintSet,
        assignment: NodeAssignment,
        held: _Hyperparameters | None,
    ) -> _EMResult:
        """Algorithm 1 from ``nodes``; tunes the hyperparameters unless ``held`` gives them."""
        data, ops, m = self._data, self._ops, self.n_nodes
        solver = make_solver(cons)
        labels = assignment.assign(nodes)  # a new array on every call
        history: list[IterationRecord] = []
        hyper = held
        fixed = self._fixed_weights()
        used = ALL if fixed is None else tuple(int(k) for k in np.flatnonzero(fixed))
        betas = self.betas_ if held is not None else np.full(3, 1 / 3)
        converged = False
        for iteration in range(1, self.max_iter + 1):
            stats = cluster_statistics(data, labels, m)
            problem = _ClusteredProblem(ops, stats, used)
            start = nodes
            if held is None:
                # Fixed weights need betas only for the record: computed once, after the loop.
                if fixed is None:
                    betas = scaling_factors(demonstration_residuals(ops, stats, nodes))
                hyper = self._tune(betas, problem, stats, nodes, solver, hyper)
            nodes = solver.solve(
                problem.band(hyper.weights, hyper.stretch, hyper.bend),
                problem.rhs_for(hyper.weights),
            )
            new_labels = assignment.assign(nodes)
            reassigned = int(np.count_nonzero(new_labels != labels))
            history.append(
                IterationRecord(
                    iteration=iteration,
                    energies=energies(ops, stats, nodes, hyper.weights, hyper.stretch, hyper.bend),
                    n_reassigned=reassigned,
                    weights=hyper.weights,
                    stretch=hyper.stretch,
                    bend=hyper.bend,
                    alphas=hyper.alphas,
                    alpha_evaluations=hyper.alpha_evaluations if held is None else 0,
                )
            )
            if reassigned == 0:
                converged = True
                break
            labels = new_labels
        if held is None and fixed is not None:
            betas = scaling_factors(demonstration_residuals(ops, stats, start))
        if not converged:
            logger.info(
                "MC-Elmap EM reached max_iter=%d with %d samples still changing node",
                self.max_iter,
                history[-1].n_reassigned,
            )
        return _EMResult(nodes=nodes, history=history, converged=converged, betas=betas)

    def _fixed_weights(self) -> np.ndarray | None:
        if isinstance(self.weighting, str):
            fixed = _FIXED_WEIGHTS.get(self.weighting)
            return None if fixed is None else np.array(fixed)
        return np.asarray(self.weighting, dtype=np.float64)

    def _tune(
        self,
        betas: np.ndarray,
        problem: _ClusteredProblem,
        stats: ClusterStatistics,
        nodes: np.ndarray,
        solver: EqualitySolver | ConicSolver,
        previous: _Hyperparameters | None,
    ) -> _Hyperparameters:
        """Lines 15-18 of Algorithm 1: weights (beta, alpha) and smoothing (lambda, mu)."""
        if self.smoothing_update == "initial" and previous is not None:
            terms = previous.smoothing_terms
        else:
            terms = _SmoothingTerms(
                approximation_residuals(self._ops, stats, nodes),
                edge_energy(nodes),
                rib_energy(nodes),
            )
        residuals, stretch_norm, bend_norm = terms

        def smoothing(weights: np.ndarray) -> tuple[float, float]:
            auto = smoothing_coefficients(
                weights, residuals, stretch_norm, bend_norm, self.stretch_gain, self.bend_gain
            )
            return (
                auto[0] if self.stretch == "auto" else float(self.stretch),
                auto[1] if self.bend == "auto" else float(self.bend),
            )

        fixed = self._fixed_weights()
        alphas, evaluations = None, 0
        if fixed is not None:
            weights = fixed
        elif self.weighting == "beta-only":
            alphas = np.full(3, 1 / 3)
            weights = weights_from_alphas(alphas, betas)
        else:
            # Meta-objective sum_j J_X(D_j) = sum_i a_i |y_i|^2 - 2 c_i . y_i + const, with
            # the per-demonstration clusterings of this E-step held fixed.
            a = (stats.demo_counts**2).sum(axis=0)
            c = np.einsum("jm,jmd->md", stats.demo_counts, stats.demo_sums[0])

            def objective(alphas: np.ndarray) -> float:
                weights = weights_from_alphas(alphas, betas)
                stretch, bend = smoothing(weights)
                try:
                    y = solver.solve(problem.band(weights, stretch, bend), problem.rhs_for(weights))
                except SingularSystemError:
                    # alpha_X = 0 with nothing pinned leaves the map's position free: no map.
                    return np.inf
                return float(a @ (y * y).sum(axis=1) - 2.0 * (c * y).sum())

            start = None if previous is None else previous.alphas
            search = minimize_on_simplex(objective, self.alpha_divisions, self.alpha_tol, start)
            alphas, evaluations = search.alphas, search.n_evaluations
            weights = weights_from_alphas(alphas, betas)
        stretch, bend = smoothing(weights)
        return _Hyperparameters(weights, stretch, bend, alphas, evaluations, terms)


class _SmoothingTerms(NamedTuple):
    """What eqs. (calc-lambda), (calc-mu) read off a map: the (3,) unweighted approximation
    residuals, ||E y||^2 and ||R y||^2."""

    residuals: np.ndarray
    edge_energy: float
    rib_energy: float


@dataclass(frozen=True)
class _Hyperparameters:
    weights: np.ndarray
    stretch: float
    bend: float
    alphas: np.ndarray | None
    alpha_evaluations: int
    smoothing_terms: _SmoothingTerms | None = None


@dataclass(frozen=True)
class _EMResult:
    nodes: np.ndarray
    history: list[IterationRecord]
    converged: bool
    betas: np.ndarray
