"""Auto-tuning of the weights (eqs. betas, alphas) and of the smoothing (calc-lambda, calc-mu).

* beta_k = sum_j J_k(D_j) / sum_k' sum_j J_k'(D_j): the scale of each coordinate's residual.
* alpha on the simplex minimises sum_j J_X(D_j) at the map y(alpha) that solves eq. (opt)
  with weights w = alpha / beta (:func:`minimize_on_simplex`).
* lambda = lambda_0 (u_X + u_T + u_L) / ||E y||^2 and mu = mu_0 (u_X + u_T + u_L) / ||R y||^2,
  evaluated at the current map.

The weights are reported normalised to sum to 1 (as the paper's NShape example is): with the
smoothing auto-tuned, H and b of eq. (opt) are both linear in w, so the map does not depend
on the scale of w.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: A coordinate whose residual vanishes gets this share of the betas instead of 0, so that
#: its weight w = alpha / beta is large but finite.
BETA_FLOOR = 1e-12


def scaling_factors(residuals: np.ndarray) -> np.ndarray:
    """(3,) betas of eq. (betas) from the (3,) summed per-demonstration residuals.

    Betas are floored at ``BETA_FLOOR`` (then renormalised) so that a coordinate the map
    already matches exactly gets a large but finite weight; all-zero residuals give 1/3 each.
    """
    total = residuals.sum()
    if not total > 0:
        return np.full(3, 1.0 / 3.0)
    betas = np.maximum(residuals / total, BETA_FLOOR)
    return betas / betas.sum()


def weights_from_alphas(alphas: np.ndarray, betas: np.ndarray) -> np.ndarray:
    """w = alpha / beta, normalised to sum to 1."""
    raw = alphas / betas
    return raw / raw.sum()


def smoothing_coefficients(
    weights: np.ndarray,
    residuals: np.ndarray,
    edge_energy: float,
    rib_energy: float,
    stretch_gain: float,
    bend_gain: float,
) -> tuple[float, float]:
    """(lambda, mu) of eqs. (calc-lambda), (calc-mu).

    ``residuals`` are the (3,) unweighted approximation residuals at the current map, so
    ``weights @ residuals`` is u_X + u_T + u_L; ``edge_energy`` and ``rib_energy`` are
    ||E y||^2 and ||R y||^2 (:func:`mcelmap.energies.smoothing_energies`: 0 when a rounding
    error of 0). Where a ratio is undefined (the map fits the data exactly, its nodes coincide,
    or for mu they lie evenly spaced on a straight line) the gains themselves are used as
    lambda and mu.
    """
    approximation = float(weights @ residuals)
    if approximation > 0 and edge_energy > 0:
        stretch = stretch_gain * approximation / edge_energy
    else:
        stretch = stretch_gain
    if approximation > 0 and rib_energy > 0:
        bend = bend_gain * approximation / rib_energy
    else:
        bend = bend_gain
    return stretch, bend


@dataclass(frozen=True)
class SimplexSearchResult:
    """The best alpha found, its objective value and how many evaluations it took."""

    alphas: np.ndarray
    value: float
    n_evaluations: int


def simplex_grid(divisions: int) -> np.ndarray:
    """(K, 3) the points of the 2-simplex with coordinates in multiples of 1 / divisions."""
    i, j = np.meshgrid(np.arange(divisions + 1), np.arange(divisions + 1), indexing="ij")
    keep = i + j <= divisions
    i, j = i[keep], j[keep]
    return np.stack([i, j, divisions - i - j], axis=1) / divisions


#: The six moves e_a - e_b that keep a point on the simplex (the pattern searches' steps).
LATTICE_DIRECTIONS = np.array(
    [[1, -1, 0], [-1, 1, 0], [1, 0, -1], [-1, 0, 1], [0, 1, -1], [0, -1, 1]], dtype=np.float64
)


def minimize_on_simplex(
    objective: Callable[[np.ndarray], float],
    divisions: int = 10,
    tol: float = 1e-4,
    start: np.ndarray | None = None,
) -> SimplexSearchResult:
    """Minimise ``objective(alpha)`` over alpha >= 0, sum(alpha) = 1.

    A grid of the simplex in steps of 1 / ``divisions`` (skipped when ``start`` is given) finds
    the basin; a pattern search along the six lattice directions e_a - e_b, halving its step
    when no neighbour improves, refines it until the step is below ``tol``. The search is
    deterministic and needs no gradient, so it works as well when the inner problem is a
    conic one.
    """
    evaluations = 0

    def f(alpha: np.ndarray) -> float:
        nonlocal evaluations
        evaluations += 1
        return float(objective(alpha))

    if start is None:
        candidates = simplex_grid(divisions)
        values = np.array([f(a) for a in candidates])
        best = int(np.argmin(values))
        point, value = candidates[best], float(values[best])
    else:
        point = np.asarray(start, dtype=np.float64)
        value = f(point)
    step = 0.5 / divisions
    while step >= tol:
        moves = point + step * LATTICE_DIRECTIONS
        valid = (moves >= -1e-12).all(axis=1)
        moved = False
        best_value, best_move = value, None
        for move in moves[valid]:
            candidate = np.clip(move, 0.0, 1.0)
            candidate /= candidate.sum()
            v = f(candidate)
            if v < best_value:
                best_value, best_move = v, candidate
        if best_move is not None:
            point, value, moved = best_move, best_value, True
        if not moved:
            step /= 2
    return SimplexSearchResult(alphas=point, value=value, n_evaluations=evaluations)
