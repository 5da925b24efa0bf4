"""Tests for mcelmap.metrics."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from mcelmap import metrics
from mcelmap.metrics import (
    MetricInputError,
    angular_similarity,
    dtw,
    frechet,
    jerk,
    resample,
    sse,
    swept_area,
)

PAIR_METRICS = [frechet, dtw, sse, angular_similarity, swept_area]


# ------------------------------------------------------------------ brute-force references


def _dist(p, q) -> float:
    return math.sqrt(sum((float(x) - float(y)) ** 2 for x, y in zip(p, q, strict=True)))


def frechet_reference(a, b) -> float:
    """Eiter & Mannila's recursive definition, memoised, pure Python."""

    @functools.cache
    def c(i: int, j: int) -> float:
        d = _dist(a[i], b[j])
        if i == 0 and j == 0:
            return d
        if i == 0:
            return max(c(0, j - 1), d)
        if j == 0:
            return max(c(i - 1, 0), d)
        return max(min(c(i - 1, j), c(i - 1, j - 1), c(i, j - 1)), d)

    return c(len(a) - 1, len(b) - 1)


def dtw_reference(a, b) -> float:
    """Classic DTW, pure-Python double loop."""
    n, m = len(a), len(b)
    inf = float("inf")
    cost = [[inf] * (m + 1) for _ in range(n + 1)]
    cost[0][0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            cost[i][j] = _dist(a[i - 1], b[j - 1]) + min(
                cost[i - 1][j], cost[i][j - 1], cost[i - 1][j - 1]
            )
    return cost[n][m]


# ------------------------------------------------------------------------- strategies

coord = st.floats(min_value=-100, max_value=100, allow_nan=False, allow_infinity=False)


@st.composite
def curve_pairs(draw, min_len=1, max_len=8, min_d=1, max_d=3):
    d = draw(st.integers(min_d, max_d))
    n = draw(st.integers(min_len, max_len))
    m = draw(st.integers(min_len, max_len))
    a = draw(hnp.arrays(np.float64, (n, d), elements=coord))
    b = draw(hnp.arrays(np.float64, (m, d), elements=coord))
    return a, b


@st.composite
def curves(draw, min_len=1, max_len=12, min_d=1, max_d=3):
    d = draw(st.integers(min_d, max_d))
    n = draw(st.integers(min_len, max_len))
    return draw(hnp.arrays(np.float64, (n, d), elements=coord))


def _random_curves(seed=0, n=40, m=55, d=3):
    """Two noisy samplings (n and m points) of the same smooth d-dimensional curve."""
    rng = np.random.default_rng(seed)
    freq = np.arange(1, d + 1)

    def sample(k):
        t = np.linspace(0.0, 1.0, k)[:, None]
        return np.sin(freq * t + freq) + 0.05 * rng.normal(size=(k, d))

    return sample(n), sample(m)


# -------------------------------------------------------------------------- identity


@pytest.mark.parametrize("metric", PAIR_METRICS)
@pytest.mark.parametrize("d", [2, 3, 5])
def test_identical_curves_give_zero(metric, d):
    a, _ = _random_curves(d=d)
    assert metric(a, a.copy()) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("metric", [frechet, dtw, sse, angular_similarity])
def test_identical_1d_curves_give_zero(metric):
    a = np.array([0.0, 1.0, 3.0, 2.0, 5.0])
    assert metric(a, a) == pytest.approx(0.0, abs=1e-12)


@given(curves(min_len=2, max_d=4))
@settings(max_examples=60, deadline=None)
def test_identical_curves_zero_property(a):
    assert frechet(a, a) == 0.0
    assert dtw(a, a) == 0.0
    assert sse(a, a) == 0.0
    assert angular_similarity(a, a) == pytest.approx(0.0, abs=1e-7)
    if a.shape[1] >= 2:
        assert swept_area(a, a) == 0.0


def test_jerk_of_constant_curve_is_zero():
    assert jerk(np.ones((10, 3))) == 0.0


# ---------------------------------------------------------------------------- Fréchet


def test_frechet_parallel_segments_offset_by_one():
    x = np.linspace(0.0, 3.0, 7)
    a = np.column_stack([x, np.zeros_like(x)])
    b = a + np.array([0.0, 1.0])
    assert frechet(a, b) == pytest.approx(1.0)


def test_frechet_and_dtw_hand_computed_1d():
    a = [0.0, 1.0, 2.0, 3.0]
    b = [0.0, 3.0]
    # best coupling (0,0) (1,0) (2,1) (3,1): distances 0, 1, 1, 0
    assert frechet(a, b) == pytest.approx(1.0)
    assert dtw(a, b) == pytest.approx(2.0)
    assert frechet([0.0, 2.0], [1.0]) == pytest.approx(1.0)
    assert dtw([0.0, 2.0], [1.0]) == pytest.approx(2.0)


def test_frechet_single_points():
    assert frechet([[0.0, 0.0]], [[3.0, 4.0]]) == pytest.approx(5.0)
    assert dtw([[0.0, 0.0]], [[3.0, 4.0]]) == pytest.approx(5.0)


@given(curve_pairs())
@settings(max_examples=150, deadline=None)
def test_frechet_matches_recursive_reference(pair):
    a, b = pair
    assert frechet(a, b) == pytest.approx(frechet_reference(a, b), rel=1e-12, abs=1e-12)


@given(curve_pairs())
@settings(max_examples=100, deadline=None)
def test_frechet_and_dtw_symmetric(pair):
    a, b = pair
    assert frechet(a, b) == frechet(b, a)
    assert dtw(a, b) == pytest.approx(dtw(b, a), rel=1e-12, abs=1e-12)


@given(curve_pairs(), st.floats(min_value=0.01, max_value=100.0))
@settings(max_examples=60, deadline=None)
def test_frechet_and_dtw_scale_linearly(pair, s):
    a, b = pair
    assert frechet(s * a, s * b) == pytest.approx(s * frechet(a, b), rel=1e-9, abs=1e-9)
    assert dtw(s * a, s * b) == pytest.approx(s * dtw(a, b), rel=1e-9, abs=1e-9)
    assert frechet(-s * a, -s * b) == pytest.approx(s * frechet(a, b), rel=1e-9, abs=1e-9)


def test_frechet_lower_bounded_by_endpoints_and_bounded_by_dtw():
    a, b = _random_curves(seed=3)
    f = frechet(a, b)
    assert f >= np.linalg.norm(a[0] - b[0]) - 1e-12
    assert f >= np.linalg.norm(a[-1] - b[-1]) - 1e-12
    assert f <= dtw(a, b)


# -------------------------------------------------------------------------------- DTW


def test_dtw_known_1d_sequences():
    a = [1.0, 2.0, 3.0, 4.0, 2.0]
    b = [1.0, 1.0, 2.0, 4.0, 3.0, 2.0]
    assert dtw(a, b) == pytest.approx(dtw_reference(np.reshape(a, (-1, 1)), np.reshape(b, (-1, 1))))
    # a time-warped copy has zero DTW distance
    assert dtw([0.0, 1.0, 2.0], [0.0, 0.0, 1.0, 1.0, 1.0, 2.0]) == 0.0
    assert dtw([0.0, 0.0, 0.0], [1.0, 1.0]) == pytest.approx(3.0)


@given(curve_pairs())
@settings(max_examples=150, deadline=None)
def test_dtw_matches_brute_force_reference(pair):
    a, b = pair
    assert dtw(a, b) == pytest.approx(dtw_reference(a, b), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (9, 1), (2, 30), (30, 2), (17, 17), (40, 23)])
