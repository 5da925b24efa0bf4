"""The validated tuning: alpha and the smoothing gain chosen by leave-one-demonstration-out.

Why a new criterion
-------------------
The paper's eq. (alphas) scores a candidate alpha by sum_j J_X(D_j) of the map fitted to the
same demonstrations. Putting all weight on the Cartesian term minimises exactly that residual,
so the search ends at w = (1, 0, 0) on every input (measured: 25 of 25 LASA shapes, every
RAIL fit); and it leaves the smoothing gains lambda_0, mu_0 to a guess. Scored on the
training demonstrations themselves, any criterion also prefers the least smoothing.

The criterion
-------------
Leave one demonstration out: for every demonstration j, the model of the other demonstrations
reproduces the skill pinned at D_j's first and last samples, and is scored by how far D_j's
samples lie from it. The clustering is held (the settled clustering of a Cartesian map, see
:meth:`mcelmap.MCElmap.fit`), so the model without D_j is the M-step over the cluster
statistics minus D_j's share, and all N held-out reproductions of all candidates are banded
solves (:func:`solve_pinned_ends`), batched:

    C(alpha, g, p) = sum_j sum_{s in D_j} kappa_k(s) || y^(-j)_{k(s)} - x_s ||^2
                     /  sum_s kappa_k(s)

where k(s) is the node sample s is clustered to, kappa_i in (0, 1] how well the
demonstrations agree in Cartesian space at node i and p the exponent of the held-out model's
node factors (both :mod:`mcelmap.node_weights`, which gives the measurements behind them; the
measurements below are of the criterion before kappa and p, every kappa_i = 1 and p = 0), and
y^(-j) solves eq. (opt) with the weights
w = alpha / beta (normalised), lambda = g (w . u^(-j)) / ||E y0||^2 and
mu = g (w . u^(-j)) / ||R y0||^2 (eqs. calc-lambda, calc-mu at the initial guess y0, with the
approximation residuals u^(-j) of the held-out statistics), pinned at D_j's ends.
:attr:`ValidationResult.score` is sqrt(C): a (kappa-weighted) RMS distance in the data's units. The
criterion is time-free: a sample is compared with the node it is clustered to, not with the
node of its time index. Alpha is searched with alpha_X >= the search's final step, since
the unpinned fit needs w_X > 0.

Measured before choosing it (``reproduce`` from each demonstration's own ends; RAIL pressing
users 1..8, LASA's 25 shapes with the paper's pins, against Cartesian and uniform maps at
gain 2, whose mean Fréchet / SSE / angular distance are 3.22 / 1184 / 0.185 and
3.20 / 1162 / 0.183):

* time-aligned instead (the held-out demonstration resampled to the nodes by time, MCCB's
  meta-objective held out): LASA 3.24 / 1092 / 0.176, but on RAIL pressing it chose
  tangent-heavy weights whose reproductions pass 10-25 mm above the first button in all 47
  start-pose fits: the users press at different times, and a mean in time has no dip;
* time-free (this one): LASA 3.16 / 1133 / 0.176; all 47 pressing reproductions of the
  start-pose fits come down at least 5 mm into the first cap (geometrically: within its
  radius, below 9 mm above the marker); in the placement groups (three start poses 15-30 cm
  apart in one model) it prefers shape weights (w_X < 0.01) that carry the demonstrations'
  shape to a new start better, and none comes that low;
* tuned inside the EM instead of on a settled clustering: at the initial guess's clustering
  LASA SSE was 30% higher; re-chosen at every iteration the clustering never settled.

A fixed weighting with ``tune_gain=True`` (the benchmark's Cartesian and uniform maps) keeps
its weights and constant node factors and searches the gain alone, on the grid
(:func:`validated_gain`).

With a single demonstration nothing can be left out: it is scored against its own
reproduction (in-sample), and :class:`SingleDemonstrationWarning` says so.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mcelmap import _banded
from mcelmap.clustering import ClusterStatistics
from mcelmap.energies import smoothing_energies
from mcelmap.node_weights import held_out_factors
from mcelmap.problem import NodeOperators
from mcelmap.tuning import LATTICE_DIRECTIONS, simplex_grid

#: Default candidate smoothing gains (lambda_0 = mu_0 = g): 0.01 .. 10, 2 per decade.
DEFAULT_GAINS = tuple(float(g) for g in np.round(np.logspace(-2, 1, 7), 6))


class SingleDemonstrationWarning(UserWarning):
    """The validated tuning had one demonstration, so it could only score in-sample."""


@dataclass(frozen=True)
class ValidationResult:
    """The chosen option, alpha (3,) (None for fixed weights) and gain, the score sqrt(C)
    (data units) and the work done."""

    alphas: np.ndarray | None
    gain: float
    score: float
    n_candidates: int
    held_out: bool
    #: Index of the chosen option of :func:`validated_search`'s candidates.
    choice: int


def solve_pinned_ends(band: np.ndarray, rhs: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Batched minimisers of y' H y - 2 b' y with the first and last node pinned.

    Parameters
    ----------
    band:
        (B, 3, M) upper bands of symmetric positive definite H (LAPACK's upper form, see
        :mod:`mcelmap.problem`), half-bandwidth 2.
    rhs:
        (B, M, d) right-hand sides b.
    ends:
        (B, 2, d) the pinned first and last nodes.

    Returns
    -------
    (B, M, d) the solutions, NaN where H is not positive definite. The free block, nodes
    1..M-2, is factorised by a banded Cholesky in the compiled kernel :mod:`mcelmap._banded`.
    """
    band = np.ascontiguousarray(band, dtype=np.float64)
    y = np.empty(rhs.shape)
    _banded.solve_pinned_ends(
        band,
        np.ascontiguousarray(rhs, dtype=np.float64),
        np.ascontiguousarray(ends, dtype=np.float64),
        y,
    )
    return y


