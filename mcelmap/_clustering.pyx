# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
# cython: initializedcheck=False
"""Compiled kernels of the E-step (:mod:`mcelmap.clustering`).

:func:`assign` finds the exact nearest node of every sample, with bounds. Each sample keeps
``k`` candidate nodes, its nearest and runner-up at the last call first, and two lower bounds:
``inner`` on the distance to the other candidates and ``outside`` on the distance to every
node that is not a candidate. A call lowers ``inner`` by the largest shift of those
candidates since the last call, and ``outside`` by the largest shift of all nodes. Then, in
order of cost:

1. the nearer of the first two candidates, if it beats ``inner`` and ``outside``, is the
   nearest node (two distances: only samples near a node's border with a third one go on);
2. else the nearest candidate, if it beats ``outside`` (``k`` distances);
3. else the sample borrows the candidates of the last sample scanned in this call, ``o``,
   whose bound for it is ``outside_o - |p - p_o|`` (triangle inequality), if ``p`` is near
   enough to ``p_o``; samples come in order along each demonstration, so one scan serves
   the next few dozen (and, on the first call, when no sample has bounds yet, every sample);
4. else the sample is scanned against every node: its ``k`` nearest become its candidates,
   the third and the (k+1)-th nearest distances its bounds.

Squared distances are summed dimension by dimension as ``(p_0 - n_0)^2 + (p_1 - n_1)^2 + ...``
(the module is compiled with ``-ffp-contract=off``, so no fused multiply-add changes the
rounding), and ties go to the lowest node index: the labels equal ``numpy.argmin`` of the same
sums over all nodes.

:func:`accumulate` sums samples per (demonstration, node) cluster in sample order, as
``numpy.bincount`` with weights would, in one pass.
"""

from libc.limits cimport INT_MAX
from libc.math cimport INFINITY, sqrt
from libc.stdlib cimport free, malloc

cdef enum:
    BUFFER = 33  # the scan's buffer: MAX_CANDIDATES + 1 distances
    BLOCK = 8  # nodes per bounding ball of a scan

#: Most candidates a sample can keep.
MAX_CANDIDATES = BUFFER - 1
# A sample borrows a scanned sample's candidates while their distance is at most this share of
# the scanned sample's slack (its bound less its nearest distance), so that the borrowed bound
# keeps about half the slack a scan would give it (measured on LASA: 0.25 needs the fewest
# scans over a fit).
cdef double BORROW_SHARE = 0.25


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


cdef inline double squared_distance(
    const double* point, const double* node, Py_ssize_t n_dims
) noexcept nogil:
    cdef double diff = point[0] - node[0]
    cdef double dist = diff * diff
    cdef Py_ssize_t dim
    for dim in range(1, n_dims):
        diff = point[dim] - node[dim]
        dist = dist + diff * diff
    return dist