def test_on_the_fly_distances_match_dense(monkeypatch, shape):
    rng = np.random.default_rng(sum(shape))
    a = rng.normal(size=(shape[0], 3))
    b = rng.normal(size=(shape[1], 3))
    dense = (frechet(a, b), dtw(a, b))
    monkeypatch.setattr(metrics, "_DENSE_MAX_CELLS", 0)
    lazy = (frechet(a, b), dtw(a, b))
    assert lazy[0] == pytest.approx(dense[0], rel=1e-12)
    assert lazy[1] == pytest.approx(dense[1], rel=1e-12)
    assert lazy[0] == pytest.approx(frechet_reference(a, b), rel=1e-12)
    assert lazy[1] == pytest.approx(dtw_reference(a, b), rel=1e-12)


# -------------------------------------------------------------------------------- SSE


def test_sse_hand_computed_with_resampling():
    a = [[0.0], [1.0], [2.0]]
    assert sse(a, [[0.0], [2.0]]) == pytest.approx(0.0)
    assert sse(a, [[1.0], [3.0]]) == pytest.approx(3.0)
    a2 = np.array([[0.0, 0.0], [1.0, 1.0]])
    assert sse(a2, a2 + [3.0, 4.0]) == pytest.approx(50.0)


@given(curve_pairs(), st.floats(min_value=0.01, max_value=100.0))
@settings(max_examples=60, deadline=None)
def test_sse_scales_quadratically(pair, s):
    a, b = pair
    assert sse(s * a, s * b) == pytest.approx(s**2 * sse(a, b), rel=1e-9, abs=1e-9)


