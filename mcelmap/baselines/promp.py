"""ProMP baseline: a Probabilistic Movement Primitive from ``movement_primitives``.

Wraps :class:`movement_primitives.promp.ProMP` (Paraschos et al. 2013; the library learns the
weight distribution from several demonstrations by EM) behind the baselines' interface.
What ProMP's papers and the library do, what this class does, and where they differ, is in
``docs/baselines.md``. Documented choices:

* Trained on all demonstrations, each resampled to ``n_nodes`` samples by normalised index,
  over a duration of 1 (node k at time k / (n_nodes - 1)); the reproduction is the mean
  trajectory of the conditioned ProMP at the same ``n_nodes`` times.
* ``time_alignment=True`` first warps every demonstration onto the time of the first by DTW
  (:func:`mcelmap.baselines.alignment.align_to_reference`, as MCCB preprocesses): a ProMP is a
  distribution over time-indexed trajectories, and of demonstrations that reach the same
  place at different times its mean reaches it nowhere (the RAIL users press at different
  times; the unaligned mean has no press in it). ProMP's papers time-normalise their
  demonstrations to a common phase for the same reason.
* ``n_weights_per_dim`` = 30 basis functions per dimension by default (the library's 10
  leave the mean of NShape's demonstrations about 300 times farther from their mean, in SSE).
* Pins are conditioning on observations of the pinned coordinates, all at once: with A the
  rows of the basis for the pinned coordinates,
  ``mu_w' = mu_w + S' A^T (A S' A^T + sigma^2 I)^-1 (b - A mu_w)`` (eq. 5 of the ProMP paper),
  where S' = S + ``prior`` (tr S / dK) I is the learnt weight covariance S with an isotropic
  prior added and sigma^2 = ``observation_noise`` times the mean variance of the learnt
  trajectory distribution (tr(Phi S Phi^T) / (n_nodes d)). With both 0 (the defaults) this is
  exact conditioning, which for pins of whole nodes equals the library's
  ``condition_position`` applied node after node (the tests check it, and with a prior and
  noise too); it also allows pins of some dimensions. Why a prior: the S learnt from N
  demonstrations has rank at most N - 1 in dK dimensions, and exact conditioning on it at a
  start the demonstrations never took swings the whole path (measured on RAIL pressing, a
  start 5 cm off: paths 2.1-2.9 times as long as the unmoved one, up to 7.1; a prior of 0.1
  brings that to 1.04-1.16). With noise > 0 the pins are not held exactly.
* The basis matrix is read through the library's public ``trajectory_from_weights``. The
  system is solved by LU, not Cholesky, because the library's learnt S need not be symmetric
  (with one demonstration its asymmetry reached 1e-2 of its largest entry), followed by one
  step of iterative refinement. Pinned coordinates then hold to round-off (at most 1e-14 mm
  on the 25 LASA shapes with start, goal and via-point pins), not bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Integral, Real

import numpy as np
from movement_primitives.promp import ProMP as _LibraryProMP

from mcelmap.baselines._common import (
    check_fitted,
    pin_constraints,
    resampled_demonstrations,
)
from mcelmap.baselines.alignment import align_to_reference
from mcelmap.constraints import Constraint
from mcelmap.demonstrations import validate_demonstrations
from mcelmap.errors import DemonstrationError, SingularSystemError
from mcelmap.parameters import Boolean, Interval, validate_parameters


class ProMP:
    """A ProMP learnt from all demonstrations; reproduces its mean conditioned on the pins.

    Parameters
    ----------
    n_nodes:
        Samples per resampled demonstration and nodes of a reproduction (>= 2).
    n_weights_per_dim:
        Radial basis functions per dimension (>= 2).
    n_iter, min_delta:
        The library's EM: iteration bound, and the change of the weight mean to stop at.
    time_alignment:
        Warp the demonstrations onto the first's time by DTW before learning.
    prior:
        Weight of the isotropic covariance prior added at conditioning, relative to the mean
        learnt weight variance (>= 0; 0: the learnt covariance as it is).
    observation_noise:
        Variance of the pins' observations at conditioning, relative to the mean variance of
        the learnt trajectories (>= 0; 0: exact pins).

    Attributes
    ----------
    promp_ : the fitted ``movement_primitives.promp.ProMP``.
    weight_mean_ : (d K,) and weight_cov_ : (d K, d K) its weight distribution, K =
        n_weights_per_dim.
    basis_ : (n_nodes d, d K): ``basis_ @ w`` is the trajectory of weights w, time-major
        (``.reshape(n_nodes, d)``).
    n_features_in_ : d.
    """

    _parameter_constraints = {
        "n_nodes": [Interval(Integral, 2, None, closed="left")],
        "n_weights_per_dim": [Interval(Integral, 2, None, closed="left")],
        "n_iter": [Interval(Integral, 1, None, closed="left")],
        "min_delta": [Interval(Real, 0, None, closed="neither")],
        "time_alignment": [Boolean()],
        "prior": [Interval(Real, 0, None, closed="left")],
        "observation_noise": [Interval(Real, 0, None, closed="left")],
    }
    #: Searched by :mod:`mcelmap.tuner` (the name ``"promp"``): the alignment, the basis and
    #: the prior (read by :meth:`reproduce` only). Not the observation noise: with noise the
    #: pins are not held, and every method of the benchmark holds its start (docs/baselines.md).
    _tuning_grid = {
        "time_alignment": (False, True),
        "n_weights_per_dim": (10, 30),
        "prior": (0.0, 0.01, 0.1, 1.0),
    }
    _reproduce_parameters = ("prior", "observation_noise")

    def __init__(
        self,
        n_nodes: int = 100,
        n_weights_per_dim: int = 30,
        n_iter: int = 1000,
        min_delta: float = 1e-5,
        time_alignment: bool = False,
        prior: float = 0.0,
        observation_noise: float = 0.0,
    ) -> None:
        self.n_nodes = n_nodes
        self.n_weights_per_dim = n_weights_per_dim
        self.n_iter = n_iter
        self.min_delta = min_delta
        self.time_alignment = time_alignment
        self.prior = prior
        self.observation_noise = observation_noise

    def fit(self, demos: Sequence[np.ndarray] | np.ndarray) -> ProMP:
        """Learn the weight distribution from ``demos`` (list of (T_i, d) arrays).

        Raises :class:`~mcelmap.DemonstrationError` when the library's EM fails, as it does
        on coordinates of about 1e10 and more. A fit that raises changes nothing.
        """
        validate_parameters(self)
        demos = validate_demonstrations(demos)
        if self.time_alignment:
            demos = [demos[0], *(align_to_reference(demos[0], q) for q in demos[1:])]
        resampled = resampled_demonstrations(demos, self.n_nodes)
        n_demos, _, n_dims = resampled.shape
        promp = _LibraryProMP(n_dims=n_dims, n_weights_per_dim=int(self.n_weights_per_dim))
        try:
            promp.imitate(
                np.tile(self._times(), (n_demos, 1)),
                resampled,
                n_iter=int(self.n_iter),
                min_delta=float(self.min_delta),
            )
        except np.linalg.LinAlgError as exc:
            # Its noise variance is a difference of sums of squares: on large coordinates
            # (1e10 here) it cancels to <= 0, the next E-step divides by it and SVD fails.
            raise DemonstrationError(
                f"ProMP: movement_primitives' EM failed ({exc}) on demonstrations of magnitude "
                f"up to {np.abs(resampled).max():.2g}: its noise variance cancels to <= 0 on "
                f"large coordinates; rescale the demonstrations nearer to 1 (other units)"
            ) from exc
        # The library's trajectory is linear in the weights: its columns give the basis.
        unit = np.eye(promp.n_weights)
        basis = np.stack(
            [promp.trajectory_from_weights(self._times(), w).reshape(-1) for w in unit],
            axis=1,
        )
        # Only now, the fit having succeeded, is the fitted state replaced.
        self.promp_ = promp
        self.weight_mean_ = np.array(promp.weight_mean, dtype=np.float64)
        self.weight_cov_ = np.array(promp.weight_cov, dtype=np.float64)
        self.basis_ = basis
        self.n_features_in_ = n_dims
        return self

    def _times(self) -> np.ndarray:
        # A new array each time: the library normalises its time argument in place.
        return np.linspace(0.0, 1.0, self.n_nodes)

    def reproduce(self, constraints: Sequence[Constraint] | None = None) -> np.ndarray:
        """The (n_nodes, d) mean of the ProMP conditioned on the pinned coordinates.

        Raises :class:`~mcelmap.ConstraintError` for constraints other than
        :class:`~mcelmap.Constraint`, and :class:`~mcelmap.SingularSystemError` when the
        pins are more than the learnt covariance can meet (``A S A^T`` singular).
        """
        check_fitted(self, "promp_")
        cons = pin_constraints(constraints, self.n_nodes, self.n_features_in_, "ProMP")
        pinned = cons.pinned.reshape(-1)
        mean = self.weight_mean_
        if pinned.any():
            covariance = self.conditioning_covariance()
            rows = self.basis_[pinned]  # (P, d K)
            gain = covariance @ rows.T  # (d K, P)
            noise = self.noise_variance()
            system = rows @ gain + noise * np.eye(len(rows))  # (P, P) A S' A^T + sigma^2 I
            target = cons.values.reshape(-1)[pinned]
            try:
                # The update, then one step of iterative refinement of system x = b - A mu_w
                # (its residual b - A mu_w' - sigma^2 x, x the solution so far).
                solution = np.zeros(len(rows))
                for _ in range(2):
                    residual = target - rows @ mean - noise * solution
                    step = np.linalg.solve(system, residual)
                    mean = mean + gain @ step
                    solution = solution + step
            except np.linalg.LinAlgError as exc:
                raise SingularSystemError(
                    f"ProMP: conditioning on {int(pinned.sum())} pinned coordinates is "
                    f"degenerate for the learnt weight covariance: {exc}"
                ) from exc
        return (self.basis_ @ mean).reshape(self.n_nodes, self.n_features_in_)

    def conditioning_covariance(self) -> np.ndarray:
        """(d K, d K) S' = S + prior (tr S / d K) I, the weight covariance conditioned on."""
        check_fitted(self, "promp_")
        cov = self.weight_cov_
        if self.prior == 0:
            return cov
        return cov + float(self.prior) * np.trace(cov) / len(cov) * np.eye(len(cov))

    def noise_variance(self) -> float:
        """sigma^2 of the pins' observations: observation_noise x tr(Phi S Phi^T) / (M d)."""
        check_fitted(self, "promp_")
        if self.observation_noise == 0:
            return 0.0
        variance = np.einsum("ij,jk,ik->", self.basis_, self.weight_cov_, self.basis_)
        return float(self.observation_noise) * float(variance) / len(self.basis_)
