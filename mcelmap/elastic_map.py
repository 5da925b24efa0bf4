"""The MC-Elmap estimator: Algorithm 1 of the paper (EM over clustering and map)."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from typing import NamedTuple

import numpy as np

from mcelmap.authors import AuthorsMCElmap
from mcelmap.clustering import ClusterStatistics, NodeAssignment, cluster_statistics
from mcelmap.constraints import AnyConstraint, ConstraintSet, compile_constraints
from mcelmap.demonstrations import (
    COORDINATE_SCALES,
    DemonstrationSet,
    real_array,
    resample,
    stack_demonstrations,
    validate_demonstrations,
)
from mcelmap.energies import (
    Energies,
    approximation_residuals,
    demonstration_residuals,
    energies,
    smoothing_energies,
)
from mcelmap.errors import (
    ConfigurationError,
    ConvergenceWarning,
    NotFittedError,
    SingularSystemError,
)
from mcelmap.node_weights import DEFAULT_NODE_POWERS, agreement, node_factors
from mcelmap.parameters import (
    Array,
    Boolean,
    Interval,
    NonNegativeReals,
    Options,
    PositiveReals,
    WeightTriple,
    validate_parameters,
)
from mcelmap.problem import (
    ClusteredProblem,
    ConicSolver,
    EqualitySolver,
    NodeOperators,
    make_solver,
    node_operators,
)
from mcelmap.tuning import scaling_factors, smoothing_coefficients, weights_from_alphas
from mcelmap.validation import DEFAULT_GAINS, HeldOutProblems, validated_gain, validated_search
from mcelmap.weighting import NAMED, Weighting, resolve_weighting

#: Named weightings, each resolved to its strategy of :mod:`mcelmap.weighting`: "validated"
#: chooses alpha and the smoothing gain by leaving one demonstration out
#: (:mod:`mcelmap.validation`); "auto" is the paper's eq. (alphas); "beta-only" keeps
#: alpha = 1/3 and scales by beta; "authors" is what the authors' published code computes
#: (:mod:`mcelmap.authors`); the others are fixed w.
WEIGHTINGS: tuple[str, ...] = tuple(NAMED)
INITS = ("mean", "first")
SMOOTHING_UPDATES = ("initial", "every-iteration")


@dataclass(frozen=True)
class IterationRecord:
    """One EM iteration: the hyperparameters used by its M-step and what came of it.

    ``energies`` are the terms of eq. (opt) at the new map, for the clustering the M-step
    used; ``n_reassigned`` is how many samples changed node in the E-step that followed;
    ``node_shift`` the RMS distance the nodes moved in this M-step, relative to the data's
    RMS spread (the EM converges when it is at most ``tol`` or nothing is reassigned).
    ``alphas`` is None for fixed weightings.
    """

    iteration: int
    energies: Energies
    n_reassigned: int
    weights: np.ndarray
    stretch: float
    bend: float
    alphas: np.ndarray | None
    alpha_evaluations: int
    node_shift: float


class MCElmap:
    """Multi-Coordinate Elastic Map (Hertel & Azadeh), fitted to N >= 1 demonstrations.

    Three faces of the method, by ``weighting`` and ``coordinate_scale``:

    * ours (the defaults): ``weighting="validated"`` on ``coordinate_scale="per-node"``
      coordinates: alpha, the smoothing gain and the node factors' exponent (weights that
      vary along the map, :mod:`mcelmap.node_weights`) chosen by leave-one-demonstration-out;
    * the paper's equations as printed: ``weighting="auto"``, ``coordinate_scale="as-printed"``
      (eq. alphas degenerates to w = (1, 0, 0): see :mod:`mcelmap.validation`);
    * what the authors' published code computes: ``weighting="authors"``, delegated to
      :class:`mcelmap.authors.AuthorsMCElmap` (its own operators, norms and schedule).

    Parameters
    ----------
    n_nodes:
        M, the number of nodes of the map (>= 3).
    weighting:
        ``"validated"`` (default: beta scaling, alpha on the simplex and the gain
        lambda_0 = mu_0 chosen from ``gains`` by the held-out criterion of
        :mod:`mcelmap.validation`), ``"auto"`` (beta scaling and the alpha search of eq.
        alphas), ``"beta-only"`` (alpha fixed at 1/3 with beta scaling, on this EM),
        ``"authors"`` (see above: it uses the authors' own constants, gains 10, their 10
        iterations without a convergence test, Douglas-Peucker initial nodes, as-printed
        coordinates, and ignores ``stretch``, ``bend``, the gains, ``smoothing_update``,
        ``init``, ``coordinate_scale``, ``max_iter`` and ``tol``; other iteration counts:
        :class:`~mcelmap.authors.AuthorsMCElmap` ``(n_iter=...)``), ``"uniform"`` (w = 1/3
        each), ``"cartesian"`` (w = (1, 0, 0)), or explicit (w_X, w_T, w_L) >= 0 with a
        positive sum. ``fit`` resolves it to a strategy of :mod:`mcelmap.weighting`.
    stretch, bend:
        lambda and mu: ``"auto"`` for eqs. (calc-lambda), (calc-mu), or fixed non-negative
        numbers.
    stretch_gain, bend_gain:
        lambda_0 and mu_0 of those equations, for every weighting but ``"validated"`` (which
        chooses one gain for both). The paper asks only for "a small constant > 1"; the
        authors' code multiplies by 10 (with norms rather than squared norms); 2 keeps the
        corners of the LASA shapes while removing the jitter of the demonstrations.
    gains:
        The candidate gains of ``"validated"`` (positive, at least one), searched on a
        log scale between the smallest and the largest; with ``tune_gain``, the candidates
        themselves.
    tune_gain:
        With a fixed weighting (``"cartesian"``, ``"uniform"`` or explicit weights): choose
        lambda_0 = mu_0 from ``gains`` by the held-out criterion of :mod:`mcelmap.validation`
        at these weights, as ``"validated"`` chooses its own (the settled clustering of a
        Cartesian pilot map at ``stretch_gain``, ``bend_gain``; the map one solve on it; node
        factors constant). This is how the benchmark tunes the Cartesian and uniform maps
        (:mod:`mcelmap.baselines`), so they and ``"validated"`` differ only in the weights.
        False (default): the gains are ``stretch_gain``, ``bend_gain`` and the map is
        Algorithm 1's EM. Other weightings choose their weights per iteration and cannot
        take it (:class:`~mcelmap.ConfigurationError`).
    node_powers:
        The candidate exponents p of ``"validated"``'s node factors (non-negative, at least
        one; :mod:`mcelmap.node_weights`): each node's data terms weighed by (mean spread /
        the demonstrations' spread there)^p; 0 alone gives constant weights along the map.
    smoothing_update:
        Where eqs. (calc-lambda), (calc-mu) read the map. ``"initial"`` (default): at the
        initial guess, as the paper's text says ("we use an initial guess for y"); the
        energies and norms are taken at the first iteration and held, while the weights may
        still change. ``"every-iteration"``: at the current map, as line 18 of Algorithm 1
        places CALC-SMOOTHING. The latter feeds back: a straighter map has a smaller
        ||R y||^2, hence a larger mu, hence a straighter map, and on many inputs mu grows
        without bound (1e20 and more within ten iterations on LASA with beta scaling).
        ``"validated"`` always reads the initial guess.
    init:
        Initial nodes: ``"mean"`` (each demonstration resampled to M points by normalised
        sample index, averaged), ``"first"`` (the first demonstration resampled; the authors'
        code starts from the first demonstration too), or an (M, d) array. Pinned
        coordinates are set to their values before the first E-step.
    coordinate_scale:
        ``"per-node"`` (default: differential coordinates of a demonstration of T_i samples
        rescaled to a map of M nodes, see :mod:`mcelmap.demonstrations`) or ``"as-printed"``
        (the paper's equations: a 1000-sample demonstration's tangent is about 10 times and
        its Laplacian about 100 times smaller than a 100-node map's along the same curve).
    max_iter, tol:
        The EM stops when an M-step moves the nodes by at most ``tol`` times the data's RMS
        spread (RMS over the nodes of each node's move; the spread is the square root of the
        mean per-dimension variance of all samples: scikit-learn's KMeans stops on its
        centres' shift so), or when no sample changes node (the paper's test), or after
        ``max_iter`` M-steps; ``converged_`` says whether one of the first two held, and
        ``fit`` emits a :class:`~mcelmap.ConvergenceWarning` when neither did. The default
        1 %: most LASA shapes converge in 2-6 M-steps, a RAIL pressing model over three
        start poses in about 20; the paper's test alone needs a median 268 M-steps on LASA
        (and Leaf_1 never passes it: one sample changes node back and forth).
    alpha_divisions, alpha_tol:
        The alpha search's initial grid (steps of 1 / alpha_divisions) and final step; by
        default 10 and 1e-3 for ``"auto"``, 5 and 0.01 for ``"validated"`` (whose grid is
        crossed with the gains: 21 x 7 candidates, each N held-out solves).

    Attributes
    ----------
    nodes_ : (M, d) the fitted map.
    weights_ : (3,) (w_X, w_T, w_L) of the final M-step (normalised to sum 1 when tuned).
    alphas_ : (3,) or None; betas_ : (3,) the scaling factors at the last iteration.
    stretch_, bend_ : lambda and mu of the final M-step.
    stretch_gain_, bend_gain_ : the lambda_0 and mu_0 used (chosen, with ``"validated"``).
    validation_score_ : with ``"validated"``, the held-out RMS distance (data units, each
        sample weighed by the demonstrations' agreement at its node) of the chosen
        hyperparameters; else None.
    node_power_ : with ``"validated"``, the chosen exponent p; node_factors_ : (3, M) the
        factors it gives (Cartesian, tangent, Laplacian rows); both None otherwise.
    n_iter_ : M-steps run; converged_ : True if the EM met its stopping rule (``tol``).
    energies_ : :class:`Energies` of the final map (None with ``"authors"``).
    history_ : list of :class:`IterationRecord` (of
        :class:`~mcelmap.authors.AuthorsIterationRecord` with ``"authors"``).
    n_features_in_ : d.
    """

    _parameter_constraints = {
        "n_nodes": [Interval(Integral, 3, None, closed="left")],
        "weighting": [Options(WEIGHTINGS), WeightTriple()],
        "stretch": [Options(("auto",)), Interval(Real, 0, None, closed="left")],
        "bend": [Options(("auto",)), Interval(Real, 0, None, closed="left")],
        "stretch_gain": [Interval(Real, 0, None, closed="neither")],
        "bend_gain": [Interval(Real, 0, None, closed="neither")],
        "gains": [PositiveReals()],
        "tune_gain": [Boolean()],
        "node_powers": [NonNegativeReals()],
        "smoothing_update": [Options(SMOOTHING_UPDATES)],
        "init": [Options(INITS), Array()],
        "coordinate_scale": [Options(COORDINATE_SCALES)],
        "max_iter": [Interval(Integral, 1, None, closed="left")],
        "tol": [Interval(Real, 0, None, closed="left")],
        "alpha_divisions": [None, Interval(Integral, 1, None, closed="left")],
        "alpha_tol": [None, Interval(Real, 0, 1, closed="neither")],
    }

    def __init__(
        self,
        n_nodes: int = 100,
        weighting: str | Sequence[float] = "validated",
        stretch: float | str = "auto",
        bend: float | str = "auto",
        stretch_gain: float = 2.0,
        bend_gain: float = 2.0,
        gains: Sequence[float] = DEFAULT_GAINS,
        tune_gain: bool = False,
        node_powers: Sequence[float] = DEFAULT_NODE_POWERS,
        smoothing_update: str = "initial",
        init: str | np.ndarray = "mean",
        coordinate_scale: str = "per-node",
        max_iter: int = 100,
        tol: float = 0.01,
        alpha_divisions: int | None = None,
        alpha_tol: float | None = None,
    ) -> None:
        self.n_nodes = n_nodes
        self.weighting = weighting
        self.stretch = stretch
        self.bend = bend
        self.stretch_gain = stretch_gain
        self.bend_gain = bend_gain
        self.gains = gains
        self.tune_gain = tune_gain
        self.node_powers = node_powers
        self.smoothing_update = smoothing_update
        self.init = init
        self.coordinate_scale = coordinate_scale
        self.max_iter = max_iter
        self.tol = tol
        self.alpha_divisions = alpha_divisions
        self.alpha_tol = alpha_tol

    # ------------------------------------------------------------------ the initial nodes
    def _initial_nodes(self, demos: list[np.ndarray]) -> np.ndarray:
        m, d = self.n_nodes, demos[0].shape[1]
        if isinstance(self.init, str):
            if self.init == "first":
                return resample(demos[0], m)
            return np.mean([resample(demo, m) for demo in demos], axis=0)
        nodes = real_array(self.init, f"init (one of {INITS} or an array)", ConfigurationError)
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
        no longer changes or ``max_iter`` M-steps have run. A fit that raises changes nothing:
        the model keeps its previous fit, or stays unfitted.
        """
        validate_parameters(self)
        weighting = resolve_weighting(self.weighting)
        if self.tune_gain and weighting.fixed_weights is None:
            raise ConfigurationError(
                f"tune_gain=True needs fixed weights ('cartesian', 'uniform' or (w_X, w_T, "
                f"w_L)), got weighting={self.weighting!r}; 'validated' chooses its gain itself"
            )
        if weighting.is_authors_code:
            authors = AuthorsMCElmap(n_nodes=self.n_nodes)
            return self._take_authors_fit(authors.fit(demos, constraints))
        demos = validate_demonstrations(demos)
        n_dims = demos[0].shape[1]
        cons = compile_constraints(constraints, self.n_nodes, n_dims)
        initial = cons.apply(self._initial_nodes(demos))
        inputs = _FitInputs(
            data=stack_demonstrations(demos, self.n_nodes, self.coordinate_scale),
            ops=node_operators(self.n_nodes),
            ends=np.stack([demo[[0, -1]] for demo in demos]),
            reference=initial,
        )
        if weighting.fits_on_settled_clustering or self.tune_gain:
            result = self._fit_validated(inputs, cons, weighting)
        else:
            result = self._expectation_maximization(inputs, initial, cons, weighting)
        if not result.converged:
            shift = result.history[-1].node_shift
            warnings.warn(
                f"the EM stopped at max_iter={self.max_iter} unconverged: its last M-step "
                f"moved the nodes by {shift:.3g} of the data's RMS spread (tol={self.tol}) "
                f"and {result.unsettled} of {inputs.data.points.shape[0]} samples still "
                f"change node (converged_ is False); raise max_iter or tol",
                ConvergenceWarning,
                stacklevel=2,
            )
        self._take_fit(result, n_dims)
        return self

    def _take_fit(self, result: _EMResult, n_dims: int) -> None:
        """Set the fitted state from a finished fit: only now, the fit having succeeded, is
        the previous one replaced, so a fit that raises leaves it whole."""
        self.n_features_in_ = n_dims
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
        self.stretch_gain_, self.bend_gain_ = result.gains
        self.validation_score_ = result.validation_score
        self.node_power_ = result.node_power
        self.node_factors_ = result.problem.node_factors
        self.energies_ = last.energies
        # The model a reproduction solves: the fitted map's clustering and hyperparameters.
        self._problem = result.problem
        self._authors = None

    def reproduce(self, constraints: Iterable[AnyConstraint] | None = None) -> np.ndarray:
        """A new (M, d) map under new constraints (start pose, goal, via-points, tolerances).

        Solves eq. (opt) once with the fitted map's clustering, weights, lambda and mu held:
        the nodes keep the data they were fitted to, and the constraints bend the map
        smoothly towards the new start and goal. One banded solve (a conic one with tolerance
        constraints), so a reproduction costs a small fraction of a fit; with no constraints
        it returns the fitted map.
        """
        if not hasattr(self, "nodes_"):
            raise NotFittedError("this MCElmap is not fitted yet: call fit(demos) first")
        if self._authors is not None:
            return self._authors.reproduce(constraints)
        cons = compile_constraints(constraints, self.n_nodes, self.n_features_in_)
        return self._problem.solve(make_solver(cons), self.weights_, self.stretch_, self.bend_)

    def _take_authors_fit(self, authors: AuthorsMCElmap) -> MCElmap:
        """``weighting="authors"``: take on the state of the fitted :class:`AuthorsMCElmap`.

        Its reproductions rerun its whole EM with the new constraints, as the authors'
        scripts do; ``energies_`` is None (its energies use other operators and norms).
        """
        self._authors = authors
        self._problem = None
        for name in (
            "nodes_", "history_", "n_iter_", "converged_", "weights_", "alphas_", "betas_",
            "stretch_", "bend_", "n_features_in_",
        ):  # fmt: skip
            setattr(self, name, getattr(authors, name))
        self.stretch_gain_, self.bend_gain_ = authors.stretch_gain, authors.bend_gain
        self.validation_score_ = None
        self.node_power_ = self.node_factors_ = None
        self.energies_ = None
        return self

    # ------------------------------------------------------------------ the algorithm
    def _fit_validated(
        self, inputs: _FitInputs, cons: ConstraintSet, weighting: Weighting
    ) -> _EMResult:
        """The validated tuning: a settled clustering, the held-out search on it, one solve.

        1. A Cartesian elastic map (gains ``stretch_gain``, ``bend_gain``) runs Algorithm 1
           from the initial guess: its settled clustering says which samples each node stands
           for.
        2. Alpha and the gain (with ``tune_gain``, the gain alone at the fixed weights) are
           chosen on that clustering by the held-out criterion of :mod:`mcelmap.validation`,
           whose held-out reproductions are solves on it.
        3. The map is eq. (opt) solved once on it with the chosen weights, lambda and mu,
           as every reproduction is.

        Why not tune inside the EM: chosen at the initial guess's clustering, the weights were
        off (LASA SSE 30% above a settled clustering's choice); re-chosen at every iteration
        the clustering never settled; and EM with the chosen weights held drifts along the
        curve when w_X is small (LASA SSE rose 40% from iteration 10 to 20).
        """
        pilot = MCElmap(
            n_nodes=self.n_nodes, weighting="cartesian", stretch_gain=self.stretch_gain,
            bend_gain=self.bend_gain, coordinate_scale=self.coordinate_scale,
            max_iter=self.max_iter, tol=self.tol,
        )  # fmt: skip
        settled = pilot._expectation_maximization(
            inputs, inputs.reference, cons, resolve_weighting("cartesian")
        )
        stats = settled.problem.stats
        ops = inputs.ops
        power, factors, betas, chosen = self._tune_validated(inputs, settled, weighting)
        problem = ClusteredProblem(ops, stats, node_factors=None if power == 0 else factors)
        nodes = problem.solve(make_solver(cons), chosen.weights, chosen.stretch, chosen.bend)
        record = IterationRecord(
            iteration=len(settled.history) + 1,
            energies=energies(
                ops, stats, nodes, chosen.weights, chosen.stretch, chosen.bend,
                problem.node_factors,
            ),  # fmt: skip
            n_reassigned=0,
            weights=chosen.weights,
            stretch=chosen.stretch,
            bend=chosen.bend,
            alphas=chosen.alphas,
            alpha_evaluations=chosen.alpha_evaluations,
            node_shift=0.0,
        )
        return _EMResult(
            nodes=nodes,
            history=[*settled.history, record],
            unsettled=settled.unsettled,
            converged=settled.converged,
            betas=betas,
            problem=problem,
            gains=chosen.gains,
            validation_score=chosen.validation_score,
            labels=settled.labels,
            node_power=power,
        )

    def _expectation_maximization(
        self, inputs: _FitInputs, nodes: np.ndarray, cons: ConstraintSet, weighting: Weighting
    ) -> _EMResult:
        """Algorithm 1 from ``nodes``, ``weighting`` choosing the weights at every iteration."""
        data, ops, m = inputs.data, inputs.ops, self.n_nodes
        solver = make_solver(cons)
        assignment = NodeAssignment(data.points)
        labels = assignment.assign(nodes)
        history: list[IterationRecord] = []
        hyper = None
        used = weighting.coordinates()
        betas = np.full(3, 1 / 3)
        spread = float(np.sqrt(np.mean(np.var(data.points, axis=0))))
        for iteration in range(1, self.max_iter + 1):
            stats = cluster_statistics(data, labels, m)
            problem = ClusteredProblem(ops, stats, used)
            start = nodes
            # Fixed weights need betas only for the record: computed once, after the loop.
            if weighting.scales_by_beta:
                betas = scaling_factors(demonstration_residuals(ops, stats, nodes))
            hyper = self._tune(
                _TuningStep(inputs, betas, problem, stats, nodes, solver), hyper, weighting
            )
            nodes = problem.solve(solver, hyper.weights, hyper.stretch, hyper.bend)
            new_labels = assignment.assign(nodes)
            reassigned = int(np.count_nonzero(new_labels != labels))
            moved = float(np.sqrt(np.mean(np.sum((nodes - start) ** 2, axis=1))))
            shift = moved / spread if spread > 0 else 0.0
            converged = reassigned == 0 or shift <= self.tol
            history.append(
                IterationRecord(
                    iteration=iteration,
                    energies=energies(ops, stats, nodes, hyper.weights, hyper.stretch, hyper.bend),
                    n_reassigned=reassigned,
                    weights=hyper.weights,
                    stretch=hyper.stretch,
                    bend=hyper.bend,
                    alphas=hyper.alphas,
                    alpha_evaluations=hyper.alpha_evaluations,
                    node_shift=shift,
                )
            )
            if converged:
                break
            labels = new_labels
        if not weighting.scales_by_beta:
            betas = scaling_factors(demonstration_residuals(ops, stats, start))
        if reassigned:
            # The last M-step's clustering is not the fitted map's: reproduce() needs the latter.
            problem = ClusteredProblem(ops, cluster_statistics(data, new_labels, m), used)
        return _EMResult(
            nodes=nodes,
            history=history,
            unsettled=reassigned,
            converged=converged,
            betas=betas,
            problem=problem,
            gains=hyper.gains,
            validation_score=hyper.validation_score,
            labels=new_labels,
            node_power=None,
        )

    def _alpha_search(self, weighting: Weighting) -> tuple[int, float]:
        """The alpha grid's divisions and the final step: the parameters, else the
        weighting's defaults."""
        divisions, tol = weighting.alpha_search
        return (
            divisions if self.alpha_divisions is None else self.alpha_divisions,
            tol if self.alpha_tol is None else self.alpha_tol,
        )

    def _tune(
        self, step: _TuningStep, previous: _Hyperparameters | None, weighting: Weighting
    ) -> _Hyperparameters:
        """Lines 15-18 of Algorithm 1: weights (beta, alpha) and smoothing (lambda, mu)."""
        if self.smoothing_update == "initial" and previous is not None:
            terms = previous.smoothing_terms
        else:
            terms = _SmoothingTerms(
                approximation_residuals(step.inputs.ops, step.stats, step.nodes),
                *smoothing_energies(step.nodes),
            )
        gains = (float(self.stretch_gain), float(self.bend_gain))

        def smoothing(weights: np.ndarray) -> tuple[float, float]:
            return self._smoothing(weights, terms, gains)

        choice = weighting.choose(
            step.betas,
            lambda: _alpha_objective(step, smoothing),
            None if previous is None else previous.alphas,
            self._alpha_search(weighting),
        )
        stretch, bend = smoothing(choice.weights)
        return _Hyperparameters(
            choice.weights, stretch, bend, choice.alphas, choice.evaluations, terms, gains
        )

    def _tune_validated(
        self,
        inputs: _FitInputs,
        settled: _EMResult,
        weighting: Weighting,
    ) -> tuple[float, np.ndarray, np.ndarray, _Hyperparameters]:
        """The node power, alpha and the gain by the held-out criterion, for the settled
        pilot's clustering: (power, its (3, M) node factors, its (3,) betas at the settled
        map, the hyperparameters); eqs. (calc-lambda), (calc-mu) read the initial guess.
        Powers are tried in ascending order, so a tie goes to the smaller (constant weights
        first). Every option is scored alike: each held-out sample weighed by the
        demonstrations' agreement at its node. A fixed weighting (``tune_gain``) keeps its
        weights and constant node factors and chooses the gain alone."""
        reference, ops, stats = inputs.reference, inputs.ops, settled.problem.stats
        kappa = agreement(stats.demo_counts, stats.demo_sums)
        node_squared_norms = np.bincount(
            settled.labels, (inputs.data.points**2).sum(axis=1), minlength=self.n_nodes
        )
        fixed = weighting.fixed_weights
        powers = [0.0] if fixed is not None else np.unique(np.asarray(self.node_powers, float))
        options = []
        for power in powers:
            factors = node_factors(stats.demo_counts, stats.demo_sums, float(power))
            betas = scaling_factors(demonstration_residuals(ops, stats, settled.nodes, factors))
            problems = HeldOutProblems(
                ops, stats, inputs.ends, node_squared_norms, reference, float(power), kappa
            )
            options.append((float(power), factors, betas, problems))
        gains = np.asarray(self.gains, dtype=np.float64)
        if fixed is not None:
            search = validated_gain(options[0][3], fixed / fixed.sum(), gains)
        else:
            divisions, tol = self._alpha_search(weighting)
            search = validated_search(
                [(problems, betas) for _, _, betas, problems in options], gains, divisions, tol
            )
        power, factors, betas, _ = options[search.choice]
        weights = fixed / fixed.sum() if fixed is not None else weights_from_alphas(
            search.alphas, betas
        )
        terms = _SmoothingTerms(
            approximation_residuals(ops, stats, reference, factors),
            *smoothing_energies(reference),
        )
        gains = (search.gain, search.gain)
        stretch, bend = self._smoothing(weights, terms, gains)
        hyper = _Hyperparameters(
            weights, stretch, bend, search.alphas, search.n_candidates, terms, gains,
            search.score,
        )  # fmt: skip
        return power, factors, betas, hyper

    def _smoothing(
        self, weights: np.ndarray, terms: _SmoothingTerms, gains: tuple[float, float]
    ) -> tuple[float, float]:
        """lambda and mu: eqs. (calc-lambda), (calc-mu) unless fixed by the parameters."""
        auto = smoothing_coefficients(
            weights, terms.residuals, terms.edge_energy, terms.rib_energy, *gains
        )
        return (
            auto[0] if self.stretch == "auto" else float(self.stretch),
            auto[1] if self.bend == "auto" else float(self.bend),
        )


@dataclass(frozen=True)
class _FitInputs:
    """What the EM and the tuning of one fit read: the stacked demonstrations, the map's
    operators, each demonstration's (2, d) first and last sample (N, 2, d), and the initial
    guess (M, d), where eqs. (calc-lambda), (calc-mu) read the map."""

    data: DemonstrationSet
    ops: NodeOperators
    ends: np.ndarray
    reference: np.ndarray


@dataclass(frozen=True)
class _TuningStep:
    """What the tuning of one EM iteration reads: the fit's inputs, the (3,) betas, the
    clustered problem of this E-step, its statistics, the map it starts from (M, d) and the
    constraints' solver."""

    inputs: _FitInputs
    betas: np.ndarray
    problem: ClusteredProblem
    stats: ClusterStatistics
    nodes: np.ndarray
    solver: EqualitySolver | ConicSolver


def _alpha_objective(
    step: _TuningStep, smoothing: Callable[[np.ndarray], tuple[float, float]]
) -> Callable[[np.ndarray], float]:
    """Eq. (alphas)'s objective of alpha for one E-step: sum_j J_X(D_j) = sum_i a_i |y_i|^2
    - 2 c_i . y_i + const at the map y(alpha) solved with w = alpha / beta and the smoothing
    that goes with w, the per-demonstration clusterings of this E-step held fixed."""
    stats, betas = step.stats, step.betas
    a = (stats.demo_counts**2).sum(axis=0)
    c = np.einsum("jm,jmd->md", stats.demo_counts, stats.demo_sums[0])

    def objective(alphas: np.ndarray) -> float:
        weights = weights_from_alphas(alphas, betas)
        stretch, bend = smoothing(weights)
        try:
            y = step.problem.solve(step.solver, weights, stretch, bend)
        except SingularSystemError:
            # A singular candidate (alpha_X = 0 with nothing pinned) has no map.
            return np.inf
        return float(a @ (y * y).sum(axis=1) - 2.0 * (c * y).sum())

    return objective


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
    smoothing_terms: _SmoothingTerms
    gains: tuple[float, float]
    validation_score: float | None = None


@dataclass(frozen=True)
class _EMResult:
    nodes: np.ndarray
    history: list[IterationRecord]
    unsettled: int  # samples that changed node after the last M-step: 0 once settled
    converged: bool  # the last M-step moved the nodes by at most tol, or nothing changed
    betas: np.ndarray
    problem: ClusteredProblem  # of the clustering of ``nodes``
    gains: tuple[float, float]
    validation_score: float | None
    labels: np.ndarray  # (P,) the clustering of ``nodes``
    node_power: float | None  # the validated node factors' exponent