# ------------------------------------------------------------------- angular similarity


def test_angular_similarity_hand_computed():
    a = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
    assert angular_similarity(a, [[0.0, 0.0], [0.0, 1.0], [0.0, 2.0]]) == pytest.approx(np.pi / 2)
    assert angular_similarity(a, [[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]]) == pytest.approx(np.pi / 4)
    assert angular_similarity(a, a[::-1]) == pytest.approx(np.pi)
    # b is resampled to len(a) by normalised index
    assert angular_similarity(a, [[5.0, 5.0], [9.0, 5.0]]) == pytest.approx(0.0, abs=1e-12)


def test_angular_similarity_zero_length_segments_no_nan():
    line = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])
    pause = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [3.0, 3.0]])  # heading held
    lead = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0], [3.0, 3.0]])  # first heading used
    for c in (pause, lead):
        val = angular_similarity(c, line)
        assert np.isfinite(val)
        assert val == pytest.approx(0.0, abs=1e-12)
        assert angular_similarity(line, c) == pytest.approx(0.0, abs=1e-12)
    still = np.zeros((4, 2))
    assert angular_similarity(still, still) == 0.0
    assert angular_similarity(still, line) == pytest.approx(np.pi / 2)
    assert angular_similarity(line, still) == pytest.approx(np.pi / 2)


@given(
    curve_pairs(min_len=2, max_len=10),
    hnp.arrays(np.float64, 3, elements=coord),
    hnp.arrays(np.float64, 3, elements=coord),
    st.floats(min_value=0.1, max_value=10.0),
    st.floats(min_value=0.1, max_value=10.0),
)
@settings(max_examples=80, deadline=None)
def test_angular_similarity_translation_and_scale_invariant(pair, ta, tb, sa, sb):
    a, b = pair
    d = a.shape[1]
    # keep the curves away from near-degenerate segments, whose directions are ill-posed
    rng = np.random.default_rng(0)
    a = a + rng.normal(scale=10.0, size=a.shape).cumsum(axis=0)
    b = b + rng.normal(scale=10.0, size=b.shape).cumsum(axis=0)
    ref = angular_similarity(a, b)
    assert 0.0 <= ref <= np.pi
    assert angular_similarity(a + ta[:d], b + tb[:d]) == pytest.approx(ref, abs=1e-6)
    assert angular_similarity(sa * a, sb * b) == pytest.approx(ref, abs=1e-6)
    assert angular_similarity(sa * a, sa * b) == pytest.approx(ref, abs=1e-6)


def test_angular_similarity_range_and_rotation_invariance():
    a, b = _random_curves(seed=5)
    q, _ = np.linalg.qr(np.random.default_rng(5).normal(size=(3, 3)))
    val = angular_similarity(a, b)
    assert 0.0 < val < np.pi
    assert angular_similarity(a @ q.T, b @ q.T) == pytest.approx(val, abs=1e-9)


# ------------------------------------------------------------------------------- jerk


def test_jerk_straight_line_constant_speed_is_zero():
    t = np.linspace(0.0, 1.0, 50)[:, None]
    line = np.array([1.0, -2.0, 0.5]) + t * np.array([3.0, 1.0, -4.0])
    assert jerk(line) == pytest.approx(0.0, abs=1e-8)
    assert jerk(line, dt=0.1) == pytest.approx(0.0, abs=1e-8)


@pytest.mark.parametrize("n", [4, 10, 101])
def test_jerk_of_cubic_known_constant(n):
    t = np.linspace(0.0, 1.0, n)
    c = np.array([1.0, 2.0])
    x = np.outer(t**3, c) + np.outer(t, [5.0, -1.0]) + [2.0, 3.0]
    # third derivative 6c is constant: sum over n - 3 samples of ||6c||^2
    expected = 36.0 * float(c @ c) * (n - 3)
    assert jerk(x) == pytest.approx(expected, rel=1e-6)
    # the same cubic sampled at t_k = k dt with an explicit dt
    dt = 0.05
    tk = np.arange(n) * dt
    assert jerk(2.0 * tk**3, dt=dt) == pytest.approx(36.0 * 4.0 * (n - 3), rel=1e-6)


