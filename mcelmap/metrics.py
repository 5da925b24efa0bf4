r"""Trajectory-similarity metrics for evaluating learning-from-demonstration reproductions.

The metrics follow the evaluations of Hertel & Azadeh, "Robot Learning Using
Multi-Coordinate Elastic Maps", and of Ravichandar et al., ICRA 2019 (MCCB). Every
metric is "lower is better" and returns a Python ``float``. A curve is a numpy array of
shape ``(n, d)``: ``n`` samples (points) of a ``d``-dimensional trajectory, ``d >= 1``.
A 1-D array of shape ``(n,)`` is accepted and treated as ``(n, 1)``. The two curves of
a comparison may have different numbers of samples, but must have the same ``d``.
Below, ``a`` (the reproduction) has ``n`` samples and ``b`` (the reference) has ``m``.

Resampling
----------
``resample(curve, n)`` reparametrises a curve by its *normalised index*: sample ``k``
of an ``N``-sample curve sits at parameter ``s_k = k / (N - 1)`` in ``[0, 1]`` (uniform
time, total duration 1), and the output takes the ``n`` parameters ``j / (n - 1)``,
interpolating linearly between neighbouring samples. Endpoints are kept exactly and a
curve resampled to its own length is returned unchanged. It is *not* an arc-length
reparametrisation: the timing of the samples matters. ``sse``, ``angular_similarity``
and ``swept_area`` resample the reference ``b`` to ``n`` samples (``a`` is used as
given); ``frechet`` and ``dtw`` align the curves themselves and never resample;
``jerk`` takes a single curve.

Metrics
-------
``frechet(a, b)`` -- discrete Fréchet distance (Eiter & Mannila, 1994)::

    F(a, b) = min over couplings C of  max_{(i, j) in C} ||a_i - b_j||

where a coupling is a monotone lattice path from ``(0, 0)`` to ``(n-1, m-1)`` with
steps ``(1, 0)``, ``(0, 1)``, ``(1, 1)``. Units: those of the curves. Symmetric;
invariant to a common rigid motion (translation, rotation, reflection) of both curves
and to repeating samples; ``F(s a, s b) = |s| F(a, b)``.

``dtw(a, b)`` -- dynamic time warping distance with the classic symmetric step pattern
(steps ``(1, 0)``, ``(0, 1)``, ``(1, 1)``, each of weight 1, no window)::

    DTW(a, b) = min over warping paths W of  sum_{(i, j) in W} ||a_i - b_j||

Units: those of the curves (a sum of ``max(n, m)`` to ``n + m - 1`` point
distances, so it grows with the sampling density). Symmetric; invariant to a common
rigid motion; ``DTW(s a, s b) = |s| DTW(a, b)``.

``sse(a, b)`` -- sum of squared errors after resampling ``b`` to ``n`` samples
(``b~ = resample(b, n)``)::

    SSE(a, b) = sum_{i=0}^{n-1} ||a_i - b~_i||^2

Units: (curve units)^2. Invariant to a common rigid motion; ``SSE(s a, s b) =
s^2 SSE(a, b)``; not symmetric when ``n != m``; grows with ``n``.

``angular_similarity(a, b)`` -- mean angle between corresponding segment directions.
With ``b~ = resample(b, n)``, ``u_k = a_{k+1} - a_k`` and ``v_k = b~_{k+1} - b~_k``
(``k = 0 .. n-2``) and their unit vectors ``u^_k``, ``v^_k``::

    ANG(a, b) = (1 / (n - 1)) sum_k angle(u^_k, v^_k),
    angle(u^, v^) = 2 atan2(||u^ - v^||, ||u^ + v^||)   (in [0, pi])

The half-angle ``atan2`` form (Kahan) is accurate near 0 and pi in any dimension,
unlike ``arccos`` of the dot product. Units: radians, in ``[0, pi]``. Zero-length
segments (norm <= 1e-12 times the curve's longest segment) have no direction: a curve
keeps its previous heading through them (forward fill; leading ones take the first
defined heading). If neither curve has any non-zero segment the result is 0; if
exactly one of them is stationary every angle is taken as pi/2 (orthogonal, "no
agreement"), so the result is pi/2. Invariant to translation and to uniform positive
scaling of either curve separately, and to a common rotation; not symmetric when
``n != m``.

``jerk(curve, dt=None)`` -- sum of squared jerk magnitudes, with the jerk estimated by
the third forward difference::

    J(x) = sum_{k=0}^{n-4} || (x_{k+3} - 3 x_{k+2} + 3 x_{k+1} - x_k) / dt^3 ||^2

With ``dt=None`` the samples are uniform in time over a total duration of 1, i.e.
``dt = 1 / (n - 1)``. Units: (curve units)^2 / s^6 (taking the time unit as seconds).
Needs ``n >= 4``. It is a *sum* over the ``n - 3`` samples, not a mean, so it grows
linearly with ``n`` for a fixed smooth motion (divide by ``n - 3`` for the mean
squared jerk). Invariant to translation and rotation; ``J(s x) = s^2 J(x)``. A
straight line traversed at constant speed gives 0 and the cubic ``x(t) = c t^3`` gives
``36 ||c||^2 (n - 3)`` for any ``dt``.

``swept_area(a, b)`` -- swept error area (MCCB evaluation). With ``b~ = resample(b,
n)``, each pair of consecutive corresponding point pairs spans the quadrilateral
``(a_i, a_{i+1}, b~_{i+1}, b~_i)``, split along the diagonal ``a_i -- b~_{i+1}`` into
the triangles ``(a_i, a_{i+1}, b~_{i+1})`` and ``(a_i, b~_{i+1}, b~_i)``::

    SA(a, b) = sum_{i=0}^{n-2} [ T(a_i, a_{i+1}, b~_{i+1}) + T(a_i, b~_{i+1}, b~_i) ],
    T(p, q, r) = 1/2 |(q - p) ^ (r - p)|

where ``|u ^ v| = sqrt(det [[u.u, u.v], [u.v, v.v]])`` is the area of the
parallelogram spanned by ``u`` and ``v``: ``|u_x v_y - u_y v_x|`` for ``d == 2``
(shoelace / 2-D cross product), ``||u x v||`` for ``d == 3``, and for ``d >= 4`` the
Gram determinant evaluated through the Lagrange identity ``sum_{p<q} (u_p v_q -
u_q v_p)^2`` (no cancellation). Triangle areas are unsigned, so where the curves cross
(a bow-tie quadrilateral) both lobes count positively. Units: (curve units)^2.
Needs ``d >= 2`` (in 1-D every area is 0, so ``d == 1`` raises). Invariant to a common
rigid motion; ``SA(s a, s b) = s^2 SA(a, b)``; not exactly symmetric in general
because of the resampling and the choice of diagonal.

Every metric of a curve with itself is 0.

Input validation
----------------
Inputs that cannot be converted to a real array, are not 1-D or 2-D, have ``d == 0``,
contain NaN or infinity, have too few samples for the metric, or whose dimensions
``d`` differ raise :class:`MetricInputError` (a ``ValueError``) whose message starts
with the name of the offending argument.

Implementation notes
--------------------
``frechet`` and ``dtw`` run the ``O(n m)`` dynamic programme one anti-diagonal at a
time: all cells of an anti-diagonal are independent given the previous two, so each
step is a handful of numpy operations on a vector of at most ``min(n, m)`` entries.
The point-distance matrix is precomputed with :func:`scipy.spatial.distance.cdist`
when it has at most ``2**22`` entries (32 MiB); beyond that each anti-diagonal's
distances are computed on the fly, so memory stays ``O(n + m)``.
"""

