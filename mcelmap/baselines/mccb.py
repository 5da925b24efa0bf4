"""MCCB: Multi-Coordinate Cost Balancing (Ravichandar, Ahmadzadeh, Rana, Chernova, ICRA 2019).

The method as the authors' MATLAB code computes it (``cost_balancing.m``, ``alignDataset.m``,
``encoder/trainGMM*.m``, ``meta_optimization/objfcn.m``), step by step:

1. Preprocessing. Every demonstration is time-aligned to the first by DTW
   (:mod:`mcelmap.baselines.alignment`; the distance is between positions, the authors' time
   row being carried along but not compared; sample i of an aligned demonstration is the
   first of its samples that the warping path matches to sample i of the first
   demonstration), resampled to ``n_nodes`` samples, and smoothed
   with a ``smoothing_span``-sample moving average (MATLAB ``smooth``). *Choice*: the authors
   keep every ``floor(T / floor(0.1 T))``-th sample (1000 -> 100); we resample each aligned
   demonstration to ``n_nodes`` by normalised sample index instead, so that the path has
   ``n_nodes`` nodes like every other method (for LASA, 100 either way).
2. Three coordinate operators on M = ``n_nodes`` samples (:func:`mccb_operators`), as in the
   authors' code, which differ slightly from the T and L printed in the MC-Elmap paper
   (:mod:`mcelmap.operators`): position is the identity (M rows); the gradient G is the
   forward difference ``y_{i+1} - y_i`` with the last row dropped (M - 1 rows; the paper's T
   has M rows, the first of them zero);
   the Laplacian has rows ``-y_{i-1}/2 + y_i - y_{i+1}/2`` (the opposite sign of the paper's)
   with both boundary rows dropped (M - 2 rows).
3. In each space, a GMM of ``n_components`` full-covariance Gaussians (k-means initialised
   EM, :mod:`mcelmap.baselines.gmm`) on the points (time index t = 1..rows, coordinates) of
   all demonstrations; GMR at every t gives a mean mu_k(t) (d,) and a covariance
   Sigma_k(t) (d, d); ``R_k = chol(inv(blockdiag(Sigma_k(t))))`` (upper, per time step), and
   the cost of a path y (M, d) in space k is ``c_k(y) = sum_t || R_k(t) ((Phi_k y)_t -
   mu_k(t)) ||^2``.
4. Scaling: ``s_k`` is the mean of ``c_k`` over the preprocessed demonstrations, normalised to
   sum to 1.
5. Reproduction: ``min_y sum_k w_k c_k(y) / s_k`` subject to the pins, an equality-constrained
   least-squares problem, solved exactly by eliminating the pinned coordinates and a dense
   Cholesky solve of the reduced normal equations.
6. Weights (``weights="auto"``): on the simplex, by SQP (scipy SLSQP, bounds [0, 1] and
   ``sum w = 1``) minimising ``J(w) = sum_i || y_i(w) - D_i ||^2`` (an SSE), where D_i is
   preprocessed demonstration i and y_i(w) the reproduction pinned to D_i's first and last
   samples. *Choice*: the authors start from a random point of the simplex; we start from
   the uniform weights, so the fit is deterministic. ``J`` is divided by ``J(uniform)`` for
   the optimiser's tolerances; the gradient is by finite differences.

Weights, scales and spaces are ordered (position, gradient, Laplacian), like MC-Elmap's
(w_X, w_T, w_L); the authors' code orders them (Laplacian, gradient, position).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.optimize import OptimizeResult, minimize

from mcelmap.baselines._common import check_fitted, pin_constraints
from mcelmap.baselines.alignment import align_to_reference, moving_average
from mcelmap.baselines.gmm import GaussianMixture, fit_gmm, gmr
from mcelmap.constraints import Constraint
from mcelmap.demonstrations import resample, validate_demonstrations
from mcelmap.energies import ROUNDING_DIFFERENCES
from mcelmap.errors import (
    ConfigurationError,
    ConvergenceWarning,
    DemonstrationError,
    SingularSystemError,
)
from mcelmap.parameters import Boolean, Interval, Options, WeightTriple, validate_parameters

SPACES: tuple[str, ...] = ("position", "gradient", "laplacian")


def mccb_operators(n_nodes: int) -> tuple[sp.csr_array, sp.csr_array, sp.csr_array]:
    """The authors' operators for M = ``n_nodes`` samples: identity (M, M), gradient
    (M - 1, M) with rows ``y_{i+1} - y_i``, Laplacian (M - 2, M) with rows
    ``-y_{i-1}/2 + y_i - y_{i+1}/2`` (for i = 1 .. M - 2)."""
    m = n_nodes
    identity = sp.eye_array(m, format="csr")
    gradient = sp.diags_array(
        [-np.ones(m - 1), np.ones(m - 1)], offsets=[0, 1], shape=(m - 1, m), format="csr"
    )
    laplacian = sp.diags_array(
        [np.full(m - 2, -0.5), np.ones(m - 2), np.full(m - 2, -0.5)],
        offsets=[0, 1, 2],
        shape=(m - 2, m),
        format="csr",
    )
    return identity, gradient, laplacian


@dataclass(frozen=True)
class CoordinateModel:
    """The GMM / GMR encoding of the demonstrations in one coordinate space.

    Attributes
    ----------
    name : "position", "gradient" or "laplacian".
    operator : (r, M) sparse Phi_k, mapping a path (M, d) to its r coordinates (r, d).
    gmm : the mixture over (time index, coordinates), D = d + 1 variables.
    means : (r, d) GMR means mu_k(t), t = 1 .. r (units of the path, per sample).
    covariances : (r, d, d) GMR covariances Sigma_k(t).
    factors : (r, d, d) upper-triangular R_k(t), ``R^T R = inv(Sigma_k(t))``.
    """

    name: str
    operator: sp.csr_array
    gmm: GaussianMixture
    means: np.ndarray
    covariances: np.ndarray
    factors: np.ndarray

    def transform(self, paths: np.ndarray) -> np.ndarray:
        """(N, r, d) the coordinates of paths (N, M, d)."""
        n, m, d = paths.shape
        flat = self.operator @ paths.transpose(1, 0, 2).reshape(m, n * d)
        return flat.reshape(-1, n, d).transpose(1, 0, 2)

    def cost(self, paths: np.ndarray) -> np.ndarray:
        """(N,) c_k of each path (N, M, d): the Mahalanobis distance to the GMR."""
        residual = self.transform(paths) - self.means[None]
        z = np.einsum("rij,nrj->nri", self.factors, residual)
        return (z * z).sum(axis=(1, 2))

    def rounding_cost(self, noise: float) -> float:
        """The most that coordinates off by ``noise`` each (rounding) add to :meth:`cost`:
        ``sum_t ||R_k(t)||_F^2 d noise^2``."""
        return float((self.factors**2).sum() * self.means.shape[1] * noise**2)

    def quadratic(self) -> tuple[np.ndarray, np.ndarray, float]:
        """``(H, g, c)`` with ``c_k(y) = x^T H x - 2 g^T x + c`` for ``x = y.reshape(-1)``.

        H (M d, M d), g (M d,); x is time-major (node 0's d coordinates first).
        """
        r, d = self.means.shape
        blocks = sp.bsr_array((self.factors, np.arange(r), np.arange(r + 1)), shape=(r * d, r * d))
        design = (blocks @ sp.kron(self.operator, sp.eye_array(d), format="csr")).tocsr()
        target = blocks @ self.means.reshape(-1)
        return (design.T @ design).toarray(), design.T @ target, float(target @ target)


def _fit_space(
    name: str,
    operator: sp.csr_array,
    demos: np.ndarray,
    n_components: int,
    reg_covar: float,
    tol: float,
    max_iter: int,
    seed: int,
    noise: float,
) -> CoordinateModel:
    """The GMM / GMR encoding of ``demos`` (N, M, d) in one space; ``noise`` is the rounding
    error of a coordinate (:func:`coordinate_noise`)."""
    n, m, d = demos.shape
    rows = operator.shape[0]
    coords = (operator @ demos.transpose(1, 0, 2).reshape(m, n * d)).reshape(rows, n, d)
    time = np.arange(1, rows + 1, dtype=np.float64)
    data = np.concatenate(
        [np.tile(time, n)[:, None], coords.transpose(1, 0, 2).reshape(n * rows, d)], axis=1
    )
    if data.shape[0] < n_components:
        raise ConfigurationError(
            f"MCCB: n_components={n_components} Gaussians need at least as many points, but "
            f"the {name} space has {n} demonstration(s) x {rows} samples; use more nodes or "
            f"fewer components"
        )
    model = fit_gmm(
        data,
        n_components,
        reg_covar=reg_covar,
        tol=tol,
        max_iter=max_iter,
        seed=seed,
        noise=np.array([0.0, *np.full(d, noise)]),  # time is exact
    )
    means, covariances = gmr(model, time)
    try:
        factors = np.linalg.cholesky(np.linalg.inv(covariances)).transpose(0, 2, 1)
    except np.linalg.LinAlgError as exc:
        raise SingularSystemError(
            f"MCCB: the GMR covariance of the {name} space is not positive definite: {exc}"
        ) from exc
    return CoordinateModel(name, operator, model, means, covariances, factors)


def coordinate_noise(demos: np.ndarray) -> float:
    """The rounding error of the coordinates of ``demos`` (N, M, d): differences of positions
    up to max|demos| (on straight lines their gradients vary by at most 0.8 eps max|demos|,
    measured), so the threshold below which a spread is no spread."""
    return float(ROUNDING_DIFFERENCES * np.finfo(np.float64).eps * np.abs(demos).max())


class MCCB:
    """Multi-Coordinate Cost Balancing, fitted to N >= 1 demonstrations (see module docstring).

    Parameters
    ----------
    n_nodes:
        M, the samples per preprocessed demonstration and the nodes of a reproduction (>= 3).
    n_components:
        Gaussians per coordinate space (the authors: 5).
    smoothing_span:
        Width of the moving average (the authors: 5; 1 for none).
    time_alignment:
        DTW-align every demonstration to the first (the authors: yes).
    weights:
        ``"auto"`` (the SQP meta-optimisation) or fixed (w_pos, w_grad, w_lap) >= 0 with a
        positive sum (normalised to sum 1).
    reg_covar:
        GMM covariance regularisation, relative to each variable's variance
        (:mod:`mcelmap.baselines.gmm`).
    gmm_tol, gmm_max_iter:
        EM stopping rule: relative change of the mean log-likelihood, and the iteration bound.
    seed:
        Seed of the k-means++ initialisation.
    meta_max_iter:
        Bound on SLSQP iterations.

    Attributes
    ----------
    demos_ : (N, M, d) the preprocessed demonstrations.
    spaces_ : the three :class:`CoordinateModel` (position, gradient, Laplacian).
    means_, covariances_, factors_ : per space, the GMR means (r_k, d), covariances
        (r_k, d, d) and factors R_k (r_k, d, d); r = M, M - 1, M - 2.
    scales_ : (3,) s_k, summing to 1.
    weights_ : (3,) w on the simplex (position, gradient, Laplacian).
    objective_ : J(weights_), the meta-objective (squared units of the demonstrations).
    meta_result_ : scipy's OptimizeResult of the SLSQP run (None for fixed weights).
    n_iter_ : SLSQP iterations (0 for fixed); converged_ : whether SLSQP reported success.
    n_features_in_ : d.
    """

    _parameter_constraints = {
        "n_nodes": [Interval(Integral, 3, None, closed="left")],
        "n_components": [Interval(Integral, 1, None, closed="left")],
        "smoothing_span": [Interval(Integral, 1, None, closed="left")],
        "time_alignment": [Boolean()],
        "weights": [Options(("auto",)), WeightTriple("(w_pos, w_grad, w_lap)")],
        "reg_covar": [Interval(Real, 0, None, closed="neither")],
        "gmm_tol": [Interval(Real, 0, None, closed="neither")],
        "gmm_max_iter": [Interval(Integral, 1, None, closed="left")],
        "seed": [Interval(Integral, 0, None, closed="left")],
        "meta_max_iter": [Interval(Integral, 1, None, closed="left")],
    }
    #: Searched by :mod:`mcelmap.tuner` (the name ``"mccb"``): the Gaussians per space (the
    #: authors' code fixes 5); the weights are MCCB's own meta-optimisation at every fit.
    _tuning_grid = {"n_components": (3, 5, 8)}

    def __init__(
        self,
        n_nodes: int = 100,
        n_components: int = 5,
        smoothing_span: int = 5,
        time_alignment: bool = True,
        weights: str | Sequence[float] = "auto",
        reg_covar: float = 1e-6,
        gmm_tol: float = 1e-10,
        gmm_max_iter: int = 500,
        seed: int = 0,
        meta_max_iter: int = 100,
    ) -> None:
        self.n_nodes = n_nodes
        self.n_components = n_components
        self.smoothing_span = smoothing_span
        self.time_alignment = time_alignment
        self.weights = weights
        self.reg_covar = reg_covar
        self.gmm_tol = gmm_tol
        self.gmm_max_iter = gmm_max_iter
        self.seed = seed
        self.meta_max_iter = meta_max_iter

    def _fixed_weights(self) -> np.ndarray | None:
        """The fixed weights (3,), normalised to sum 1, or None for ``"auto"``."""
        if isinstance(self.weights, str):
            return None
        w = np.asarray(self.weights, dtype=np.float64)
        return w / w.sum()

    # ------------------------------------------------------------------ public API
    def fit(self, demos: Sequence[np.ndarray] | np.ndarray) -> MCCB:
        """Preprocess, encode and balance the demonstrations (a list of (T_i, d) arrays).

        A fit that raises changes nothing: the model keeps its previous fit, or stays
        unfitted.
        """
        validate_parameters(self)
        fixed = self._fixed_weights()
        demos = validate_demonstrations(demos)
        preprocessed = self._preprocess(demos)
        noise = coordinate_noise(preprocessed)
        spaces = self._encode(preprocessed, noise)
        balance = _cost_balance(spaces, preprocessed, noise)
        if fixed is None:
            weights, meta_result = _meta_optimise(balance, preprocessed, int(self.meta_max_iter))
            n_iter, converged = int(meta_result.nit), bool(meta_result.success)
        else:
            weights, meta_result, n_iter, converged = fixed, None, 0, True
        objective = _meta_objective(balance, preprocessed, weights)
        # Only now, the fit having succeeded, is the fitted state replaced.
        self.n_features_in_ = demos[0].shape[1]
        self.demos_ = preprocessed
        self.spaces_ = spaces
        self.means_ = tuple(s.means for s in spaces)
        self.covariances_ = tuple(s.covariances for s in spaces)
        self.factors_ = tuple(s.factors for s in spaces)
        self.scales_ = balance.scales
        self._balance = balance
        self.weights_, self.meta_result_ = weights, meta_result
        self.n_iter_, self.converged_ = n_iter, converged
        self.objective_ = objective
        return self

    def reproduce(self, constraints: Sequence[Constraint] | None = None) -> np.ndarray:
        """The (M, d) path minimising ``sum_k w_k c_k(y) / s_k`` with the pins held exactly.

        Raises :class:`~mcelmap.ConstraintError` for constraints other than
        :class:`~mcelmap.Constraint`, and :class:`~mcelmap.SingularSystemError` when the
        problem has no unique minimiser (``w_pos = 0`` and nothing pinned).
        """
        check_fitted(self, "weights_")
        cons = pin_constraints(constraints, self.n_nodes, self.n_features_in_, "MCCB")
        x = self._balance.solve(self.weights_, cons.pinned.reshape(-1), cons.values.reshape(-1))
        return x.reshape(self.n_nodes, self.n_features_in_)

    def quadratic_form(
        self, weights: Sequence[float] | None = None
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """``(H, g, c)``: ``sum_k w_k c_k(y) / s_k = x^T H x - 2 g^T x + c``, x = y.reshape(-1).

        H is (M d, M d), g (M d,); ``weights`` defaults to ``weights_``.
        """
        check_fitted(self, "weights_")
        if weights is None:
            return self._balance.form(self.weights_)
        try:
            w = np.asarray(weights, dtype=np.float64)
        except (TypeError, ValueError):
            w = np.empty(0)
        if w.shape != (3,) or not np.isfinite(w).all():
            raise ConfigurationError(
                f"weights must be three finite numbers (w_pos, w_grad, w_lap), got {weights!r}"
            )
        return self._balance.form(w)

    def costs(self, path: np.ndarray) -> np.ndarray:
        """(3,) the unscaled costs c_k of one path (M, d), k = position, gradient, Laplacian."""
        check_fitted(self, "weights_")
        try:
            path = np.asarray(path, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DemonstrationError(f"path must be a numeric (M, d) array: {exc}") from exc
        if path.shape != (self.n_nodes, self.n_features_in_):
            raise DemonstrationError(
                f"path must have shape ({self.n_nodes}, {self.n_features_in_}), got {path.shape}"
            )
        return np.array([s.cost(path[None])[0] for s in self.spaces_])

    # ------------------------------------------------------------------ internals
    def _encode(self, preprocessed: np.ndarray, noise: float) -> tuple[CoordinateModel, ...]:
        """Step 3: the GMM / GMR of each space; a ConvergenceWarning for a mixture whose EM
        stopped at ``gmm_max_iter``."""
        spaces = tuple(
            _fit_space(
                name,
                op,
                preprocessed,
                self.n_components,
                float(self.reg_covar),
                float(self.gmm_tol),
                int(self.gmm_max_iter),
                int(self.seed),
                noise,
            )
            for name, op in zip(SPACES, mccb_operators(self.n_nodes), strict=True)
        )
        for space in spaces:
            if not space.gmm.converged:
                warnings.warn(
                    f"MCCB: the GMM EM of the {space.name} space stopped at gmm_max_iter="
                    f"{self.gmm_max_iter} with its log-likelihood still changing by more than "
                    f"gmm_tol={self.gmm_tol}; raise gmm_max_iter for a converged mixture",
                    ConvergenceWarning,
                    stacklevel=3,
                )
        return spaces

    def _preprocess(self, demos: list[np.ndarray]) -> np.ndarray:
        reference = demos[0]
        if self.time_alignment:
            # Demonstration 0 is the reference: aligned to itself it is itself.
            demos = [reference, *(align_to_reference(reference, q) for q in demos[1:])]
        out = np.stack([resample(demo, self.n_nodes) for demo in demos])
        if self.smoothing_span > 1:
            out = np.stack([moving_average(demo, int(self.smoothing_span)) for demo in out])
        return out


@dataclass(frozen=True)
class _CostBalance:
    """``sum_k w_k c_k(y) / s_k`` as a quadratic in x = y.reshape(-1) (time-major): the (3,)
    scales s_k, and the (H, g, c) of each c_k stacked, hessians (3, M d, M d), gradients
    (3, M d), constants (3,)."""

    scales: np.ndarray
    hessians: np.ndarray
    gradients: np.ndarray
    constants: np.ndarray

    def form(self, weights: Sequence[float]) -> tuple[np.ndarray, np.ndarray, float]:
        """(H, g, c) of the weighted sum for (3,) weights."""
        coef = self._coefficients(weights)
        return self._hessian(coef), self._gradient(coef), float(coef @ self.constants)

    def _coefficients(self, weights: Sequence[float]) -> np.ndarray:
        return np.asarray(weights, dtype=np.float64) / self.scales

    def _hessian(self, coef: np.ndarray) -> np.ndarray:
        return np.tensordot(coef, self.hessians, axes=1)

    def _gradient(self, coef: np.ndarray) -> np.ndarray:
        return np.tensordot(coef, self.gradients, axes=1)

    def solve(self, weights: np.ndarray, pinned: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Minimiser x (M d,) or (M d, K) with x[pinned] = values[pinned] (one or K columns)."""
        coef = self._coefficients(weights)
        hessian, gradient = self._hessian(coef), self._gradient(coef)
        free = ~pinned
        x = np.array(values, dtype=np.float64, copy=True)
        if not free.any():
            return x
        rhs = gradient[free]
        if values.ndim == 2:
            rhs = np.repeat(rhs[:, None], values.shape[1], axis=1)
        if pinned.any():
            rhs = rhs - hessian[np.ix_(free, pinned)] @ x[pinned]
        try:
            factor = sla.cho_factor(hessian[np.ix_(free, free)], check_finite=False)
        except np.linalg.LinAlgError as exc:
            cause = (
                "w_pos = 0 needs pinned nodes"
                if weights[0] == 0
                else "the weighted costs leave it singular to working precision"
            )
            raise SingularSystemError(
                f"MCCB: the reproduction problem has no unique solution for weights "
                f"{np.round(weights, 6).tolist()} ({cause}): {exc}"
            ) from exc
        x[free] = sla.cho_solve(factor, rhs, check_finite=False)
        return x


def _cost_balance(
    spaces: tuple[CoordinateModel, ...], preprocessed: np.ndarray, noise: float
) -> _CostBalance:
    """Steps 4-5: the scales s_k (the mean cost of the demonstrations in each space) and the
    quadratic forms of the costs. Raises :class:`DemonstrationError` when the demonstrations
    match a space's GMR to rounding error, which leaves its scale undefined."""
    mean_costs = np.array([s.cost(preprocessed).mean() for s in spaces])
    rounding = np.array([s.rounding_cost(noise) for s in spaces])
    if not (mean_costs > rounding).all():
        k = int(np.argmax(mean_costs <= rounding))
        raise DemonstrationError(
            f"MCCB: the demonstrations match their {SPACES[k]} GMR to rounding error (mean "
            f"cost {mean_costs[k]:.2g}, rounding alone {rounding[k]:.2g}), so its scaling "
            f"factor is undefined; a straight, evenly sampled demonstration does this: use "
            f"another method (e.g. 'cartesian' or 'lte') for it"
        )
    quads = [s.quadratic() for s in spaces]
    return _CostBalance(
        scales=mean_costs / mean_costs.sum(),
        hessians=np.stack([q[0] for q in quads]),
        gradients=np.stack([q[1] for q in quads]),
        constants=np.array([q[2] for q in quads]),
    )


def _meta_objective(balance: _CostBalance, demos: np.ndarray, weights: np.ndarray) -> float:
    """J(w): SSE of the reproductions pinned to each preprocessed demonstration's (N, M, d)
    first and last samples, against those demonstrations."""
    n, m, d = demos.shape
    pinned = np.zeros((m, d), dtype=bool)
    pinned[[0, -1]] = True
    values = demos.reshape(n, m * d).T  # (M d, N); only the pinned rows are used
    paths = balance.solve(np.clip(weights, 0.0, None), pinned.reshape(-1), values)
    return float(((paths - values) ** 2).sum())


def _meta_optimise(
    balance: _CostBalance, demos: np.ndarray, max_iter: int
) -> tuple[np.ndarray, OptimizeResult]:
    """The weights minimising J by SLSQP from the uniform ones, and scipy's result."""
    start = np.full(3, 1.0 / 3.0)
    scale = _meta_objective(balance, demos, start)
    scale = scale if scale > 0 else 1.0
    result = minimize(
        lambda w: _meta_objective(balance, demos, w) / scale,
        start,
        method="SLSQP",
        bounds=[(0.0, 1.0)] * 3,
        constraints=[{"type": "eq", "fun": lambda w: w.sum() - 1.0, "jac": np.ones_like}],
        options={"maxiter": max_iter, "ftol": 1e-10},
    )
    weights = np.clip(result.x, 0.0, 1.0)
    return weights / weights.sum(), result
