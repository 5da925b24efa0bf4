# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
# cython: initializedcheck=False
"""Compiled kernels of the E-step (:mod:`mcelmap.clustering`).

:func:`assign` finds the exact nearest node of every sample, with bounds. Each sample keeps
its ``k`` nearest nodes when it was last scanned (its candidates) and a lower bound on the
distance to every other node: the distance to the (k+1)-th nearest, lowered by the largest
node shift since. When the nearest candidate is closer than that bound, it is the nearest node
of all, at the cost of ``k`` distances; otherwise the sample is scanned against every node
again.

Squared distances are summed dimension by dimension as ``(p_0 - n_0)^2 + (p_1 - n_1)^2 + ...``
(the module is compiled with ``-ffp-contract=off``, so no fused multiply-add changes the
rounding), and ties go to the lowest node index: the labels equal ``numpy.argmin`` of the same
sums over all nodes.

:func:`accumulate` sums samples per (demonstration, node) cluster in sample order, as
``numpy.bincount`` with weights would, in one pass.
"""

from libc.math cimport INFINITY, sqrt
from libc.stdlib cimport free, malloc

cdef enum:
    BUFFER = 33  # the scan's buffer: MAX_CANDIDATES + 1 distances

#: Most candidates a sample can keep.
MAX_CANDIDATES = BUFFER - 1


cdef inline void insert(
    double* smallest, Py_ssize_t* owner, Py_ssize_t slot, double dist, Py_ssize_t node
) noexcept nogil:
    """Put ``dist`` of ``node`` at ``slot`` or before it, keeping ``smallest`` ascending."""
    while slot > 0 and smallest[slot - 1] > dist:
        smallest[slot] = smallest[slot - 1]
        owner[slot] = owner[slot - 1]
        slot -= 1
    smallest[slot] = dist
    owner[slot] = node


