"""The ProMP baseline (mcelmap.baselines.promp)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from synthetic import assert_holds

from mcelmap import (
    Constraint,
)
from mcelmap.baselines import (
    MOVEMENT_PRIMITIVES_AVAILABLE,
    make_method,
)
from mcelmap.lasa import paper_constraints

N_NODES = 100
needs_mp = pytest.mark.skipif(
    not MOVEMENT_PRIMITIVES_AVAILABLE, reason="movement_primitives is not installed"
)


@needs_mp
def test_promp_joint_conditioning_equals_the_library_sequential_one(fitted, nshape):
    model = fitted("promp/default")
    constraints = [*paper_constraints(nshape), Constraint(50, nshape[3][500])]
    path = model.reproduce(constraints)
    conditioned = model.promp_
    for con in constraints:
        t = (con.index % N_NODES) / (N_NODES - 1)
        conditioned = conditioned.condition_position(np.asarray(con.point), t=t, t_max=1.0)
    library = conditioned.mean_trajectory(np.linspace(0, 1, N_NODES))
    np.testing.assert_allclose(path, library, rtol=0, atol=1e-8 * np.abs(library).max())


@needs_mp
@pytest.mark.parametrize(("prior", "noise"), [(0.1, 0.0), (1.0, 0.01), (0.0, 0.05)])
def test_promp_prior_and_noise_condition_as_the_library_does(fitted, nshape, prior, noise):
    # The library's condition_position, start then goal, on a copy of its ProMP whose weight
    # covariance is ours with the prior, and observation covariance sigma^2 I.
    model = fitted("promp/default")
    model = copy.copy(model)
    model.prior, model.observation_noise = prior, noise
    constraints = paper_constraints(nshape)
    path = model.reproduce(constraints)
    library = copy.deepcopy(model.promp_)
    library.weight_cov = model.conditioning_covariance()
    sigma2 = model.noise_variance()
    assert (sigma2 > 0) == (noise > 0)
    for con in constraints:
        t = (con.index % N_NODES) / (N_NODES - 1)
        library = library.condition_position(
            np.asarray(con.point), y_cov=sigma2 * np.eye(2), t=t, t_max=1.0
        )
    expected = library.mean_trajectory(np.linspace(0, 1, N_NODES))
    np.testing.assert_allclose(path, expected, rtol=0, atol=1e-8 * np.abs(expected).max())
    gap = np.linalg.norm(path[0] - constraints[0].point)
    assert (gap > 1e-6) == (noise > 0)  # exact pins only without noise


@needs_mp
def test_promp_time_alignment_warps_onto_the_first_demonstration(nshape):
    late = [np.concatenate([np.repeat(d[:1], 200, axis=0), d]) for d in nshape[1:]]
    aligned = make_method("promp/default", params={"time_alignment": True}).fit([nshape[0], *late])
    plain = make_method("promp/default").fit([nshape[0], *late])
    reference = make_method("promp/default", params={"time_alignment": True}).fit(nshape)
    # The waits before the late starts are warped away: the mean is close to the aligned
    # demonstrations' (in mm, NShape spans about 100 mm), the unaligned one's is not.
    gap_aligned = np.abs(aligned.reproduce([]) - reference.reproduce([])).max()
    gap_plain = np.abs(plain.reproduce([]) - reference.reproduce([])).max()
    assert gap_aligned < 0.25 * gap_plain


@needs_mp
def test_promp_pins_hold_with_a_degenerate_covariance():
    # One demonstration: the library's learnt weight covariance is far from symmetric.
    rng = np.random.default_rng(0)
    walk = np.cumsum(rng.normal(size=(200, 2)), axis=0)
    model = make_method("promp/default", n_nodes=20).fit([walk])
    constraints = [
        Constraint(0, [0.0, 0.0]),
        Constraint(-1, [1.0, 1.0]),
        Constraint(9, [3.0], dims=(1,)),
    ]
    assert_holds(model.reproduce(constraints), constraints)