@given(curves(min_len=4), hnp.arrays(np.float64, 3, elements=coord))
@settings(max_examples=60, deadline=None)
def test_jerk_translation_invariant(x, shift):
    ref = jerk(x)
    scale = max(1.0, float(np.abs(x).max()), float(np.abs(shift).max())) ** 2
    tol = 1e-9 * scale * (x.shape[0] - 1) ** 6 * x.shape[0]
    assert jerk(x + shift[: x.shape[1]]) == pytest.approx(ref, rel=1e-6, abs=tol)


def test_jerk_scales_quadratically_and_1d_input():
    t = np.linspace(0.0, 1.0, 30)
    x = np.sin(5 * t)
    assert jerk(3.0 * x) == pytest.approx(9.0 * jerk(x), rel=1e-9)
    assert jerk(x) == jerk(x[:, None])


# ------------------------------------------------------------------------- swept area


@pytest.mark.parametrize("length", [1.0, 2.5, 7.0])
@pytest.mark.parametrize(("n", "m"), [(2, 2), (11, 11), (5, 17), (30, 3)])
def test_swept_area_parallel_unit_spaced_segments(length, n, m):
    a = np.column_stack([np.linspace(0.0, length, n), np.zeros(n)])
    b = np.column_stack([np.linspace(0.0, length, m), np.ones(m)])
    assert swept_area(a, b) == pytest.approx(length)
    assert swept_area(b, a) == pytest.approx(length)


def test_swept_area_parallel_segments_3d_and_4d():
    x = np.linspace(0.0, 4.0, 9)
    a3 = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    b3 = a3 + [0.0, 0.0, 1.0]
    assert swept_area(a3, b3) == pytest.approx(4.0)
    a4 = np.column_stack([a3, np.zeros_like(x)])
    b4 = a4 + [0.0, 0.0, 0.0, 1.0]
    assert swept_area(a4, b4) == pytest.approx(4.0)


def test_swept_area_hand_triangle():
    a = [[0.0, 0.0], [1.0, 0.0]]
    b = [[0.0, 0.0], [0.0, 1.0]]
    assert swept_area(a, b) == pytest.approx(0.5)


def test_swept_area_general_dimension_matches_2d_and_3d():
    a, b = _random_curves(seed=7, d=3)
    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    pad = np.zeros((1, 2))
    a5 = np.hstack([a, np.repeat(pad, len(a), axis=0)]) @ q.T
    b5 = np.hstack([b, np.repeat(pad, len(b), axis=0)]) @ q.T
    assert swept_area(a5, b5) == pytest.approx(swept_area(a, b), rel=1e-9)
    a2, b2 = a[:, :2], b[:, :2]
    a3 = np.column_stack([a2, np.zeros(len(a2))])
    b3 = np.column_stack([b2, np.zeros(len(b2))])
    assert swept_area(a3, b3) == pytest.approx(swept_area(a2, b2), rel=1e-12)


@given(curve_pairs(min_len=2, min_d=2), st.floats(min_value=0.01, max_value=100.0))
@settings(max_examples=60, deadline=None)
def test_swept_area_scales_quadratically(pair, s):
    a, b = pair
    # Cancellation in the shoelace sums leaves round-off of order eps * extent^2 * s^2.
    extent = 1.0 + float(np.ptp(np.vstack([a, b])))
    round_off = 1e-9 * s**2 * extent**2
    assert swept_area(s * a, s * b) == pytest.approx(
        s**2 * swept_area(a, b), rel=1e-9, abs=round_off
    )


# --------------------------------------------------------------------------- resample


def test_resample_basic():
    c = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 2.0]])
    np.testing.assert_array_equal(resample(c, 3), c)
    r = resample(c, 5)
    np.testing.assert_allclose(r, [[0, 0], [0.5, 1], [1, 2], [2, 2], [3, 2]])
    np.testing.assert_array_equal(resample(c, 2), c[[0, -1]])
    np.testing.assert_array_equal(resample(c, 1), c[:1])
    np.testing.assert_array_equal(resample([[4.0, 5.0]], 3), [[4.0, 5.0]] * 3)
    assert resample([1.0, 2.0], 3).shape == (3, 1)
    assert resample(c, np.int64(4)).shape == (4, 2)


@given(curves(min_len=2), st.integers(2, 40))
@settings(max_examples=60, deadline=None)
def test_resample_keeps_endpoints(c, n):
    r = resample(c, n)
    assert r.shape == (n, c.shape[1])
    np.testing.assert_array_equal(r[0], c[0])
    np.testing.assert_array_equal(r[-1], c[-1])


