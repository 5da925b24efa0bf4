"""Synthetic demonstrations for the tests (imported as ``synthetic``: pytest puts this folder
on ``sys.path``, so the tests need no package of their own and run against the installed
``mcelmap``)."""

from __future__ import annotations

import numpy as np


def random_demos(rng: np.random.Generator, n_demos: int, length: int, dims: int):
    """Smooth random demonstrations around a common random curve."""
    t = np.linspace(0, 1, length)[:, None]
    base = np.cumsum(rng.standard_normal((length, dims)), axis=0) / np.sqrt(length)
    return [
        base + 0.05 * rng.standard_normal(dims) * t + 0.01 * rng.standard_normal((length, dims))
        for _ in range(n_demos)
    ]


def assert_holds(path: np.ndarray, constraints, tol: float = 1e-9) -> None:
    """Every pin of ``constraints`` (Constraint objects) holds in ``path`` to ``tol``."""
    for con in constraints:
        dims = slice(None) if con.dims is None else list(con.dims)
        np.testing.assert_allclose(path[con.index, dims], con.point, rtol=0, atol=tol)


def dmp_goal_tolerance(demos, relative: float = 3e-3) -> float:
    """The DMP approaches its goal without reaching it: a fraction of the demonstrations' size
    (at most 6e-4 on the 25 LASA shapes with 50 weights; 2.6e-3 on NShape with the 20 the
    tuner chooses there; about 2e-2 on the noisy random demonstrations)."""
    points = np.concatenate(demos)
    return relative * float(np.ptp(points, axis=0).max())
