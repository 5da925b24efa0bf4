"""What the paper authors' published MC-Elmap code computes, reproduced with this package's parts.

The reference is github.com/brenhertel/MC-Elmap at commit 289dbd1: ``scripts/mc_elmap.py``
(class ``MC_elmap``), ``scripts/downsampling.py`` (``DouglasPeuckerPoints``), and the drivers
``scripts/mc_rail.py`` (``rail_pressing`` ...) and ``scripts/mc_elmap_lasa.py``
(``main_lasa``). Their code builds dense (Md x Md) matrices and hands every M-step to cvxpy +
OSQP; :class:`AuthorsMCElmap` computes the same quantities with the banded solvers of
:mod:`mcelmap.problem`, exactly rather than to OSQP's tolerance, in milliseconds.

How their code departs from the paper's text (each reproduced here):

1. **alpha never moves** (``MC_elmap.calc_parameters``, called by SLSQP in
   ``MC_elmap.setup_problem``): the objective solves the map for the candidate alpha but then
   scores ``self.nodes``, the map already solved, so it is constant in alpha. SLSQP starts
   from ``(spatial, tangent, shape) = (1, 1, 1)`` (the ``__init__`` defaults), sees a zero
   gradient and only projects onto sum(alpha) = 1: alpha = (1/3, 1/3, 1/3) from the first
   iteration on. The weights are w = alpha / beta (``MC_elmap.calc_weights``), not normalised;
   we normalise them to sum 1, which does not change the map because lambda and mu are
   re-tuned in proportion to w (point 5). Their ``weighting='auto'`` is therefore the beta
   scaling alone, alpha held at 1/3: here ``weighting="beta-only"``, the name that means the
   same in :class:`~mcelmap.MCElmap` (``"auto"`` there is the paper's alpha search, which
   their code never runs; see :mod:`mcelmap.weighting`). Fixed weights are their
   ``'half-auto'`` mode: w as given, betas left at 1.0, lambda and mu still tuned.
2. **Differential targets per sample** (``gen_tangent``, ``gen_laplacian``,
   ``MC_elmap.transform_tangent``, ``MC_elmap.transform_laplacian``): each demonstration is
   transformed by the tangent and Laplacian operators of its own T_i samples, with no
   rescaling to the node spacing (``coordinate_scale="as-printed"`` of
   :func:`mcelmap.demonstrations.stack_demonstrations`); the first sample of every
   demonstration has tangent 0.
3. **Smoothing with the differential operators** (``MC_elmap.__init__``, ``E`` / ``E_cvx`` and
   ``R`` / ``R_cvx``): ``E`` is the square tangent operator of the nodes (first row zero), so
   ||E y||^2 is the paper's stretching energy; ``R`` is the square Laplacian of the nodes
   (rows 1/2 [1 -2 1], first row [-1 1], last row [1 -1]), not the paper's rib matrix
   [1 -2 1]: the bending energy is a quarter of the squared second differences plus the first
   and last edges squared. The same E and R give the nodes' tangent and Laplacian in the
   approximation terms (``MC_elmap.setup_problem``), i.e. the operators of
   :class:`mcelmap.problem.NodeOperators` for both.
4. **Unsquared norms, and a broadcasting slip in the betas**. ``MC_elmap.calc_scaling_factors``
   sums over demonstrations j the norm (not its square) of ``A_j @ D_k y - B_j @ g_kj``; there
   ``A_j @ ...`` has shape (Md, 1) and ``B_j @ np.reshape(...)`` shape (Md,), so numpy forms
   the (Md, Md) matrix of all differences u_a - v_b and takes its Frobenius norm:
   J_k(D_j) = ||u 1' - 1 v'||_F, where u = W_j A_k y and v = K_j D_k,j are flattened
   (:func:`authors_residuals`). ``MC_elmap.smoothing_autotuning`` uses plain unsquared norms
   (no slip: its targets are (P d, 1) columns):
   lambda = 10 sum_k w_k ||W A_k y - K g_k|| / ||E y||, mu likewise with ||R y||; both 1 if
   the approximation cost is 0.
5. **lambda_0 = mu_0 = 10, re-tuned at every iteration** (``MC_elmap.smoothing_autotuning``,
   ``stretch_mult = bend_mult = 10``, called from every ``MC_elmap.setup_problem``, in
   ``'auto'`` and ``'half-auto'`` alike), at the current map. The constructor's
   ``stretch`` / ``bend`` values are overwritten before the first solve.
6. **Ten EM iterations, no convergence test** (``MC_elmap.solve_problem(iters=10)``), each:
   cluster at the current nodes, betas, weights, lambda, mu (``setup_problem``), then solve.
   Initial nodes: ``DouglasPeuckerPoints(trajs[0], n)`` of ``scripts/downsampling.py``, which
   has no tolerance: starting from the first and last sample it inserts, one at a time, the
   sample farthest (perpendicular distance to the infinite line through its segment's ends)
   until there are exactly n (:func:`douglas_peucker_points`). The loop ends each iteration
   with ``setup_problem`` at the new nodes, so the weights, betas, lambda and mu their object
   holds at the end are those of the final map, not those of the last solve
   (:class:`AuthorsMCElmap` reports both).
7. **Reproduction reruns the whole EM** (``rail_pressing`` in ``mc_rail.py``, ``main_lasa``
   in ``mc_elmap_lasa.py``): a new ``MC_elmap`` per start, ``setup_problem``,
   ``set_constraints``, ``solve_problem``: the EM from the Douglas-Peucker nodes with the
   constraints in all ten M-steps (``MC_elmap.calc_consts``: |y_i,c - z_c| <= 0 per
   coordinate, i.e. pinned; OSQP holds them to its tolerance, we exactly). The initial nodes
   are not moved to the constraints: the first clustering is of the unconstrained
   Douglas-Peucker nodes.

Also as in their code: one nearest-node clustering of all samples, ties to the lowest node
(``cluster``; the per-demonstration clusterings of ``calc_scaling_factors`` are its rows);
W holds the counts and K sums the samples, so the data terms ||W A_k y - K g_k||^2 weigh a
node's deviation from its cluster mean by the count squared, as the paper prints them.
"""

