"""Plug-in methods for the tests: classes outside mcelmap that the jobs take by name
(``--method plugin_methods:StraightLine``); this folder is on ``sys.path`` under pytest."""

from __future__ import annotations

import numpy as np


class StraightLine:
    """The straight path from the first constraint's point to the last's."""

    def __init__(self, n_nodes: int = 100) -> None:
        self.n_nodes = n_nodes

    def fit(self, demos):
        self.dims_ = np.asarray(demos[0]).shape[1]
        return self

    def reproduce(self, constraints):
        start, goal = (np.asarray(c.point, dtype=float) for c in (constraints[0], constraints[-1]))
        return np.linspace(start, goal, self.n_nodes)


class NoReproduce:
    """Not a method: it cannot reproduce."""

    def fit(self, demos):
        return self
