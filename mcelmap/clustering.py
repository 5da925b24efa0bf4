"""The E-step: each sample is clustered to its nearest node (paper Alg. 1, lines 6-9).

A sample belongs to the node at the smallest Euclidean distance; ties go to the lowest node
index (distances compared as float64 sums of squared coordinate differences). Nodes without
samples have empty clusters.

:class:`NodeAssignment` keeps the assignment between EM iterations. Each sample keeps
:data:`N_CANDIDATES` candidate nodes (the nearest when it was last scanned) and lower bounds on
the distance to the other nodes, so while the nodes move little an iteration costs about two
distances per sample, and samples in order along a demonstration share a scan; the compiled
kernel :mod:`mcelmap._clustering` does the work. The result equals an exhaustive search.
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass

import numpy as np

try:
    from mcelmap import _clustering
except ImportError as exc:  # a source tree without its build shadows the installed package
    raise ImportError(
        f"mcelmap's compiled extension _clustering is missing from {__file__.rsplit('/', 1)[0]}: "
        "this source tree has not been built (pip install -e .), or it shadows an installed "
        "mcelmap (run from outside the checkout)"
    ) from exc
from mcelmap.demonstrations import DemonstrationSet

# Bounds must clear each other by this much of the coordinates' magnitude: it absorbs the
# rounding of distances and of bounds carried over many iterations (about 1e-15 relative).
_MARGIN = 1e-9
#: Nodes a sample re-checks every iteration before its bound forces a new scan.
N_CANDIDATES = 12


def nearest_nodes(points: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Index of the nearest node of each sample: (P, d), (M, d) -> (P,) ints."""
    return NodeAssignment(points).assign(nodes)


class NodeAssignment:
    """The nearest-node assignment of a fixed sample set, updated as the nodes move.

    Parameters
    ----------
    points:
        (P, d) samples; they do not change between calls.

    Attributes
    ----------
    n_scans_ : samples that the last :meth:`assign` compared with every node.
    """

    def __init__(self, points: np.ndarray) -> None:
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        self._scale = float(np.abs(self.points).max(initial=0.0))
        self.n_scans_ = 0
        self._nodes: np.ndarray | None = None
        self._candidates = np.empty((0, 0), dtype=np.intc)
        self._inner = np.empty(len(self.points))
        self._outside = np.empty(len(self.points))

    def copy(self) -> NodeAssignment:
        """An independent assignment with the same state (to warm-start another EM run)."""
        twin = copy.copy(self)
        # The kernel updates only these in place; the rest is replaced, never modified.
        twin._candidates = self._candidates.copy()
        twin._inner, twin._outside = self._inner.copy(), self._outside.copy()
        return twin

    def assign(self, nodes: np.ndarray) -> np.ndarray:
        """Assign every sample to its nearest node of ``nodes`` (M, d); returns (P,) labels, a new
        array on every call."""
        nodes = np.ascontiguousarray(nodes, dtype=np.float64)
        first = self._nodes is None or self._nodes.shape != nodes.shape
        if first:
            k = min(N_CANDIDATES, len(nodes))
            self._candidates = np.empty((len(self.points), k), dtype=np.intc)
            shifts = np.zeros(len(nodes))
        else:
            shifts = np.sqrt(((nodes - self._nodes) ** 2).sum(axis=1))
        labels = np.empty(len(self.points), dtype=np.intp)
        margin = _MARGIN * (self._scale + float(np.abs(nodes).max()) + float(shifts.max()))
        self.n_scans_ = _clustering.assign(
            self.points, nodes, self._candidates, self._inner, self._outside, labels, shifts,
            margin, first,
        )  # fmt: skip
        self._nodes = nodes.copy()
        return labels


@dataclass(frozen=True)
class ClusterStatistics:
    """What the energies need of a clustering, per demonstration and in total.

    Attributes
    ----------
    demo_counts:
        (N, M) number of samples of demonstration j in the cluster of node i
        (``diag(W_j)`` of the paper).
    demo_sums:
        (3, N, M, d) sum over those samples of each coordinate (``K_j D_j``, ``K_j D_T,j``,
        ``K_j D_L,j``).
    """

    demo_counts: np.ndarray
    demo_sums: np.ndarray

    # Cached: the EM reads the totals several times per iteration.
    @functools.cached_property
    def counts(self) -> np.ndarray:
        """(M,) ``diag(W)``: samples of all demonstrations per node."""
        return self.demo_counts.sum(axis=0)

    @functools.cached_property
    def sums(self) -> np.ndarray:
        """(3, M, d) ``K g``, ``K g_T``, ``K g_L``."""
        return self.demo_sums.sum(axis=1)


def cluster_statistics(
    data: DemonstrationSet, labels: np.ndarray, n_nodes: int
) -> ClusterStatistics:
    """Per-demonstration counts and coordinate sums of a nearest-node assignment."""
    n_demos, n_dims = data.n_demos, data.n_dims
    counts = np.zeros(n_demos * n_nodes)
    sums = np.zeros((3, n_demos * n_nodes, n_dims))
    _clustering.accumulate(
        data.demo_index, np.asarray(labels, dtype=np.intp), data.coordinates, n_nodes, counts, sums
    )
    return ClusterStatistics(
        demo_counts=counts.reshape(n_demos, n_nodes),
        demo_sums=sums.reshape(3, n_demos, n_nodes, n_dims),
    )
