"""ProMP baseline: a Probabilistic Movement Primitive from ``movement_primitives``.

Wraps :class:`movement_primitives.promp.ProMP` (Paraschos et al. 2013; the library learns the
weight distribution from several demonstrations by EM) behind the baselines' interface.
Documented choices:

* Trained on all demonstrations, each resampled to ``n_nodes`` samples by normalised index,
  over a duration of 1 (node k at time k / (n_nodes - 1)); the reproduction is the mean
  trajectory of the conditioned ProMP at the same ``n_nodes`` times.
* ``n_weights_per_dim`` = 30 basis functions per dimension by default (the library's 10
  leave the mean of NShape's demonstrations about 300 times farther from their mean, in SSE).
* Pins are conditioning on exact observations (zero observation noise) of the pinned
  coordinates, all at once: with A the rows of the basis for the pinned coordinates,
  ``mu_w' = mu_w + S A^T (A S A^T)^-1 (b - A mu_w)`` (eq. 5 of the ProMP paper). For pins of
  whole nodes this equals the library's ``condition_position`` applied node after node (the
  tests check it); it also allows pins of some dimensions. The basis matrix is read through
  the library's public ``trajectory_from_weights``. ``A S A^T`` is solved by LU, not
  Cholesky, because the library's learnt S need not be symmetric (with one demonstration
  its asymmetry reached 1e-2 of its largest entry), followed by one step of iterative
  refinement. Pinned coordinates then hold to round-off (at most 1e-14 mm on the 25 LASA
  shapes with start, goal and via-point pins), not bit for bit.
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
from mcelmap.constraints import Constraint
from mcelmap.demonstrations import validate_demonstrations
from mcelmap.errors import DemonstrationError, SingularSystemError
from mcelmap.parameters import Interval, validate_parameters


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
    }

    def __init__(
        self,
        n_nodes: int = 100,
        n_weights_per_dim: int = 30,
        n_iter: int = 1000,
        min_delta: float = 1e-5,
    ) -> None:
        self.n_nodes = n_nodes
        self.n_weights_per_dim = n_weights_per_dim
        self.n_iter = n_iter
        self.min_delta = min_delta

    def fit(self, demos: Sequence[np.ndarray] | np.ndarray) -> ProMP:
        """Learn the weight distribution from ``demos`` (list of (T_i, d) arrays).

        Raises :class:`~mcelmap.DemonstrationError` when the library's EM fails, as it does
        on coordinates of about 1e10 and more. A fit that raises changes nothing.
        """
        validate_parameters(self)
        demos = validate_demonstrations(demos)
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
            rows = self.basis_[pinned]  # (P, d K)
            gain = self.weight_cov_ @ rows.T  # (d K, P)
            system = rows @ gain  # (P, P) A S A^T
            target = cons.values.reshape(-1)[pinned]
            try:
                # The update, then one step of iterative refinement with the same system.
                for _ in range(2):
                    mean = mean + gain @ np.linalg.solve(system, target - rows @ mean)
            except np.linalg.LinAlgError as exc:
                raise SingularSystemError(
                    f"ProMP: conditioning on {int(pinned.sum())} pinned coordinates is "
                    f"degenerate for the learnt weight covariance: {exc}"
                ) from exc
        return (self.basis_ @ mean).reshape(self.n_nodes, self.n_features_in_)
