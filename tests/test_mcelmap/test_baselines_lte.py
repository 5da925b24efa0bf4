"""LTE (mcelmap.baselines.lte): Laplacian editing of the demonstration nearest the mean."""

from __future__ import annotations

import numpy as np
import pytest

from mcelmap import (
    ConfigurationError,
    Constraint,
)
from mcelmap.baselines.lte import LTE
from mcelmap.demonstrations import resample
from mcelmap.lasa import paper_constraints
from mcelmap.operators import laplacian_matrix

N_NODES = 100
TOL = 1e-9


def test_lte_bad_configuration(nshape):
    with pytest.raises(ConfigurationError, match="n_nodes"):
        LTE(n_nodes=2).fit(nshape)


def test_lte_single_pin_reproduces_the_demo_up_to_translation(fitted, nshape):
    model = fitted("lte/default")
    point = np.array([3.0, -7.0])
    path = model.reproduce([Constraint(10, point)])
    offset = path - model.demo_
    expected = np.broadcast_to(point - model.demo_[10], offset.shape)
    np.testing.assert_allclose(offset, expected, rtol=0, atol=TOL)
    np.testing.assert_array_equal(path[10], point)
    np.testing.assert_array_equal(model.reproduce([]), model.demo_)


def test_lte_chooses_the_demo_nearest_the_mean():
    t = np.linspace(0, 1, 50)[:, None]
    base = np.hstack([t, np.sin(3 * t)])
    demos = [base + 0.3, base - 0.1, base - 0.2, base + 0.05]  # mean = base + 0.0125
    model = LTE(n_nodes=50).fit(demos)
    assert model.demo_index_ == 3
    np.testing.assert_array_equal(model.demo_, resample(demos[3], 50))


def test_lte_keeps_the_laplacian_where_it_can(fitted, nshape):
    model = fitted("lte/default")
    path = model.reproduce(paper_constraints(nshape))
    lap = laplacian_matrix(N_NODES)
    # The optimality condition on the free nodes: (L^T (L y - L D))_free = 0.
    residual = lap.T @ (lap @ path - model.laplacian_)
    np.testing.assert_allclose(residual[1:-1], 0.0, atol=1e-9)