cdef Py_ssize_t scan(
    const double* point,
    const double* columns,
    Py_ssize_t n_nodes,
    Py_ssize_t n_dims,
    Py_ssize_t k,
    Py_ssize_t guess,
    double* distances,
    Py_ssize_t* candidates,
    double* outside,
) noexcept nogil:
    """Scan all nodes for one sample (``columns``: nodes as (d, M)): write its k candidates and
    bound, return its nearest node. ``guess`` is a node likely to be near it; ``distances`` is
    scratch space for M values."""
    cdef Py_ssize_t j, c, kept, first, last
    cdef double dist, limit, coordinate = point[0]
    cdef double smallest[BUFFER]
    cdef Py_ssize_t owner[BUFFER]
    # Node by node in the inner loop, so the compiler can vectorise it.
    for j in range(n_nodes):
        dist = coordinate - columns[j]
        distances[j] = dist * dist
    for c in range(1, n_dims):
        coordinate = point[c]
        for j in range(n_nodes):
            dist = coordinate - columns[c * n_nodes + j]
            distances[j] = distances[j] + dist * dist
    # The k + 1 nodes of index nearest the guess bound the (k + 1)-th smallest distance from
    # above; nodes farther than that bound cannot be among the k + 1 nearest. On a map whose
    # nodes follow a curve, the bound is nearly tight, so few nodes are sorted.
    kept = k + 1 if k < n_nodes else n_nodes
    first = min(max(guess - kept // 2, 0), n_nodes - kept)
    last = first + kept
    limit = distances[first]
    for j in range(first + 1, last):
        if distances[j] > limit:
            limit = distances[j]
    # The k + 1 smallest, ascending; a stable insertion keeps the lowest index first on ties.
    c = 0
    for j in range(n_nodes):
        dist = distances[j]
        if dist > limit:
            continue
        if c < kept:
            insert(smallest, owner, c, dist, j)
            c += 1
            if c == kept:
                limit = smallest[kept - 1]
        elif dist < limit:
            insert(smallest, owner, kept - 1, dist, j)
            limit = smallest[kept - 1]
    for j in range(k):
        candidates[j] = owner[j]
    outside[0] = sqrt(smallest[k]) if k < n_nodes else INFINITY
    return owner[0]


def assign(
    const double[:, ::1] points,
    const double[:, ::1] nodes,
    Py_ssize_t[:, ::1] candidates,
    double[::1] outside,
    Py_ssize_t[::1] labels,
    double largest_shift,
    double margin,
    bint rescan_all,
):
    """Write the nearest node of each sample (P, d) among ``nodes`` (M, d) into ``labels`` (P,).

    ``candidates`` (P, k) and ``outside`` (P,) are the bounds' state, updated in place; they
    are valid for nodes that have moved by at most ``largest_shift`` since the last call. A
    candidate must beat the bound by ``margin`` (absolute, to absorb rounding) to be accepted
    without a scan. With ``rescan_all`` every sample is scanned (the first call). Returns the
    number of samples scanned.
    """
    cdef Py_ssize_t n_points = points.shape[0], n_dims = points.shape[1]
    cdef Py_ssize_t n_nodes = nodes.shape[0], k = candidates.shape[1]
    cdef Py_ssize_t i, c, j, dim, nearest = 0, n_scans = 0
    cdef double dist, diff, best, bound
    cdef const double* point
    cdef const double* node
    cdef Py_ssize_t* row
    cdef double* columns
    cdef double* distances
    if nodes.shape[1] != n_dims:
        raise ValueError("points and nodes differ in dimension")
    if not 0 < k <= min(MAX_CANDIDATES, n_nodes):
        raise ValueError(f"candidates per sample must be in 1..min({MAX_CANDIDATES}, M)")
    if not candidates.shape[0] == outside.shape[0] == labels.shape[0] == n_points:
        raise ValueError("candidates, outside and labels need one row per sample")
    if n_points == 0:
        return 0
    columns = <double*> malloc(n_nodes * n_dims * sizeof(double))
    distances = <double*> malloc(n_nodes * sizeof(double))
    if columns == NULL or distances == NULL:
        free(columns)
        free(distances)
        raise MemoryError()
    with nogil:
        for j in range(n_nodes):
            for c in range(n_dims):
                columns[c * n_nodes + j] = nodes[j, c]
        for i in range(n_points):
            point = &points[i, 0]
            row = &candidates[i, 0]
            if not rescan_all:
                bound = outside[i] - largest_shift
                best = INFINITY
                nearest = 0
                for c in range(k):
                    j = row[c]
                    node = &nodes[j, 0]
                    diff = point[0] - node[0]
                    dist = diff * diff
                    for dim in range(1, n_dims):
                        diff = point[dim] - node[dim]
                        dist = dist + diff * diff
                    if dist < best or (dist == best and j < nearest):
                        best = dist
                        nearest = j
                if sqrt(best) + margin < bound:
                    outside[i] = bound
                    labels[i] = nearest
                    continue
            elif i > 0:
                nearest = labels[i - 1]  # samples come in order along each demonstration
            labels[i] = scan(
                point, columns, n_nodes, n_dims, k, nearest, distances, row, &outside[i]
            )
            n_scans += 1
    free(columns)
    free(distances)
    return n_scans


def accumulate(
    const Py_ssize_t[::1] demo_index,
    const Py_ssize_t[::1] labels,
    const double[:, :, ::1] coordinates,
    Py_ssize_t n_nodes,
    double[::1] counts,
    double[:, :, ::1] sums,
):
    """Add each sample to its cluster: ``counts`` (N * M,) and ``sums`` (3, N * M, d), both
    zeroed by the caller, for samples of demonstration ``demo_index`` (P,) at node ``labels``
    (P,), with coordinates (3, P, d). Cluster ``j * M + i`` is node i of demonstration j."""
    cdef Py_ssize_t n_points = labels.shape[0], n_dims = coordinates.shape[2]
    cdef Py_ssize_t n_clusters = counts.shape[0], i, k, c, key, bad = -1
    if demo_index.shape[0] != n_points or coordinates.shape[1] != n_points:
        raise ValueError("demo_index, labels and coordinates need one entry per sample")
    if coordinates.shape[0] != 3 or sums.shape[0] != 3 or sums.shape[1] != n_clusters:
        raise ValueError("sums must have shape (3, N * M, d) for coordinates (3, P, d)")
    if sums.shape[2] != n_dims or n_nodes < 1 or n_clusters % n_nodes:
        raise ValueError("sums and coordinates differ in dimension, or N * M is no multiple of M")
    with nogil:
        for i in range(n_points):
            key = demo_index[i] * n_nodes + labels[i]
            if not (0 <= labels[i] < n_nodes and 0 <= key < n_clusters):
                bad = i
                break
            counts[key] += 1.0
            for k in range(3):
                for c in range(n_dims):
                    sums[k, key, c] += coordinates[k, i, c]
    if bad >= 0:
        raise ValueError(f"sample {bad} has node {labels[bad]} or demonstration {demo_index[bad]} "
                         f"out of range")
