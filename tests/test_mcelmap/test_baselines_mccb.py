"""MCCB (mcelmap.baselines.mccb): its configuration, operators, cost balance and QP."""

from __future__ import annotations

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp
from synthetic import random_demos

from mcelmap import (
    ConfigurationError,
    Constraint,
    SingularSystemError,
)
from mcelmap.baselines.mccb import MCCB, _meta_objective, mccb_operators
from mcelmap.lasa import paper_constraints

N_NODES = 100


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_nodes": 2},
        {"n_nodes": 10.5},
        {"n_components": 0},
        {"smoothing_span": 0},
        {"weights": "fast"},
        {"weights": (1.0, -1.0, 1.0)},
        {"weights": (0.0, 0.0, 0.0)},
        {"reg_covar": 0.0},
        {"seed": -1},
        {"time_alignment": "yes"},
    ],
)
def test_mccb_bad_configuration(kwargs, nshape):
    with pytest.raises(ConfigurationError, match=next(iter(kwargs))):
        MCCB(**kwargs).fit(nshape)


def test_mccb_weights_on_the_simplex_and_scales_normalised(fitted):
    model = fitted("mccb/default")
    assert model.weights_.shape == (3,) and (model.weights_ >= 0).all()
    assert model.weights_.sum() == pytest.approx(1.0, abs=1e-12)
    assert model.scales_.sum() == pytest.approx(1.0, abs=1e-12) and (model.scales_ > 0).all()
    # SLSQP starts at the uniform weights and must not end worse than it started.
    uniform = _meta_objective(model._balance, model.demos_, np.full(3, 1 / 3))
    assert model.objective_ <= uniform * (1 + 1e-9)
    assert model.meta_result_ is not None and model.n_iter_ >= 1


def test_mccb_fitted_shapes(fitted, nshape):
    model = fitted("mccb/default")
    assert model.demos_.shape == (7, N_NODES, 2)
    for rows, mean, cov, factor in zip(
        (N_NODES, N_NODES - 1, N_NODES - 2),
        model.means_,
        model.covariances_,
        model.factors_,
        strict=True,
    ):
        assert mean.shape == (rows, 2) and cov.shape == factor.shape == (rows, 2, 2)
        # R^T R = inv(Sigma), R upper triangular.
        np.testing.assert_allclose(
            np.einsum("tki,tkj->tij", factor, factor) @ cov,
            np.broadcast_to(np.eye(2), cov.shape),
            atol=1e-8,
        )
        assert np.allclose(np.tril(factor, -1), 0.0)


def test_mccb_operators_follow_the_authors_code():
    position, gradient, laplacian = (op.toarray() for op in mccb_operators(5))
    assert np.array_equal(position, np.eye(5))
    assert np.array_equal(gradient[1], [0, -1, 1, 0, 0]) and gradient.shape == (4, 5)
    assert np.array_equal(laplacian[0], [-0.5, 1, -0.5, 0, 0]) and laplacian.shape == (3, 5)


def test_mccb_quadratic_form_is_the_weighted_cost(fitted):
    model = fitted("mccb/default")
    path = model.demos_[2] + np.random.default_rng(0).normal(0, 0.5, model.demos_[2].shape)
    hessian, gradient, constant = model.quadratic_form()
    x = path.reshape(-1)
    expected = float(model.weights_ / model.scales_ @ model.costs(path))
    assert x @ hessian @ x - 2 * gradient @ x + constant == pytest.approx(expected, rel=1e-9)


def test_mccb_qp_matches_an_independent_clarabel_solve(fitted, nshape):
    model = fitted("mccb/default")
    constraints = [
        *paper_constraints(nshape),
        Constraint(40, nshape[5][400]),
        Constraint(70, [nshape[6][700, 1]], dims=(1,)),
    ]
    path = model.reproduce(constraints)

    hessian, gradient, _ = model.quadratic_form()
    n = hessian.shape[0]
    rows, values = [], []
    for con in constraints:
        dims = range(2) if con.dims is None else con.dims
        for k, dim in enumerate(dims):
            rows.append((con.index % N_NODES) * 2 + dim)
            values.append(np.atleast_1d(con.point)[k])
    a = sp.csc_matrix((np.ones(len(rows)), (np.arange(len(rows)), rows)), shape=(len(rows), n))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    solution = clarabel.DefaultSolver(
        sp.triu(sp.csc_matrix(2.0 * hessian), format="csc"),
        -2.0 * gradient,
        a,
        np.array(values),
        [clarabel.ZeroConeT(len(rows))],
        settings,
    ).solve()
    assert str(solution.status) == "Solved"
    reference = np.asarray(solution.x)
    ours = path.reshape(-1)
    assert np.linalg.norm(ours - reference) <= 1e-6 * np.linalg.norm(reference)

    def objective(x):
        return x @ hessian @ x - 2 * gradient @ x

    assert objective(ours) <= objective(reference) + 1e-9 * abs(objective(reference))


def test_mccb_fixed_weights_skip_the_meta_optimisation(nshape):
    model = MCCB(n_nodes=50, weights=(2.0, 1.0, 1.0)).fit(nshape)
    np.testing.assert_array_equal(model.weights_, [0.5, 0.25, 0.25])
    assert model.meta_result_ is None and model.n_iter_ == 0


def test_mccb_laplacian_only_needs_pins():
    rng = np.random.default_rng(3)
    model = MCCB(n_nodes=30, weights=(0.0, 0.0, 1.0)).fit(random_demos(rng, 3, 80, 2))
    path = model.reproduce([Constraint(0, [0.0, 0.0]), Constraint(-1, [1.0, 1.0])])
    assert np.isfinite(path).all()
    with pytest.raises(SingularSystemError, match="no unique solution"):
        model.reproduce([])


def test_mccb_too_few_points_for_the_mixture(nshape):
    with pytest.raises(ConfigurationError, match="n_components=5"):
        MCCB(n_nodes=3).fit(nshape[:1])