from __future__ import annotations

import bisect
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np

from mcelmap.clustering import ClusterStatistics, NodeAssignment, cluster_statistics
from mcelmap.constraints import AnyConstraint, ConstraintSet, compile_constraints
from mcelmap.demonstrations import (
    DemonstrationSet,
    stack_demonstrations,
    validate_demonstrations,
)
from mcelmap.errors import NotFittedError
from mcelmap.parameters import Interval, Options, WeightTriple, validate_parameters
from mcelmap.problem import ClusteredProblem, NodeOperators, make_solver, node_operators
from mcelmap.tuning import scaling_factors
from mcelmap.weighting import Weighting, resolve_weighting

#: Named weightings: "beta-only" is their ``weighting='auto'`` (alpha held at 1/3,
#: w = alpha / beta, as :class:`mcelmap.weighting.BetaOnly`); "uniform" and "cartesian" are
#: the fixed weights of their LASA script ('half-auto').
WEIGHTINGS = ("beta-only", "uniform", "cartesian")
#: Old names still accepted, with a FutureWarning: "auto" was this class's name for
#: "beta-only", which clashed with MCElmap's "auto" (the paper's alpha search).
DEPRECATED_WEIGHTINGS = {"auto": "beta-only"}


# ---------------------------------------------------------------------------------- pieces
def douglas_peucker_points(curve: np.ndarray, n_points: int) -> np.ndarray:
    """``DouglasPeuckerPoints`` of their ``downsampling.py``: (T, d) -> (n_points, d).

    Starts from samples 0 and T-1; each step inserts the sample of largest perpendicular
    distance to the line through the ends of the segment that contains it (a segment holds
    the samples from its first end up to, not including, its last end). Ties go to the lowest
    sample index; a segment whose ends coincide (NaN distances) offers nothing, and when no
    sample is off its line, sample 0 is inserted again, as theirs does. Returns the curve's
    samples in index order, in the curve's units. Distances follow their formula, vectorised:
    on samples collinear to within rounding, near-ties may be ordered differently.
    """
    curve = np.asarray(curve, dtype=np.float64)
    n_samples = curve.shape[0]
    inds = [0, n_samples - 1]
    # dist[i]: distance of sample i to its segment's line; the last sample is in no segment.
    dist = np.zeros(n_samples)

    def update(start: int, end: int) -> None:
        if end <= start:
            return
        p1, p2 = curve[start], curve[end]
        with np.errstate(invalid="ignore", divide="ignore"):
            direction = (p2 - p1) / np.linalg.norm(p2 - p1)
            offsets = p1 - curve[start:end]
            perp = offsets - (offsets @ direction)[:, None] * direction
            d = np.sqrt((perp * perp).sum(axis=1))
        dist[start:end] = np.where(np.isnan(d), 0.0, d)  # NaN > dmax is False in theirs

    update(0, n_samples - 1)
    while len(inds) < n_points:
        index = int(np.argmax(dist))  # the first maximum; 0 when every distance is 0
        position = bisect.bisect_right(inds, index)
        start, end = inds[position - 1], inds[position]
        inds.insert(position, index)
        update(start, index)
        update(index, end)
    return curve[inds].copy()


