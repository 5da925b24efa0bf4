"""LTE: Laplacian Trajectory Editing (Nierhoff, Hirche, Nakamura, 2016), with hard constraints.

LTE keeps one demonstration's discrete Laplacian coordinates and moves its positional
constraints: ``min_y || L y - L D ||^2`` subject to the pins, where D is the demonstration
resampled to ``n_nodes`` samples and L the MC-Elmap paper's Laplacian
(:func:`mcelmap.operators.laplacian_matrix`). LTE's constraints with infinite weight are
held exactly here, by eliminating the pinned coordinates: with e = y - D, the free part
solves the least-squares problem ``min || L_f e_f + L_p e_p ||`` (columns of L for the free
and pinned nodes), by a dense QR factorisation (LAPACK ``gelsy``), one dimension at a time
(the problem separates over dimensions). QR rather than the normal equations
``(L^T L)_ff e_f = -(L^T L)_fp e_p``, whose condition number grows as M^4 (about 1e8 for
M = 100) and loses digits: with QR a single pin reproduces D translated to about 1e-11
(on LASA, in mm; 1e-8 with the normal equations).

Choices, documented:

* LTE edits a single demonstration. With several, ``reference="nearest-mean"`` (the default)
  takes the one nearest the mean: all are resampled to ``n_nodes`` samples by normalised
  index and the one with the smallest sum of squared distances to the sample-wise mean curve
  is kept (ties: lowest index). ``reference="nearest-start"`` edits, for each reproduction,
  the demonstration whose first sample is nearest the pinned start (over the pinned
  dimensions of node 0; without a start pin, the one nearest the mean): from a start the
  demonstrations took, LTE then bends the path that began there, not one that began 20 cm
  away. The tuner (:mod:`mcelmap.tuner`) chooses between the two; see
  ``docs/baselines.md`` for LTE's anchor weights, which are infinite here.
* The null space of L is the constant vector, so a dimension with no pinned coordinate has
  no unique solution; its solutions are D plus any constant and the one returned is D itself
  (zero translation) for that dimension.
"""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Integral

import numpy as np
import scipy.linalg as sla

from mcelmap.baselines._common import (
    check_fitted,
    nearest_to_mean,
    pin_constraints,
    resampled_demonstrations,
)
from mcelmap.constraints import Constraint
from mcelmap.demonstrations import validate_demonstrations
from mcelmap.operators import laplacian_matrix
from mcelmap.parameters import Interval, Options, validate_parameters

#: Which demonstration LTE edits (module doc).
REFERENCES = ("nearest-mean", "nearest-start")


class LTE:
    """Laplacian Trajectory Editing of the demonstration nearest the mean.

    Parameters
    ----------
    n_nodes:
        M, the samples of the edited demonstration and the nodes of a reproduction (>= 3).
    reference:
        Which demonstration is edited: ``"nearest-mean"`` or ``"nearest-start"``.

    Attributes
    ----------
    demo_ : (M, d) the demonstration nearest the mean, resampled.
    demos_ : (N, M, d) every demonstration, resampled.
    demo_index_ : its index in the demonstrations given to :meth:`fit`.
    laplacian_ : (M, d) its Laplacian coordinates ``L demo_``.
    n_features_in_ : d.
    """

    _parameter_constraints = {
        "n_nodes": [Interval(Integral, 3, None, closed="left")],
        "reference": [Options(REFERENCES)],
    }
    #: Searched by :mod:`mcelmap.tuner` (the name ``"lte"``); read by :meth:`reproduce` only.
    _tuning_grid = {"reference": REFERENCES}
    _reproduce_parameters = ("reference",)

    def __init__(self, n_nodes: int = 100, reference: str = "nearest-mean") -> None:
        self.n_nodes = n_nodes
        self.reference = reference

    def fit(self, demos: Sequence[np.ndarray] | np.ndarray) -> LTE:
        """Choose the demonstration nearest the mean of ``demos`` (list of (T_i, d) arrays)."""
        validate_parameters(self)
        demos = validate_demonstrations(demos)
        resampled = resampled_demonstrations(demos, self.n_nodes)
        self.demo_index_ = nearest_to_mean(resampled)
        self.demo_ = resampled[self.demo_index_]
        self.demos_ = resampled
        operator = laplacian_matrix(self.n_nodes)
        self.laplacian_ = operator @ self.demo_
        self._operator = operator.toarray()  # (M, M) dense L
        self.n_features_in_ = self.demo_.shape[1]
        return self

    def reproduce(self, constraints: Sequence[Constraint] | None = None) -> np.ndarray:
        """The (M, d) path with the demonstration's Laplacian coordinates (least squares)
        and the pins held exactly.

        Raises :class:`~mcelmap.ConstraintError` for constraints other than
        :class:`~mcelmap.Constraint`.
        """
        check_fitted(self, "demo_")
        cons = pin_constraints(constraints, self.n_nodes, self.n_features_in_, "LTE")
        demo = self.edited_demonstration(cons.pinned[0], cons.values[0])
        path = demo.copy()
        lap = self._operator
        for dim in range(self.n_features_in_):
            pinned = cons.pinned[:, dim]
            if not pinned.any():
                continue
            free = ~pinned
            shift = cons.values[pinned, dim] - demo[pinned, dim]
            path[pinned, dim] = cons.values[pinned, dim]
            if not free.any():
                continue
            offset, *_ = sla.lstsq(
                lap[:, free], -(lap[:, pinned] @ shift), lapack_driver="gelsy", check_finite=False
            )
            path[free, dim] = demo[free, dim] + offset
        return path

    def edited_demonstration(self, start_pinned: np.ndarray, start: np.ndarray) -> np.ndarray:
        """(M, d) the resampled demonstration a reproduction edits: ``demo_``, or with
        ``reference="nearest-start"`` and a pin of node 0 (``start_pinned`` (d,) bool,
        ``start`` (d,)) the one whose first sample is nearest it in the pinned dimensions."""
        if self.reference != "nearest-start" or not start_pinned.any():
            return self.demo_
        gaps = ((self.demos_[:, 0, start_pinned] - start[start_pinned]) ** 2).sum(axis=1)
        return self.demos_[int(np.argmin(gaps))]
