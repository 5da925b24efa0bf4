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