def authors_residuals(coords: np.ndarray, stats: ClusterStatistics) -> np.ndarray:
    """(3,) ``calc_scaling_factors``' errors: sum_j ||u_j 1' - 1 v_j'||_F per coordinate k.

    ``coords`` (3, M, d) are the nodes in Cartesian, tangent and Laplacian coordinates; for
    demonstration j, u_j = W_j A_k y and v_j = K_j D_k,j, each flattened to n = M d values.
    The (n, n) matrix of differences u_a - v_b, which their numpy broadcasting builds, has
    squared Frobenius norm n sum (u - mean u)^2 + n sum (v - mean v)^2 + n^2 (mean u - mean
    v)^2, which is evaluated here without forming it. Units: the demonstrations' units.
    """
    u = stats.demo_counts[None, :, :, None] * coords[:, None]  # (3, N, M, d)
    v = stats.demo_sums
    n = u.shape[2] * u.shape[3]
    u, v = u.reshape(3, -1, n), v.reshape(3, -1, n)
    u_mean, v_mean = u.mean(axis=2), v.mean(axis=2)
    squared = (
        n * ((u - u_mean[..., None]) ** 2).sum(axis=2)
        + n * ((v - v_mean[..., None]) ** 2).sum(axis=2)
        + n**2 * (u_mean - v_mean) ** 2
    )
    return np.sqrt(squared).sum(axis=1)


def authors_smoothing(
    weights: np.ndarray,
    coords: np.ndarray,
    stats: ClusterStatistics,
    stretch_gain: float,
    bend_gain: float,
) -> tuple[float, float]:
    """(lambda, mu) of ``smoothing_autotuning``: gain * sum_k w_k ||W A_k y - K g_k|| over
    ||E y|| (lambda) and over ||R y|| (mu), all norms unsquared, at the map whose (3, M, d)
    coordinates are ``coords``; E y and R y are its tangent and Laplacian coordinates.

    Both are 1 when the approximation cost is 0, as in theirs; where theirs would divide by
    a zero ||E y|| or ||R y|| (all nodes on one point / one line) the coefficient is 1 too.
    """
    diff = stats.counts[None, :, None] * coords - stats.sums
    approximation = float(weights @ np.sqrt((diff**2).sum(axis=(1, 2))))
    if not approximation > 0:
        return 1.0, 1.0
    edge, rib = np.sqrt((coords[1] ** 2).sum()), np.sqrt((coords[2] ** 2).sum())
    stretch = stretch_gain * approximation / edge if edge > 0 else 1.0
    bend = bend_gain * approximation / rib if rib > 0 else 1.0
    return stretch, bend


# ---------------------------------------------------------------------------------- estimator
@dataclass(frozen=True)
class AuthorsIterationRecord:
    """The hyperparameters of one M-step, computed at the nodes it started from.

    ``weights`` (3,) sum to 1; ``raw_weights`` (3,) are what their code uses (alpha / beta,
    or the given weights), so their printed lambda is ``stretch * raw_weights.sum()`` (and mu
    likewise); ``betas`` (3,) are 1 for fixed weightings, which their code never scales.
    ``stretch`` (lambda) and ``bend`` (mu) go with the normalised ``weights``.
    """

    iteration: int
    weights: np.ndarray
    raw_weights: np.ndarray
    betas: np.ndarray
    stretch: float
    bend: float


@dataclass(frozen=True)
class _AuthorsInputs:
    """What their EM reads: the stacked demonstrations, the Douglas-Peucker initial nodes
    (M, d) and the weighting (beta-only, or fixed weights)."""

    data: DemonstrationSet
    initial: np.ndarray
    weighting: Weighting


