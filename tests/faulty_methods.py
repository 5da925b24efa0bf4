"""Plug-in methods that misbehave, for the jobs' fault tests (``--method
faulty_methods:RaisesInFit``); this folder is on ``sys.path`` under pytest (subprocesses get it
through PYTHONPATH)."""

from __future__ import annotations

import os
import time

import numpy as np
from plugin_methods import StraightLine

# Each misbehaves on top of the well-behaved straight line of the plug-in tests.
_Line = StraightLine


class RaisesInFit(_Line):
    def fit(self, demos):
        raise ValueError("the demonstrations are too short\nsecond line")


class RaisesInReproduce(_Line):
    def reproduce(self, constraints):
        raise RuntimeError("no path")


class ReturnsNone(_Line):
    def reproduce(self, constraints):
        return None


class NanPath(_Line):
    def reproduce(self, constraints):
        path = super().reproduce(constraints)
        path[3] = np.nan
        return path


class InfPath(_Line):
    def reproduce(self, constraints):
        path = super().reproduce(constraints)
        path[3, 1] = np.inf
        return path


class FlatPath(_Line):
    """A path of the wrong shape: a coordinate short ((M, 2) for a 3-D skill)."""

    def reproduce(self, constraints):
        return super().reproduce(constraints)[:, :-1]


class ExitsInFit(_Line):
    """Ends its process in the fit, as a crashing native library would."""

    def fit(self, demos):
        os._exit(3)


class SleepsInFit(_Line):
    """A fit that hangs for ``seconds``."""

    def __init__(self, n_nodes: int = 100, seconds: float = 3600.0) -> None:
        super().__init__(n_nodes)
        self.seconds = seconds

    def fit(self, demos):
        time.sleep(self.seconds)
        return super().fit(demos)