def test_resample_of_line_is_exact():
    t = np.linspace(0.0, 1.0, 7)[:, None]
    line = t * [2.0, -1.0]
    np.testing.assert_allclose(resample(line, 23), np.linspace(0.0, 1.0, 23)[:, None] * [2.0, -1.0])


@pytest.mark.parametrize("bad_n", [0, -3, 2.5, "4", True, None])
def test_resample_bad_n(bad_n):
    with pytest.raises(MetricInputError, match="^n: "):
        resample([[0.0], [1.0]], bad_n)


# ------------------------------------------------------------------------ input errors


def test_error_is_value_error():
    assert issubclass(MetricInputError, ValueError)


@pytest.mark.parametrize("metric", PAIR_METRICS)
def test_non_finite_input_rejected(metric):
    good = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]])
    for bad_value in (np.nan, np.inf, -np.inf):
        bad = good.copy()
        bad[1, 0] = bad_value
        with pytest.raises(MetricInputError, match=r"^a: .*non-finite.*row 1"):
            metric(bad, good)
        with pytest.raises(MetricInputError, match=r"^b: .*non-finite"):
            metric(good, bad)


@pytest.mark.parametrize("metric", PAIR_METRICS)
def test_bad_shapes_rejected(metric):
    good = np.zeros((4, 2))
    with pytest.raises(MetricInputError, match=r"^a: .*shape"):
        metric(np.zeros((4, 2, 1)), good)
    with pytest.raises(MetricInputError, match=r"^b: .*shape"):
        metric(good, np.float64(3.0))
    with pytest.raises(MetricInputError, match=r"^b: dimension mismatch.*d=2.*d=3"):
        metric(good, np.zeros((4, 3)))
    with pytest.raises(MetricInputError, match=r"^a: .*zero coordinates"):
        metric(np.zeros((4, 0)), good)
    with pytest.raises(MetricInputError, match=r"^b: too short"):
        metric(good, np.zeros((0, 2)))


@pytest.mark.parametrize("metric", [angular_similarity, swept_area])
def test_single_point_rejected_where_segments_needed(metric):
    with pytest.raises(MetricInputError, match=r"^a: too short.*at least 2"):
        metric(np.zeros((1, 2)), np.zeros((3, 2)))
    with pytest.raises(MetricInputError, match=r"^b: too short.*at least 2"):
        metric(np.zeros((3, 2)), np.zeros((1, 2)))


def test_non_numeric_input_rejected():
    with pytest.raises(MetricInputError, match=r"^a: "):
        frechet([["x", "y"]], [[0.0, 1.0]])
    with pytest.raises(MetricInputError, match=r"^b: "):
        dtw([[0.0, 1.0]], [[0.0, 1.0], [2.0]])  # ragged
    with pytest.raises(MetricInputError, match=r"^a: .*dtype"):
        sse(np.array([[1j, 2.0]]), [[0.0, 1.0]])
    with pytest.raises(MetricInputError, match=r"^a: .*dtype"):
        sse(np.array([[True, False]]), [[0.0, 1.0]])


def test_swept_area_rejects_1d():
    with pytest.raises(MetricInputError, match=r"d >= 2"):
        swept_area([0.0, 1.0, 2.0], [1.0, 2.0, 3.0])


def test_jerk_input_errors():
    with pytest.raises(MetricInputError, match=r"^curve: too short.*at least 4"):
        jerk(np.zeros((3, 2)))
    with pytest.raises(MetricInputError, match=r"^curve: .*non-finite"):
        jerk([0.0, 1.0, np.nan, 3.0])
    for bad_dt in (0.0, -1.0, np.inf, np.nan):
        with pytest.raises(MetricInputError, match=r"^dt: "):
            jerk(np.zeros((5, 2)), dt=bad_dt)
    for bad_dt in ("0.1", True, [0.1]):
        with pytest.raises(MetricInputError, match=r"^dt: "):
            jerk(np.zeros((5, 2)), dt=bad_dt)


def test_accepts_lists_ints_and_non_contiguous_arrays():
    a = np.arange(20, dtype=np.int64).reshape(10, 2)
    b = np.asfortranarray(a[::-1] * 1.5)
    expected = frechet(a.astype(float), np.ascontiguousarray(b))
    assert frechet(a.tolist(), b) == pytest.approx(expected)
    assert dtw(a[::2], b[::3]) == pytest.approx(dtw_reference(a[::2], b[::3]))
    x = np.linspace(0.0, 1.0, 8)
    y = x**2
    assert frechet(x, y) == frechet(x[:, None], y[:, None])
    assert dtw(x, y) == dtw(x[:, None], y[:, None])
