"""MCCB's preprocessing (mcelmap.baselines.alignment): DTW and MATLAB's smooth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from mcelmap.baselines.alignment import (
    accumulated_cost,
    align_to_reference,
    dtw_path,
    moving_average,
)


def test_dtw_accumulated_cost_matches_the_textbook_recursion():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(23, 2)), rng.normal(size=(31, 2))
    cost = cdist(a, b)
    acc = np.full((24, 32), np.inf)
    acc[0, 0] = 0.0
    for i in range(23):
        for j in range(31):
            acc[i + 1, j + 1] = cost[i, j] + min(acc[i, j], acc[i, j + 1], acc[i + 1, j])
    np.testing.assert_allclose(accumulated_cost(a, b), acc[1:, 1:], rtol=1e-12)
    p, q = dtw_path(a, b)
    assert (p[0], q[0], p[-1], q[-1]) == (0, 0, 22, 30)
    assert np.all(np.diff(p) >= 0) and np.all(np.diff(q) >= 0)
    assert cost[p, q].sum() == pytest.approx(acc[-1, -1], rel=1e-12)


def test_dtw_alignment_undoes_a_time_warp():
    s = np.linspace(0, 1, 400)
    curve = np.stack([np.cos(4 * s), np.sin(6 * s)], axis=1)
    warped = s**1.7  # the same path, traversed slowly first
    query = np.stack([np.cos(4 * warped), np.sin(6 * warped)], axis=1)
    aligned = align_to_reference(curve, query)
    assert aligned.shape == curve.shape
    assert np.abs(aligned - curve).max() < 0.05 < np.abs(query - curve).max()


def test_moving_average_is_matlab_smooth():
    y = np.arange(8.0) ** 2
    expected = [0, 5 / 3, 6, 11, 18, 27, (25 + 36 + 49) / 3, 49]
    np.testing.assert_allclose(moving_average(y[:, None], 5)[:, 0], expected, rtol=1e-14)
