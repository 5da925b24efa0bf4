"""Helpers shared by the baselines: the fitted check, pin constraints, the demo nearest the mean.

(Their parameters are declared in each class's ``_parameter_constraints`` and checked by
:mod:`mcelmap.parameters`.)
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from mcelmap.constraints import Constraint, ConstraintSet, compile_constraints, constraint_list
from mcelmap.demonstrations import resample
from mcelmap.errors import ConstraintError, NotFittedError


def check_fitted(model: object, attribute: str) -> None:
    """Raise :class:`NotFittedError` unless ``model`` has the fitted ``attribute``."""
    if not hasattr(model, attribute):
        name = type(model).__name__
        raise NotFittedError(f"this {name} is not fitted yet: call fit(demos) first")


def pin_constraints(
    constraints: Iterable[object] | None, n_nodes: int, n_dims: int, method: str
) -> ConstraintSet:
    """Compile ``constraints`` that must all be :class:`~mcelmap.Constraint` (exact pins).

    Raises
    ------
    ConstraintError
        A constraint of another kind (``BallConstraint``, ``BoxConstraint``,
        ``WorkspaceBounds``, or anything else), named by its class, or any error of
        :func:`~mcelmap.constraints.compile_constraints`.
    """
    constraints = constraint_list(constraints)
    for number, con in enumerate(constraints):
        if not isinstance(con, Constraint):
            raise ConstraintError(
                f"constraint {number} ({type(con).__name__}): {method} supports only "
                f"Constraint (exact pins of a node), not {type(con).__name__}"
            )
    return compile_constraints(constraints, n_nodes, n_dims)


def resampled_demonstrations(demos: list[np.ndarray], n_nodes: int) -> np.ndarray:
    """(N, n_nodes, d): every demonstration resampled to ``n_nodes`` by normalised index."""
    return np.stack([resample(demo, n_nodes) for demo in demos])


def nearest_to_mean(resampled: np.ndarray) -> int:
    """Index of the demonstration nearest the mean of the demonstrations.

    ``resampled`` is (N, M, d), every demonstration at the same M samples. "Nearest" is the
    smallest sum over the M samples of the squared distance to the mean curve (the mean over
    demonstrations, sample by sample); ties go to the lowest index.
    """
    mean = resampled.mean(axis=0)
    return int(np.argmin(((resampled - mean) ** 2).sum(axis=(1, 2))))