class HeldOutProblems:
    """The N held-out M-steps of one clustering, ready to score many (alpha, gain) at once.

    Parameters
    ----------
    ops:
        The map's operators.
    stats:
        The clustering's per-demonstration statistics.
    ends:
        (N, 2, d) each demonstration's first and last sample (the held-out reproduction's
        pins).
    node_squared_norms:
        (M,) sum of ||x_s||^2 over the samples clustered to each node (the criterion's
        constant term).
    reference:
        (M, d) the map at which eqs. (calc-lambda), (calc-mu) are read (the initial guess).
    node_power:
        The exponent p of the held-out models' node factors (:mod:`mcelmap.node_weights`),
        each computed from its own N - 1 demonstrations; 0: constant weights.
    agreement:
        (M,) kappa, each node's weight in the score (:func:`mcelmap.node_weights.agreement`);
        None: every sample counts 1.
    """

    def __init__(
        self,
        ops: NodeOperators,
        stats: ClusterStatistics,
        ends: np.ndarray,
        node_squared_norms: np.ndarray,
        reference: np.ndarray,
        node_power: float = 0.0,
        agreement: np.ndarray | None = None,
    ) -> None:
        self.ops = ops
        n_demos = stats.demo_counts.shape[0]
        self.held_out = n_demos > 1
        counts, sums = stats.demo_counts, stats.demo_sums  # (N, M), (3, N, M, d)
        if self.held_out:
            train_counts = counts.sum(axis=0)[None] - counts
            train_sums = sums.sum(axis=1)[:, None] - sums
        else:
            train_counts, train_sums = counts, sums
        # (N, 3, M) each held-out model's node factors (ones for constant weights).
        factors = held_out_factors(counts, sums, node_power)
        # (N, 3, 3, M) the Gram band of each coordinate for each held-out statistic.
        grams = ops.gram_bands(factors * train_counts[:, None] ** 2)
        # (N, 3, M, d) A_k' diag(rho_k) W K g_k for each held-out statistic.
        rhs = ops.apply_transpose(
            (factors * train_counts[:, None])[..., None] * np.moveaxis(train_sums, 1, 0)
        )
        coords = ops.apply(reference)  # (3, M, d)
        diff = train_counts[None, :, :, None] * coords[:, None] - train_sums  # (3, N, M, d)
        # (N, 3) u_k of each held-out model, its node factors included.
        self.residuals = (np.moveaxis(factors, 0, 1) * (diff**2).sum(axis=3)).sum(axis=2).T
        self.edge, self.rib = smoothing_energies(reference)
        self.ends = ends
        kappa = np.ones(counts.shape[1]) if agreement is None else agreement
        # The scored demonstration's own share of each cluster, weighed by kappa.
        scored_counts = counts * kappa  # (N, M)
        scored_sums = sums[0] * kappa[:, None]  # (N, M, d)
        self.squared_norm = float(kappa @ node_squared_norms)
        self.n_samples = float(scored_counts.sum())
        # Laid out for score's batched matrix products, fold by fold: the five bands whose
        # combination is H (N, 5, 3 M: three Gram bands, E'E, R'R), the three right-hand sides
        # (N, 3, M d), and the scored counts and sums flattened like a held-out map (N, M d, 1).
        n_folds, m, d = len(ends), ops.n_nodes, ends.shape[-1]
        smoothing_bands = np.stack([ops.stretch_band.reshape(-1), ops.bend_band.reshape(-1)])
        self._bands_by_term = np.concatenate(
            [grams.reshape(n_folds, 3, 3 * m),
             np.broadcast_to(smoothing_bands, (n_folds, 2, 3 * m))], axis=1,
        )  # fmt: skip
        self._rhs_by_term = rhs.reshape(n_folds, 3, m * d)
        self._counts_per_entry = np.repeat(scored_counts, d, axis=1)[..., None]
        self._sums_flat = scored_sums.reshape(n_folds, m * d, 1)

    def smoothing(self, weights: np.ndarray, gains: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(C, N) lambda and mu for (C, 3) weights and (C,) gains."""
        approximation = weights @ self.residuals.T  # (C, N)
        stretch = gains[:, None] * approximation / self.edge if self.edge > 0 else gains[:, None]
        bend = gains[:, None] * approximation / self.rib if self.rib > 0 else gains[:, None]
        return np.broadcast_to(stretch, approximation.shape), np.broadcast_to(
            bend, approximation.shape
        )

    def score(self, weights: np.ndarray, gains: np.ndarray) -> np.ndarray:
        """(C,) the criterion C for (C, 3) normalised weights and (C,) gains (squared units)."""
        n_cand, n_demos = len(weights), len(self.ends)
        stretch, bend = self.smoothing(weights, gains)
        m = self.ops.n_nodes
        # Fold by fold (n, then candidate c): H = sum_k w_ck G_nk + lambda_cn E'E + mu_cn R'R
        # and b = sum_k w_ck b_nk, as batched matrix products.
        coefficients = np.empty((n_demos, n_cand, 5))
        coefficients[:, :, :3] = weights
        coefficients[:, :, 3] = stretch.T
        coefficients[:, :, 4] = bend.T
        band = np.matmul(coefficients, self._bands_by_term)  # (N, C, 3 M)
        rhs = np.matmul(weights, self._rhs_by_term)  # (N, C, M d)
        ends = np.broadcast_to(self.ends[:, None], (n_demos, n_cand, *self.ends.shape[1:]))
        with np.errstate(invalid="ignore", divide="ignore"):
            y = solve_pinned_ends(
                band.reshape(n_demos * n_cand, 3, m),
                rhs.reshape(n_demos * n_cand, m, -1),
                ends.reshape(n_demos * n_cand, 2, -1),
            ).reshape(n_demos, n_cand, -1)
            # sum_s ||y_k(s) - x_s||^2 = sum_i n_i |y_i|^2 - 2 y_i . S_i + sum_s |x_s|^2
            per_fold = np.matmul(y * y, self._counts_per_entry) - 2.0 * np.matmul(
                y, self._sums_flat
            )
        total = per_fold[..., 0].sum(axis=0) + self.squared_norm
        # Rounding can take an exact fit a hair below 0; a singular candidate is out.
        return np.where(np.isfinite(total), np.maximum(total, 0.0), np.inf) / self.n_samples


def validated_gain(
    problems: HeldOutProblems, weights: np.ndarray, gains: np.ndarray
) -> ValidationResult:
    """Minimise C over ``gains`` at fixed normalised ``weights`` (3,): the gain-only search
    of a fixed weighting (``MCElmap(tune_gain=True)``), every candidate in one batch, ties
    to the first. Unlike :func:`validated_search` it stays on the grid: the elastic maps'
    tuning scores the same candidates as the other baselines' grids (:mod:`mcelmap.tuner`)."""
    gains = np.asarray(gains, dtype=np.float64)
    values = problems.score(np.tile(np.asarray(weights, dtype=np.float64), (gains.size, 1)), gains)
    best = int(np.argmin(values))
    if not problems.held_out:
        _warn_in_sample("tune_gain=True")
    return ValidationResult(
        alphas=None,
        gain=float(gains[best]),
        score=float(np.sqrt(values[best])),
        n_candidates=int(gains.size),
        held_out=problems.held_out,
        choice=0,
    )


def _warn_in_sample(what: str) -> None:
    warnings.warn(
        f"{what} got one demonstration: nothing to leave out, so it was "
        "scored against its own reproduction, which favours the least smoothing; give two "
        "or more demonstrations, or fixed weights and gains",
        SingleDemonstrationWarning,
        stacklevel=6,  # the caller of MCElmap.fit
    )


def validated_search(
    candidates: Sequence[tuple[HeldOutProblems, np.ndarray]],
    gains: np.ndarray,
    alpha_divisions: int,
    alpha_tol: float,
) -> ValidationResult:
    """Minimise C over the candidate problems (one per node power), alpha on the simplex
    (w = alpha / beta) and the gain.

    ``candidates`` holds (held-out problems, their (3,) betas) per option. First, for each,
    every alpha of the simplex grid in steps of 1 / ``alpha_divisions`` with every gain of
    ``gains``, in one batch; the option with the lowest grid score is kept (ties to the
    first). Then a pattern search on it from its best grid point: the six lattice moves
    e_a - e_b of alpha and a step of log(gain) up and down, all neighbours in one batch,
    halving both steps when none improves, until the alpha step is below ``alpha_tol``. Gains
    stay within the range of ``gains``. Refining only the kept option costs one pattern search
    instead of one per option (the default fit: 60 -> 40 ms, median over the LASA shapes).
    """
    gains = np.asarray(gains, dtype=np.float64)
    low, high = float(gains.min()), float(gains.max())
    log_step = float(np.diff(np.log(gains)).min()) / 2 if gains.size > 1 else 0.0
    evaluated = 0

    def on_simplex(alphas: np.ndarray) -> np.ndarray:
        # alpha_X >= alpha_tol: a map without pins (the fit itself) needs w_X > 0.
        alphas = np.clip(alphas, [alpha_tol, 0.0, 0.0], 1.0)
        return alphas / alphas.sum(axis=1, keepdims=True)

    def evaluate(choice: int, alphas: np.ndarray, gain_values: np.ndarray) -> np.ndarray:
        nonlocal evaluated
        evaluated += len(alphas)
        problems, betas = candidates[choice]
        raw = alphas / betas
        return problems.score(raw / raw.sum(axis=1, keepdims=True), gain_values)

    grid = on_simplex(simplex_grid(alpha_divisions))
    alphas = np.repeat(grid, gains.size, axis=0)
    gain_values = np.tile(gains, len(grid))
    # If every candidate is singular, the first grid point of the first option stands.
    choice, point, gain, value = 0, alphas[0], float(gain_values[0]), np.inf
    for index in range(len(candidates)):
        values = evaluate(index, alphas, gain_values)
        best = int(np.argmin(values))
        if values[best] < value:
            choice = index
            point, gain, value = alphas[best], float(gain_values[best]), float(values[best])
    step = 0.5 / alpha_divisions
    while step >= alpha_tol:
        moves = np.vstack([point[None], point + step * LATTICE_DIRECTIONS])
        moves = on_simplex(moves[(moves >= -1e-12).all(axis=1)])
        factors = np.exp(np.array([-log_step, 0.0, log_step]))
        moved = np.repeat(moves, factors.size, axis=0)
        moved_gains = np.clip(np.tile(gain * factors, len(moves)), low, high)
        values = evaluate(choice, moved, moved_gains)
        best = int(np.argmin(values))
        if values[best] < value:
            point, gain, value = moved[best], float(moved_gains[best]), float(values[best])
        else:
            step, log_step = step / 2, log_step / 2
    held_out = candidates[choice][0].held_out
    if not held_out:
        _warn_in_sample("weighting='validated'")
    return ValidationResult(
        alphas=point,
        gain=gain,
        score=float(np.sqrt(value)),
        n_candidates=evaluated,
        held_out=held_out,
        choice=choice,
    )