from __future__ import annotations

import numbers

import numpy as np
from scipy.spatial.distance import cdist

from mcelmap.errors import MCElmapError

__all__ = [
    "MetricInputError",
    "angular_similarity",
    "dtw",
    "frechet",
    "jerk",
    "resample",
    "sse",
    "swept_area",
]

# Largest point-distance matrix (in entries) that frechet/dtw precompute densely.
_DENSE_MAX_CELLS = 2**22

# A segment shorter than this fraction of the curve's longest segment has no direction.
_ZERO_SEGMENT_RTOL = 1e-12


class MetricInputError(MCElmapError):
    """Invalid input to a metric; the message names the argument and the problem."""


# ----------------------------------------------------------------------------- validation


def _as_curve(x, name: str, min_points: int = 1) -> np.ndarray:
    """Validate ``x`` and return it as a C-contiguous float64 array of shape (n, d)."""
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise MetricInputError(f"{name}: cannot be converted to a numeric array ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise MetricInputError(f"{name}: expected a real numeric array, got dtype {arr.dtype}")
    if arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    elif arr.ndim != 2:
        raise MetricInputError(
            f"{name}: expected an array of shape (n,) or (n, d), got {arr.ndim}-D shape {arr.shape}"
        )
    if arr.shape[1] == 0:
        raise MetricInputError(f"{name}: has zero coordinates per point (shape {arr.shape})")
    n = arr.shape[0]
    if n < min_points:
        raise MetricInputError(f"{name}: too short, needs at least {min_points} point(s), got {n}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    finite = np.isfinite(arr)
    if not finite.all():
        bad_rows = np.flatnonzero(~finite.all(axis=1))
        raise MetricInputError(
            f"{name}: contains non-finite values (NaN or inf) in {bad_rows.size} row(s), "
            f"first at row {bad_rows[0]}"
        )
    return arr


def _check_same_dim(a: np.ndarray, b: np.ndarray, name_a: str = "a", name_b: str = "b") -> None:
    if a.shape[1] != b.shape[1]:
        raise MetricInputError(
            f"{name_b}: dimension mismatch, {name_a} has d={a.shape[1]} coordinates per point "
            f"but {name_b} has d={b.shape[1]}"
        )


def _pair(a, b, min_a: int, min_b: int) -> tuple[np.ndarray, np.ndarray]:
    a = _as_curve(a, "a", min_a)
    b = _as_curve(b, "b", min_b)
    _check_same_dim(a, b)
    return a, b


# ----------------------------------------------------------------------------- resampling


def _resample(curve: np.ndarray, n: int) -> np.ndarray:
    """Resample a validated (N, d) curve to n samples over normalised index."""
    big_n = curve.shape[0]
    if n == big_n:
        return curve.copy()
    if big_n == 1:
        return np.repeat(curve, n, axis=0)
    if n == 1:
        return curve[:1].copy()
    # k * (N - 1) / (n - 1) is exact at both ends (0 and N - 1).
    pos = np.arange(n) * (big_n - 1) / (n - 1)
    idx = np.minimum(pos.astype(np.intp), big_n - 2)
    frac = (pos - idx)[:, None]
    lo = curve[idx]
    out = lo + frac * (curve[idx + 1] - lo)
    out[-1] = curve[-1]  # frac == 1 there; lo + 1 * (hi - lo) may differ from hi by an ulp
    return out


def resample(curve, n: int) -> np.ndarray:
    """Resample a curve to ``n`` samples by linear interpolation over normalised index.

    Sample ``k`` of the ``N``-sample input is placed at parameter ``k / (N - 1)`` in
    ``[0, 1]`` (uniform time, total duration 1); the output is the piecewise-linear
    interpolant evaluated at ``j / (n - 1)``, ``j = 0 .. n-1``. This is a time (index)
    reparametrisation, not an arc-length one.

    Parameters
    ----------
    curve : array_like, shape (N, d) or (N,)
        Input curve with ``N >= 1`` samples. A 1-D input is treated as ``(N, 1)``.
    n : int
        Number of output samples, ``n >= 1``.

    Returns
    -------
    numpy.ndarray, shape (n, d)
        The resampled curve (float64, a new array). Both endpoints are reproduced
        exactly; ``n == N`` returns a copy of the input; ``N == 1`` repeats the single
        point; ``n == 1`` returns the first point.

    Raises
    ------
    MetricInputError
        If ``curve`` is invalid (see the module docstring) or ``n`` is not an integer
        ``>= 1``.
    """
    arr = _as_curve(curve, "curve", 1)
    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        raise MetricInputError(f"n: expected an integer number of samples, got {n!r}")
    if n < 1:
        raise MetricInputError(f"n: number of samples must be >= 1, got {n}")
    return _resample(arr, int(n))


# ------------------------------------------------------------------- alignment distances


def _antidiagonal_dp(a: np.ndarray, b: np.ndarray, combine, squared: bool) -> float:
    """Run the Fréchet/DTW lattice DP over anti-diagonals and return the corner value.

    Cell value ``C[i, j] = combine(dist[i, j], min(C[i-1, j], C[i, j-1], C[i-1, j-1]))``
    with ``C[0, 0] = dist[0, 0]``; ``combine`` is ``np.maximum`` (Fréchet) or
    ``np.add`` (DTW). ``squared`` selects squared Euclidean point distances.
    """
    if a.shape[0] > b.shape[0]:  # both recursions are symmetric; keep diagonals short
        a, b = b, a
    n, m = a.shape[0], b.shape[0]
    metric = "sqeuclidean" if squared else "euclidean"
    if m == 1:  # then n == 1 too
        return float(cdist(a, b, metric)[0, 0])

    dense = n * m <= _DENSE_MAX_CELLS
    if dense:
        flat = cdist(a, b, metric).ravel()
        first = flat[0]
    else:
        b_rev = np.ascontiguousarray(b[::-1])  # b_rev[m-1-j] == b[j]
        diff_buf = np.empty((n, a.shape[1]))
        dist_buf = np.empty(n)
        first = float(np.sum((a[0] - b[0]) ** 2))
        if not squared:
            first = np.sqrt(first)

    inf = np.inf
    # Buffers for diagonals k-2, k-1 and k; entry i + 1 holds cell (i, k - i), and the
    # entries just outside the valid range are kept at +inf.
    prev2 = np.full(n + 2, inf)
    prev1 = np.full(n + 2, inf)
    cur = np.full(n + 2, inf)
    tmp = np.empty(n)
    prev1[1] = first
    step = m - 1
    for k in range(1, n + m - 1):
        lo = k - m + 1 if k >= m else 0
        hi = k if k < n else n - 1
        length = hi - lo + 1
        t = tmp[:length]
        # predecessors of (i, j): (i-1, j) and (i, j-1) on diagonal k-1, (i-1, j-1) on k-2
        np.minimum(prev1[lo : hi + 1], prev1[lo + 1 : hi + 2], out=t)
        np.minimum(t, prev2[lo : hi + 1], out=t)
        if dense:
            start = k + lo * step  # flat index of cell (lo, k - lo)
            dist = flat[start : start + (length - 1) * step + 1 : step]
        else:
            # cells (i, k - i), i = lo..hi  ->  b[k - i] == b_rev[m - 1 - k + i]
            off = m - 1 - k
            diff = diff_buf[:length]
            np.subtract(a[lo : hi + 1], b_rev[off + lo : off + hi + 1], out=diff)
            np.square(diff, out=diff)
            dist = dist_buf[:length]
            np.sum(diff, axis=1, out=dist)
            if not squared:
                np.sqrt(dist, out=dist)
        combine(t, dist, out=cur[lo + 1 : hi + 2])
        cur[lo] = inf
        cur[hi + 2] = inf
        prev2, prev1, cur = prev1, cur, prev2
    return float(prev1[n])


def frechet(a, b) -> float:
    """Discrete Fréchet distance between two curves (Eiter & Mannila, 1994).

    ``min`` over monotone couplings of ``(0..n-1)`` with ``(0..m-1)`` (steps (1,0),
    (0,1), (1,1)) of the largest Euclidean distance between coupled points. Computed
    over anti-diagonals with numpy on squared distances (exact max/min, one square
    root at the end), ``O(n m)`` time.

    Parameters
    ----------
    a : array_like, shape (n, d) or (n,)
        First curve, ``n >= 1``.
    b : array_like, shape (m, d) or (m,)
        Second curve, ``m >= 1``, same ``d``.

    Returns
    -------
    float
        The distance, in the curves' units; ``>= 0``, symmetric in ``a`` and ``b``.

    Raises
    ------
    MetricInputError
        On invalid input (see the module docstring).
    """
    a, b = _pair(a, b, 1, 1)
    return float(np.sqrt(_antidiagonal_dp(a, b, np.maximum, squared=True)))


def dtw(a, b) -> float:
    """Dynamic time warping distance between two curves.

    ``min`` over warping paths from ``(0, 0)`` to ``(n-1, m-1)`` with the classic
    symmetric step pattern (steps (1,0), (0,1), (1,1), unit weights, no window, no
    normalisation) of the sum of Euclidean distances between matched points.
    Computed over anti-diagonals with numpy, ``O(n m)`` time.

    Parameters
    ----------
    a : array_like, shape (n, d) or (n,)
        First curve, ``n >= 1``.
    b : array_like, shape (m, d) or (m,)
        Second curve, ``m >= 1``, same ``d``.

    Returns
    -------
    float
        The distance, in the curves' units; ``>= 0``, symmetric in ``a`` and ``b``.

    Raises
    ------
    MetricInputError
        On invalid input (see the module docstring).
    """
    a, b = _pair(a, b, 1, 1)
    return _antidiagonal_dp(a, b, np.add, squared=False)


# ------------------------------------------------------------------- resampling metrics


def sse(a, b) -> float:
    """Sum of squared errors between ``a`` and the reference ``b`` resampled to ``a``.

    ``b`` is resampled to ``n`` samples by linear interpolation over normalised index
    (time) parameter, ``b~ = resample(b, n)``, and ``SSE = sum_i ||a_i - b~_i||^2``.

    Parameters
    ----------
    a : array_like, shape (n, d) or (n,)
        Reproduction, ``n >= 1``.
    b : array_like, shape (m, d) or (m,)
        Reference, ``m >= 1``, same ``d``.

    Returns
    -------
    float
        The SSE in (curve units)^2.

    Raises
    ------
    MetricInputError
        On invalid input (see the module docstring).
    """
    a, b = _pair(a, b, 1, 1)
    diff = a - _resample(b, a.shape[0])
    return float(np.einsum("ij,ij->", diff, diff))


def _headings(curve: np.ndarray) -> np.ndarray | None:
    """Unit segment directions of a curve, forward/back-filled over zero-length segments.

    Returns ``None`` if the curve has no segment of non-zero length.
    """
    seg = np.diff(curve, axis=0)
    norms = np.sqrt(np.einsum("ij,ij->i", seg, seg))
    longest = norms.max()
    if longest == 0.0:
        return None
    defined = norms > _ZERO_SEGMENT_RTOL * longest
    idx = np.where(defined, np.arange(norms.size), -1)
    np.maximum.accumulate(idx, out=idx)  # last defined segment at or before k
    idx[idx < 0] = np.argmax(defined)  # leading gaps: first defined segment
    return seg[idx] / norms[idx, None]


def angular_similarity(a, b) -> float:
    """Mean angle between corresponding segment directions of two curves.

    ``b`` is resampled to ``n`` samples by normalised index; for each of the ``n - 1``
    segment pairs the angle between the unit directions ``u``, ``v`` is
    ``2 atan2(||u - v||, ||u + v||)`` (accurate over all of ``[0, pi]``), and the
    result is the mean over segments.

    Zero-length segments (norm <= 1e-12 times the curve's longest segment) have no
    direction; a curve keeps its previous heading through them (leading ones take the
    first defined heading), so no NaN arises. If both curves are stationary (all
    segments zero-length) the result is 0; if only one is, it is ``pi / 2``.

    Parameters
    ----------
    a : array_like, shape (n, d) or (n,)
        Reproduction, ``n >= 2``.
    b : array_like, shape (m, d) or (m,)
        Reference, ``m >= 2``, same ``d``.

    Returns
    -------
    float
        Mean angle in radians, in ``[0, pi]``. Invariant to translation and uniform
        positive scaling of either curve.

    Raises
    ------
    MetricInputError
        On invalid input (see the module docstring).
    """
    a, b = _pair(a, b, 2, 2)
    ha = _headings(a)
    hb = _headings(_resample(b, a.shape[0]))
    if ha is None or hb is None:
        return 0.0 if ha is None and hb is None else float(np.pi / 2)
    dm = ha - hb
    dp = ha + hb
    ang = 2.0 * np.arctan2(
        np.sqrt(np.einsum("ij,ij->i", dm, dm)), np.sqrt(np.einsum("ij,ij->i", dp, dp))
    )
    return float(np.mean(ang))


def _wedge_norm(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise area of the parallelogram spanned by u and v, shapes (k, d) -> (k,)."""
    d = u.shape[1]
    if d == 2:
        return np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    if d == 3:
        c = np.cross(u, v)
        return np.sqrt(np.einsum("ij,ij->i", c, c))
    # sqrt of the Gram determinant via the Lagrange identity: sum_{p<q} (u_p v_q - u_q v_p)^2
    p, q = np.triu_indices(d, k=1)
    minors = u[:, p] * v[:, q] - u[:, q] * v[:, p]
    return np.sqrt(np.einsum("ij,ij->i", minors, minors))


def swept_area(a, b) -> float:
    """Swept error area between a reproduction and a reference curve (MCCB).

    ``b`` is resampled to ``n`` samples by normalised index (``b~``). Each quadrilateral
    ``(a_i, a_{i+1}, b~_{i+1}, b~_i)`` is split along ``a_i -- b~_{i+1}`` into the
    triangles ``(a_i, a_{i+1}, b~_{i+1})`` and ``(a_i, b~_{i+1}, b~_i)``, whose
    (unsigned) areas are summed over ``i = 0 .. n-2``. A triangle's area is half the
    parallelogram area ``|u ^ v|`` of its edge vectors from the first vertex:
    ``|u_x v_y - u_y v_x|`` (shoelace) for ``d == 2``, ``||u x v||`` for ``d == 3``, and
    the square root of the Gram determinant, ``sqrt(sum_{p<q} (u_p v_q - u_q v_p)^2)``,
    for ``d >= 4``.

    Parameters
    ----------
    a : array_like, shape (n, d)
        Reproduction, ``n >= 2``, ``d >= 2``.
    b : array_like, shape (m, d)
        Reference, ``m >= 2``, same ``d``.

    Returns
    -------
    float
        The area in (curve units)^2.

    Raises
    ------
    MetricInputError
        On invalid input (see the module docstring), including ``d == 1``, where
        every area would be 0.
    """
    a, b = _pair(a, b, 2, 2)
    if a.shape[1] < 2:
        raise MetricInputError(
            "a: swept area needs curves with d >= 2 coordinates per point, got d=1"
        )
    bt = _resample(b, a.shape[0])
    a0, a1, b0, b1 = a[:-1], a[1:], bt[:-1], bt[1:]
    diag = b1 - a0
    t1 = _wedge_norm(a1 - a0, diag)
    t2 = _wedge_norm(diag, b0 - a0)
    return float(0.5 * (t1.sum() + t2.sum()))


# ------------------------------------------------------------------------- smoothness


def jerk(curve, dt: float | None = None) -> float:
    """Sum of squared jerk magnitudes of a curve, by third finite differences.

    ``J = sum_{k=0}^{n-4} ||(x_{k+3} - 3 x_{k+2} + 3 x_{k+1} - x_k) / dt^3||^2``.
    A sum over samples, not a mean (divide by ``n - 3`` for the mean squared jerk).

    Parameters
    ----------
    curve : array_like, shape (n, d) or (n,)
        Curve sampled uniformly in time, ``n >= 4``.
    dt : float, optional
        Sampling interval, ``> 0``. If ``None``, the curve is taken to last 1 time unit
        in total, ``dt = 1 / (n - 1)``.

    Returns
    -------
    float
        ``J`` in (curve units)^2 / s^6. 0 for a straight line at constant speed (up to
        rounding); ``36 ||c||^2 (n - 3)`` for ``x(t) = x0 + c t^3``.

    Raises
    ------
    MetricInputError
        On invalid input (see the module docstring) or a ``dt`` that is not a finite
        positive number.
    """
    x = _as_curve(curve, "curve", 4)
    n = x.shape[0]
    if dt is None:
        step = 1.0 / (n - 1)
    else:
        if isinstance(dt, bool) or not isinstance(dt, numbers.Real):
            raise MetricInputError(f"dt: expected a positive real number or None, got {dt!r}")
        step = float(dt)
        if not (np.isfinite(step) and step > 0.0):
            raise MetricInputError(f"dt: must be finite and > 0, got {dt!r}")
    try:
        cube = step**3
    except OverflowError:  # dt beyond 5.6e102: the jerk is 0 to double precision
        cube = np.inf
    j = np.diff(x, n=3, axis=0) / cube
    return float(np.einsum("ij,ij->", j, j))