cdef Py_ssize_t scan(
    const double* point,
    const double* nodes,
    Py_ssize_t n_nodes,
    Py_ssize_t n_dims,
    const double* centres,
    const double* radii,
    double margin,
    Py_ssize_t k,
    Py_ssize_t guess,
    double* distances,
    Py_ssize_t* inside,
    int* candidates,
    double* inner,
    double* outside,
) noexcept nogil:
    """Compare one sample with every node: write its k candidates, nearest first, and its
    bounds; return its nearest node. ``guess`` is a node likely to be near it; the nodes in
    blocks of ``BLOCK`` lie in balls of ``centres`` (B, d) and ``radii`` (B,); ``distances``
    and ``inside`` are scratch space for M values each."""
    cdef Py_ssize_t j, c, t, b, kept, first, last, within = 0
    cdef double dist, limit, reach
    cdef double smallest[BUFFER]
    cdef Py_ssize_t owner[BUFFER]
    # The k + 1 nodes of index nearest the guess bound the (k + 1)-th smallest distance from
    # above; nodes farther than that bound cannot be among the k + 1 nearest. On a map whose
    # nodes follow a curve, the bound is nearly tight, and the blocks of nodes whose ball is
    # beyond it (all but a few) are skipped whole.
    kept = k + 1 if k < n_nodes else n_nodes
    first = min(max(guess - kept // 2, 0), n_nodes - kept)
    last = first + kept
    limit = 0.0
    for j in range(first, last):
        dist = squared_distance(point, nodes + j * n_dims, n_dims)
        if dist > limit:
            limit = dist
    reach = sqrt(limit) + margin
    # The nodes within the bound, in index order.
    for b in range((n_nodes + BLOCK - 1) // BLOCK):
        dist = reach + radii[b]
        if squared_distance(point, centres + b * n_dims, n_dims) > dist * dist:
            continue
        for j in range(b * BLOCK, min(b * BLOCK + BLOCK, n_nodes)):
            dist = squared_distance(point, nodes + j * n_dims, n_dims)
            if dist <= limit:
                distances[within] = dist
                inside[within] = j
                within += 1
    # The k + 1 smallest of them, ascending: a stable insertion keeps the lowest index first
    # on ties.
    c = 0
    for t in range(within):
        dist = distances[t]
        if c < kept:
            insert(smallest, owner, c, dist, inside[t])
            c += 1
        elif dist < smallest[kept - 1]:
            insert(smallest, owner, kept - 1, dist, inside[t])
    for j in range(k):
        candidates[j] = <int> owner[j]
    inner[0] = sqrt(smallest[2]) if k > 2 else INFINITY
    outside[0] = sqrt(smallest[k]) if k < n_nodes else INFINITY
    return owner[0]


cdef void bounding_balls(
    const double* nodes, Py_ssize_t n_nodes, Py_ssize_t n_dims, double* centres, double* radii
) noexcept nogil:
    """For each block of ``BLOCK`` consecutive nodes, the centre of its bounding box and the
    largest distance of its nodes from that centre."""
    cdef Py_ssize_t b, j, c, end
    cdef double low, high, dist
    for b in range((n_nodes + BLOCK - 1) // BLOCK):
        end = min(b * BLOCK + BLOCK, n_nodes)
        for c in range(n_dims):
            low = high = nodes[b * BLOCK * n_dims + c]
            for j in range(b * BLOCK + 1, end):
                low = min(low, nodes[j * n_dims + c])
                high = max(high, nodes[j * n_dims + c])
            centres[b * n_dims + c] = 0.5 * (low + high)
        radii[b] = 0.0
        for j in range(b * BLOCK, end):
            dist = sqrt(squared_distance(nodes + j * n_dims, centres + b * n_dims, n_dims))
            radii[b] = max(radii[b], dist)


cdef inline void swap(int* row, Py_ssize_t a, Py_ssize_t b) noexcept nogil:
    cdef int node = row[a]
    row[a] = row[b]
    row[b] = node


cdef inline Py_ssize_t nearest_candidate(
    const double* point,
    const double* nodes,
    Py_ssize_t n_dims,
    int* candidates,
    Py_ssize_t k,
    double* best,
    double* third,
) noexcept nogil:
    """The nearest of the ``k`` candidates (the lowest index on ties), moved to the front of
    ``candidates`` with the runner-up after it; writes its squared distance to ``best`` and
    the third smallest candidate distance to ``third`` (infinite if k < 3)."""
    cdef Py_ssize_t c, j, nearest_slot = 0, runner_slot = -1
    cdef double dist[BUFFER]
    for c in range(k):
        dist[c] = squared_distance(point, nodes + candidates[c] * n_dims, n_dims)
        if dist[c] < dist[nearest_slot] or (
            dist[c] == dist[nearest_slot] and candidates[c] < candidates[nearest_slot]
        ):
            nearest_slot = c
    best[0] = dist[nearest_slot]
    third[0] = INFINITY
    for c in range(k):
        if c == nearest_slot:
            continue
        if runner_slot < 0 or dist[c] < dist[runner_slot]:
            if runner_slot >= 0:
                third[0] = dist[runner_slot]
            runner_slot = c
        elif dist[c] < third[0]:
            third[0] = dist[c]
    j = candidates[nearest_slot]
    swap(candidates, nearest_slot, 0)
    if runner_slot >= 0:
        swap(candidates, nearest_slot if runner_slot == 0 else runner_slot, 1)
    return j


def assign(
    const double[:, ::1] points,
    const double[:, ::1] nodes,
    int[:, ::1] candidates,
    double[::1] inner,
    double[::1] outside,
    Py_ssize_t[::1] labels,
    const double[::1] shifts,
    double margin,
    bint first,
):
    """Write the nearest node of each sample (P, d) among ``nodes`` (M, d) into ``labels`` (P,).

    ``candidates`` (P, k) C ints, ``inner`` (P,) and ``outside`` (P,) are the bounds' state,
    updated in place; ``shifts`` (M,) are the distances the nodes have moved since the last
    call. A node must beat a bound by ``margin`` (absolute, to absorb rounding) to be accepted
    without a scan. On the ``first`` call the state is only written, and ``shifts`` not read.
    Returns the number of samples scanned.
    """
    cdef Py_ssize_t n_points = points.shape[0], n_dims = points.shape[1]
    cdef Py_ssize_t n_nodes = nodes.shape[0], k = candidates.shape[1]
    cdef Py_ssize_t exact = 2 if k > 1 else 1
    cdef Py_ssize_t i, c, j, slot, nearest = 0, origin = -1, n_scans = 0
    cdef double dist, best, third, bound, step, reach = 0.0, largest_shift = 0.0, inner_shift
    cdef const double* point
    cdef const double* node_rows = &nodes[0, 0]
    cdef int* row
    cdef Py_ssize_t n_blocks = (n_nodes + BLOCK - 1) // BLOCK
    cdef double* centres
    cdef double* radii
    cdef double* distances
    cdef Py_ssize_t* inside
    if nodes.shape[1] != n_dims or shifts.shape[0] != n_nodes:
        raise ValueError("points and nodes differ in dimension, or shifts are not one per node")
    if not 0 < k <= min(MAX_CANDIDATES, n_nodes):
        raise ValueError(f"candidates per sample must be in 1..min({MAX_CANDIDATES}, M)")
    if n_nodes > INT_MAX:
        raise ValueError(f"candidates are C ints: at most {INT_MAX} nodes")
    if not (
        candidates.shape[0] == inner.shape[0] == outside.shape[0] == labels.shape[0] == n_points
    ):
        raise ValueError("candidates, inner, outside and labels need one row per sample")
    if n_points == 0:
        return 0
    centres = <double*> malloc(n_blocks * n_dims * sizeof(double))
    radii = <double*> malloc(n_blocks * sizeof(double))
    distances = <double*> malloc(n_nodes * sizeof(double))
    inside = <Py_ssize_t*> malloc(n_nodes * sizeof(Py_ssize_t))
    if centres == NULL or radii == NULL or distances == NULL or inside == NULL:
        free(centres)
        free(radii)
        free(distances)
        free(inside)
        raise MemoryError()
    with nogil:
        bounding_balls(node_rows, n_nodes, n_dims, centres, radii)
        for j in range(n_nodes):
            if not first and shifts[j] > largest_shift:
                largest_shift = shifts[j]
        for i in range(n_points):
            point = &points[i, 0]
            row = &candidates[i, 0]
            if not first:
                # 1. The nearer of the first two candidates.
                inner_shift = 0.0
                for c in range(exact, k):
                    if shifts[row[c]] > inner_shift:
                        inner_shift = shifts[row[c]]
                bound = outside[i] - largest_shift
                best = INFINITY
                slot = 0
                for c in range(exact):
                    dist = squared_distance(point, node_rows + row[c] * n_dims, n_dims)
                    if dist < best or (dist == best and row[c] < row[slot]):
                        best = dist
                        slot = c
                if sqrt(best) + margin < min(inner[i] - inner_shift, bound):
                    swap(row, slot, 0)
                    labels[i] = row[0]
                    inner[i] = inner[i] - inner_shift
                    outside[i] = bound
                    continue
                # 2. The nearest candidate.
                nearest = nearest_candidate(point, node_rows, n_dims, row, k, &best, &third)
                if sqrt(best) + margin < bound:
                    labels[i] = nearest
                    inner[i] = sqrt(third)
                    outside[i] = bound
                    continue
            elif i > 0:
                nearest = labels[i - 1]
            # 3. The candidates of the last sample scanned.
            if origin >= 0:
                step = sqrt(squared_distance(point, &points[origin, 0], n_dims))
                if step <= reach:
                    for c in range(k):
                        row[c] = candidates[origin, c]
                    nearest = nearest_candidate(point, node_rows, n_dims, row, k, &best, &third)
                    bound = outside[origin] - step
                    if sqrt(best) + margin < bound:
                        labels[i] = nearest
                        inner[i] = sqrt(third)
                        outside[i] = bound
                        continue
            # 4. A scan.
            labels[i] = scan(
                point, node_rows, n_nodes, n_dims, centres, radii, margin, k, nearest, distances,
                inside, row, &inner[i], &outside[i],
            )
            n_scans += 1
            origin = i
            dist = squared_distance(point, node_rows + labels[i] * n_dims, n_dims)
            reach = BORROW_SHARE * (outside[i] - sqrt(dist))
    free(centres)
    free(radii)
    free(distances)
    free(inside)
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
    cdef Py_ssize_t n_clusters = counts.shape[0], i, end, t, k, c, key, bad = -1
    cdef Py_ssize_t source_plane = n_points * n_dims, target_plane = n_clusters * n_dims
    cdef double total
    cdef const double* source
    cdef double* target
    if demo_index.shape[0] != n_points or coordinates.shape[1] != n_points:
        raise ValueError("demo_index, labels and coordinates need one entry per sample")
    if coordinates.shape[0] != 3 or sums.shape[0] != 3 or sums.shape[1] != n_clusters:
        raise ValueError("sums must have shape (3, N * M, d) for coordinates (3, P, d)")
    if sums.shape[2] != n_dims or n_nodes < 1 or n_clusters % n_nodes:
        raise ValueError("sums and coordinates differ in dimension, or N * M is no multiple of M")
    if n_points == 0:
        return
    source = &coordinates[0, 0, 0]
    target = &sums[0, 0, 0]
    with nogil:
        i = 0
        while i < n_points:
            key = demo_index[i] * n_nodes + labels[i]
            if not (0 <= labels[i] < n_nodes and 0 <= key < n_clusters):
                bad = i
                break
            # A run of samples of one cluster (samples in order along a demonstration come about
            # T / M to a node): its sums stay in a register, not in memory between two samples,
            # and still take the samples in order. Counts are integers: adding the run's
            # length is exact.
            end = i + 1
            while end < n_points and labels[end] == labels[i] and demo_index[end] == demo_index[i]:
                end += 1
            counts[key] += end - i
            for k in range(3):
                for c in range(n_dims):
                    total = target[k * target_plane + key * n_dims + c]
                    for t in range(i, end):
                        total = total + source[k * source_plane + t * n_dims + c]
                    target[k * target_plane + key * n_dims + c] = total
            i = end
    if bad >= 0:
        raise ValueError(f"sample {bad} has node {labels[bad]} or demonstration {demo_index[bad]} "
                         f"out of range")