@dataclass(frozen=True)
class _AuthorsResult:
    nodes: np.ndarray
    history: list[AuthorsIterationRecord]
    final: AuthorsIterationRecord | None


class AuthorsMCElmap:
    """MC-Elmap as the authors' published code computes it (see the module docstring).

    Parameters
    ----------
    n_nodes:
        M, the number of nodes (>= 3; their scripts use 100).
    n_iter:
        EM iterations (M-steps), all run: there is no convergence test (theirs: 10).
    stretch_gain, bend_gain:
        The multipliers of their smoothing rule (``stretch_mult``, ``bend_mult`` = 10): lambda
        = stretch_gain * (approximation norm) / ||E y||, mu with ||R y||, every iteration.
    weighting:
        ``"beta-only"`` (their ``'auto'``: alpha = 1/3, w = alpha / beta re-scaled every
        iteration), ``"uniform"`` (1/3 each), ``"cartesian"`` (1, 0, 0), or explicit
        (w_X, w_T, w_L) >= 0 with a positive sum (their ``'half-auto'``: w fixed, lambda and
        mu tuned). ``"auto"``, this class's former name for ``"beta-only"``, is still taken,
        with a FutureWarning (``"auto"`` of :class:`~mcelmap.MCElmap` is another thing).

    Attributes
    ----------
    nodes_ : (M, d) the fitted map (the last M-step's solution), in the demonstrations' units.
    weights_, betas_, stretch_, bend_ : what their object holds after ``solve_problem``: the
        (3,) weights (normalised to sum 1), (3,) betas, lambda and mu that the
        ``setup_problem`` after the last solve computes at ``nodes_`` (their loop ends each
        iteration with one). The M-step that produced ``nodes_`` used ``history_[-1]``'s.
        Their EM does not settle, so the two differ (on RAIL PRESSING w_T swings between
        0.07 and 0.2 from one iteration to the next). Betas are ones for fixed weightings.
    alphas_ : (3,) (1/3, 1/3, 1/3) for "beta-only", else the given weights (normalised).
    first_betas_ : (3,) the betas of the first M-step, at the Douglas-Peucker nodes.
    n_iter_ : M-steps run (= n_iter); converged_ : always False (no test is made).
    history_ : list of :class:`AuthorsIterationRecord`, one per M-step, in order.
    n_features_in_ : d.
    """

    _parameter_constraints = {
        "n_nodes": [Interval(Integral, 3, None, closed="left")],
        "n_iter": [Interval(Integral, 1, None, closed="left")],
        "stretch_gain": [Interval(Real, 0, None, closed="neither")],
        "bend_gain": [Interval(Real, 0, None, closed="neither")],
        "weighting": [Options(WEIGHTINGS, deprecated=DEPRECATED_WEIGHTINGS), WeightTriple()],
    }

    def __init__(
        self,
        n_nodes: int = 100,
        n_iter: int = 10,
        stretch_gain: float = 10.0,
        bend_gain: float = 10.0,
        weighting: str | Sequence[float] = "beta-only",
    ) -> None:
        self.n_nodes = n_nodes
        self.n_iter = n_iter
        self.stretch_gain = stretch_gain
        self.bend_gain = bend_gain
        self.weighting = weighting

    def _resolved_weighting(self) -> Weighting:
        """Validate every parameter; the weighting's strategy (a deprecated name warns)."""
        validate_parameters(self)
        weighting = self.weighting
        if isinstance(weighting, str) and weighting in DEPRECATED_WEIGHTINGS:
            new = DEPRECATED_WEIGHTINGS[weighting]
            warnings.warn(
                f"AuthorsMCElmap(weighting={weighting!r}) is now weighting={new!r}, the name "
                f"it has in MCElmap too ('auto' there is the paper's alpha search)",
                FutureWarning,
                stacklevel=3,
            )
            weighting = new
        return resolve_weighting(weighting)

    # ------------------------------------------------------------------ public API
    def fit(
        self,
        demos: Sequence[np.ndarray] | np.ndarray,
        constraints: Iterable[AnyConstraint] | None = None,
    ) -> AuthorsMCElmap:
        """Fit to demonstrations (a list of (T_i, d) arrays) under ``constraints`` (held in
        every M-step): ``n_iter`` EM iterations from the Douglas-Peucker nodes of the first
        demonstration. (Their code needs all T_i equal; this one does not.) A fit that raises
        changes nothing: the model keeps its previous fit, or stays unfitted."""
        weighting = self._resolved_weighting()
        demos = validate_demonstrations(demos)
        n_dims = demos[0].shape[1]
        cons = compile_constraints(constraints, self.n_nodes, n_dims)
        inputs = _AuthorsInputs(
            data=stack_demonstrations(demos, self.n_nodes, "as-printed"),
            initial=douglas_peucker_points(demos[0], self.n_nodes),
            weighting=weighting,
        )
        result = self._expectation_maximization(inputs, cons, final_setup=True)
        last = result.final
        # Only now, the fit having succeeded, is the fitted state replaced: a fit that raises
        # leaves the previous one whole.
        self._inputs = inputs  # what reproduce reruns the EM on
        self.n_features_in_ = n_dims
        self.nodes_ = result.nodes
        self.history_ = result.history
        self.n_iter_ = len(result.history)
        self.converged_ = False
        self.weights_ = last.weights
        fixed = weighting.fixed_weights
        self.alphas_ = weighting.alphas if fixed is None else fixed / fixed.sum()
        self.betas_ = last.betas
        self.first_betas_ = result.history[0].betas
        self.stretch_ = last.stretch
        self.bend_ = last.bend
        return self

    def reproduce(self, constraints: Iterable[AnyConstraint] | None) -> np.ndarray:
        """(M, d) map under ``constraints``: as their scripts do, the whole EM of :meth:`fit`
        is run again from the Douglas-Peucker nodes on the fitted demonstrations, with every
        hyperparameter re-tuned along the way; the fitted attributes are left as they are."""
        if not hasattr(self, "nodes_"):
            raise NotFittedError("this AuthorsMCElmap is not fitted yet: call fit(demos) first")
        cons = compile_constraints(constraints, self.n_nodes, self.n_features_in_)
        return self._expectation_maximization(self._inputs, cons).nodes

    # ------------------------------------------------------------------ the algorithm
    def _expectation_maximization(
        self, inputs: _AuthorsInputs, cons: ConstraintSet, final_setup: bool = False
    ) -> _AuthorsResult:
        """``solve_problem``: n_iter rounds of ``setup_problem`` (cluster, tune) and a solve.

        With ``final_setup``, also the ``setup_problem`` that their loop runs after the last
        solve, whose hyperparameters are the ones their object holds at the end."""
        ops = node_operators(self.n_nodes)
        # Their E and R are the nodes' tangent and Laplacian operators: T'T and L'L.
        smoothing = tuple(ops.gram_bands(np.ones(self.n_nodes), (1, 2)))
        solver = make_solver(cons)
        assignment = NodeAssignment(inputs.data.points)
        nodes = inputs.initial
        history: list[AuthorsIterationRecord] = []
        for iteration in range(1, self.n_iter + 1):
            record, problem = self._setup(inputs, iteration, nodes, assignment, ops, smoothing)
            nodes = problem.solve(solver, record.weights, record.stretch, record.bend)
            history.append(record)
        final = (
            self._setup(inputs, self.n_iter + 1, nodes, assignment, ops, smoothing)[0]
            if final_setup
            else None
        )
        return _AuthorsResult(nodes=nodes, history=history, final=final)

    def _setup(
        self,
        inputs: _AuthorsInputs,
        iteration: int,
        nodes: np.ndarray,
        assignment: NodeAssignment,
        ops: NodeOperators,
        smoothing: tuple[np.ndarray, np.ndarray],
    ) -> tuple[AuthorsIterationRecord, ClusteredProblem]:
        """``setup_problem`` at ``nodes`` (M, d): clustering, betas, weights, lambda, mu."""
        stats = cluster_statistics(inputs.data, assignment.assign(nodes), self.n_nodes)
        coords = ops.apply(nodes)  # (3, M, d)
        weighting = inputs.weighting
        if weighting.scales_by_beta:
            # (Floored at 1e-12 where theirs would divide by a zero beta.)
            betas = scaling_factors(authors_residuals(coords, stats))
            raw = weighting.alphas / betas
        else:
            betas, raw = np.ones(3), weighting.fixed_weights
        weights = raw / raw.sum()
        stretch, bend = authors_smoothing(weights, coords, stats, self.stretch_gain, self.bend_gain)
        record = AuthorsIterationRecord(iteration, weights, raw, betas, stretch, bend)
        return record, ClusteredProblem(ops, stats, smoothing=smoothing)
