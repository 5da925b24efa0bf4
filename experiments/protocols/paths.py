"""What a method's reproduction must be before it is run or scored: a finite (M, D) array of
points, M >= 2 (the RAIL and letter jobs: D = 3; LASA: D = 2). :func:`path_problem` says why a
reproduction is not one; the jobs record that reason instead of running it."""

from __future__ import annotations

import numpy as np


def path_problem(path: object, dims: int) -> str:
    """Why ``path`` is not a reproduction of a ``dims``-D skill ("" if it is one: a finite
    (M, dims) array, M >= 2)."""
    if path is None:
        return "reproduce returned None"
    try:
        array = np.asarray(path, dtype=float)
    except (TypeError, ValueError):
        return f"reproduce returned a {type(path).__name__}, not an array of points"
    if array.ndim != 2 or array.shape[1] != dims:
        return f"path has shape {array.shape}, expected (M, {dims})"
    if len(array) < 2:
        return f"path has {len(array)} point{'s' * (len(array) != 1)}, expected at least 2"
    if np.isnan(array).any():
        return "path has NaN"
    if not np.isfinite(array).all():
        return "path has inf"
    return ""
