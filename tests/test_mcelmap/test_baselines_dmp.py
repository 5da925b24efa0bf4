"""The DMP baseline (mcelmap.baselines.dmp)."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import dmp_goal_tolerance

from mcelmap import (
    Constraint,
    ConstraintError,
)
from mcelmap.baselines import (
    METHODS,
    MOVEMENT_PRIMITIVES_AVAILABLE,
)
from mcelmap.baselines.lte import LTE
from mcelmap.lasa import paper_constraints

N_NODES = 100
needs_mp = pytest.mark.skipif(
    not MOVEMENT_PRIMITIVES_AVAILABLE, reason="movement_primitives is not installed"
)


@pytest.mark.skipif("dmp" not in METHODS, reason="movement_primitives is not installed")
def test_dmp_rejects_via_points(fitted, nshape):
    with pytest.raises(ConstraintError, match="first and last nodes only"):
        fitted("dmp/default").reproduce([*paper_constraints(nshape), Constraint(50, [0.0, 0.0])])


@needs_mp
def test_dmp_partial_goal_keeps_the_demo_goal_elsewhere(fitted, nshape):
    model = fitted("dmp/default")
    path = model.reproduce([Constraint(0, [-30.0, -40.0]), Constraint(-1, [5.0], dims=(0,))])
    np.testing.assert_array_equal(path[0], [-30.0, -40.0])
    tol = dmp_goal_tolerance(nshape)
    np.testing.assert_allclose(path[-1], [5.0, model.goal_[1]], rtol=0, atol=tol)
    assert model.demo_index_ == LTE(N_NODES).fit(nshape).demo_index_
