"""DMP baseline: a discrete Dynamical Movement Primitive from ``movement_primitives``.

Wraps :class:`movement_primitives.dmp.DMP` (Ijspeert et al. 2013 formulation, with the
library's defaults alpha_y = 25, beta_y = 6.25, RK4 integration) behind the baselines'
interface. Documented choices:

* The library's DMP imitates one demonstration: the one nearest the mean (as for LTE, see
  :func:`mcelmap.baselines._common.nearest_to_mean`), at its own sampling, over a duration
  of 1 (sample k of T at time k / (T - 1)).
* ``n_weights_per_dim`` = 50 basis functions per dimension by default (the library's 10
  cannot follow the LASA shapes: SSE to the demonstration about 13 times larger on NShape).
* The DMP is integrated with step ``dt`` (default 1e-3) over the duration and the result
  is resampled in time to ``n_nodes`` nodes (linear interpolation).
* Constraints: a pin of node 0 sets the DMP's start and a pin of the last node its goal.
  A pin of only some dimensions leaves the others at the imitated demonstration's own
  start / goal. Other nodes (via-points) are not supported: ConstraintError.
* The start is held exactly (node 0 is the initial state). The goal is an attractor that
  the DMP approaches but does not reach exactly in finite time: on the 25 LASA shapes of the
  paper the last node is within 6e-4 of the shape's size of the goal (at most 0.03 mm), not
  to machine precision; on noisy demonstrations that do not end at rest the gap is larger
  (about 2 % of the size on the tests' random 3-D demonstrations).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from numbers import Integral, Real

import numpy as np
from movement_primitives.dmp import DMP as _LibraryDMP

from mcelmap.baselines._common import (
    check_fitted,
    nearest_to_mean,
    pin_constraints,
    resampled_demonstrations,
)
from mcelmap.constraints import Constraint
from mcelmap.demonstrations import validate_demonstrations
from mcelmap.errors import ConstraintError
from mcelmap.parameters import Interval, validate_parameters


class DMP:
    """A DMP imitating the demonstration nearest the mean; reproduces start -> goal.

    Parameters
    ----------
    n_nodes:
        Nodes of a reproduction (>= 2).
    n_weights_per_dim:
        Radial basis functions of the forcing term per dimension (>= 2).
    dt:
        Integration step, in units of the movement's duration (0 < dt <= 0.1).
    alpha_y, beta_y:
        Gains of the transformation system (critically damped with beta_y = alpha_y / 4).

    Attributes
    ----------
    demo_ : (T, d) the imitated demonstration, as given.
    demo_index_ : its index in the demonstrations given to :meth:`fit`.
    start_, goal_ : (d,) its first and last samples (the defaults of unpinned dimensions).
    dmp_ : the fitted ``movement_primitives.dmp.DMP`` (not modified by :meth:`reproduce`).
    n_features_in_ : d.
    """

    _parameter_constraints = {
        "n_nodes": [Interval(Integral, 2, None, closed="left")],
        "n_weights_per_dim": [Interval(Integral, 2, None, closed="left")],
        "dt": [Interval(Real, 0, 0.1, closed="right")],
        "alpha_y": [Interval(Real, 0, None, closed="neither")],
        "beta_y": [Interval(Real, 0, None, closed="neither")],
    }
    #: Searched by :mod:`mcelmap.tuner` (the name ``"dmp"``): the basis, and the gains kept
    #: critically damped (beta_y = alpha_y / 4) and no softer than the library's 25, which
    #: leaves (1 + alpha_y / 2) exp(-alpha_y / 2) = 5e-5 of a moved goal unreached at the end
    #: (alpha_y 10 would leave 4 %: the goal is the task, a press or a reach).
    _tuning_grid = {
        "n_weights_per_dim": (10, 20, 50),
        ("alpha_y", "beta_y"): ((25.0, 6.25), (50.0, 12.5), (100.0, 25.0)),
    }

    def __init__(
        self,
        n_nodes: int = 100,
        n_weights_per_dim: int = 50,
        dt: float = 1e-3,
        alpha_y: float = 25.0,
        beta_y: float = 6.25,
    ) -> None:
        self.n_nodes = n_nodes
        self.n_weights_per_dim = n_weights_per_dim
        self.dt = dt
        self.alpha_y = alpha_y
        self.beta_y = beta_y

    def fit(self, demos: Sequence[np.ndarray] | np.ndarray) -> DMP:
        """Imitate the demonstration nearest the mean of ``demos`` (list of (T_i, d) arrays);
        a fit that raises changes nothing."""
        validate_parameters(self)
        demos = validate_demonstrations(demos)
        index = nearest_to_mean(resampled_demonstrations(demos, self.n_nodes))
        demo = demos[index]
        n_samples, n_dims = demo.shape
        dmp = _LibraryDMP(
            n_dims=n_dims,
            execution_time=1.0,
            dt=float(self.dt),
            n_weights_per_dim=int(self.n_weights_per_dim),
            alpha_y=float(self.alpha_y),
            beta_y=float(self.beta_y),
        )
        dmp.imitate(np.linspace(0.0, 1.0, n_samples), demo.copy())
        # Only now, the imitation having succeeded, is the fitted state replaced.
        self.demo_index_, self.demo_ = index, demo
        self.dmp_ = dmp
        self.start_ = demo[0].copy()
        self.goal_ = demo[-1].copy()
        self.n_features_in_ = n_dims
        return self

    def reproduce(self, constraints: Sequence[Constraint] | None = None) -> np.ndarray:
        """The (n_nodes, d) DMP rollout from the pinned start to the pinned goal.

        Raises :class:`~mcelmap.ConstraintError` for a pin of a node other than the first or
        the last, and for constraints other than :class:`~mcelmap.Constraint`.
        """
        check_fitted(self, "dmp_")
        cons = pin_constraints(constraints, self.n_nodes, self.n_features_in_, "DMP")
        inner = np.flatnonzero(cons.pinned[1:-1].any(axis=1)) + 1
        if inner.size:
            raise ConstraintError(
                f"DMP supports pins of the first and last nodes only (start and goal), not "
                f"node {int(inner[0])}: a DMP has no via-points"
            )
        start = np.where(cons.pinned[0], cons.values[0], self.start_)
        goal = np.where(cons.pinned[-1], cons.values[-1], self.goal_)
        dmp = copy.deepcopy(self.dmp_)
        dmp.configure(start_y=start, goal_y=goal)
        times, positions = dmp.open_loop()
        nodes = np.linspace(0.0, 1.0, self.n_nodes)
        path = np.stack(
            [np.interp(nodes, times, positions[:, k]) for k in range(self.n_features_in_)], axis=1
        )
        path[0] = start  # the rollout's first sample is the start; keep it bit for bit
        return path
