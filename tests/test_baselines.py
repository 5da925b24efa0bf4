"""The baselines behind the PathMethod interface: MCCB, LTE, DMP / ProMP, and MC-Elmap."""

from __future__ import annotations

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial.distance import cdist
from synthetic import random_demos

from mcelmap import (
    BallConstraint,
    BoxConstraint,
    ConfigurationError,
    Constraint,
    ConstraintError,
    DemonstrationError,
    MCElmap,
    NotFittedError,
    SingularSystemError,
    WorkspaceBounds,
)
from mcelmap.baselines import (
    METHODS,
    MOVEMENT_PRIMITIVES_AVAILABLE,
    PathMethod,
    make_method,
)
from mcelmap.baselines.alignment import (
    accumulated_cost,
    align_to_reference,
    dtw_path,
    moving_average,
)
from mcelmap.baselines.gmm import fit_gmm, gmr
from mcelmap.baselines.lte import LTE
from mcelmap.baselines.mccb import MCCB, _meta_objective, mccb_operators
from mcelmap.demonstrations import resample
from mcelmap.lasa import paper_constraints
from mcelmap.operators import laplacian_matrix

# These fits run the default 10 EM iterations, which stop before the clustering settles
# (as the experiments' fits do): the ConvergenceWarning that says so is expected here.
pytestmark = pytest.mark.filterwarnings("ignore::mcelmap.ConvergenceWarning")

N_NODES = 100
TOL = 1e-9
ELMAP_METHODS = ("mc-elmap", "mc-elmap/paper-alpha", "authors", "beta-only", "uniform", "cartesian")
BASELINES = tuple(m for m in METHODS if m not in ELMAP_METHODS)
# Methods that take pins of any node (via-points) and of some dimensions only.
VIA_METHODS = tuple(m for m in METHODS if m != "dmp")
needs_mp = pytest.mark.skipif(
    not MOVEMENT_PRIMITIVES_AVAILABLE, reason="movement_primitives is not installed"
)


@pytest.fixture(scope="module")
def nshape(lasa):
    return lasa("NShape")


@pytest.fixture(scope="module")
def fitted(nshape):
    """fitted(name): the method fitted to NShape (cached; reproduce does not modify it)."""
    cache: dict[str, PathMethod] = {}

    def get(name: str) -> PathMethod:
        if name not in cache:
            cache[name] = make_method(name, n_nodes=N_NODES).fit(nshape)
        return cache[name]

    return get


def assert_holds(path: np.ndarray, constraints, tol: float = TOL) -> None:
    for con in constraints:
        dims = slice(None) if con.dims is None else list(con.dims)
        np.testing.assert_allclose(path[con.index, dims], con.point, rtol=0, atol=tol)


def dmp_goal_tolerance(demos, relative: float = 1e-3) -> float:
    """The DMP approaches its goal without reaching it: a fraction of the demonstrations' size
    (at most 6e-4 on the 25 LASA shapes; about 2e-2 on the noisy random demonstrations)."""
    points = np.concatenate(demos)
    return relative * float(np.ptp(points, axis=0).max())


# ---------------------------------------------------------------------- the registry
def test_methods_are_listed_in_order():
    assert METHODS[:8] == (*ELMAP_METHODS, "mccb", "lte")
    assert METHODS[8:] == (("dmp", "promp") if MOVEMENT_PRIMITIVES_AVAILABLE else ())


@pytest.mark.parametrize("name", METHODS)
def test_make_method_gives_an_unfitted_path_method(name):
    model = make_method(name, n_nodes=40)
    assert isinstance(model, PathMethod)
    assert model.n_nodes == 40


def test_elmap_names_map_to_the_library_weightings():
    expected = {
        "mc-elmap": ("validated", "per-node"),
        "mc-elmap/paper-alpha": ("auto", "as-printed"),
        "authors": ("authors", "per-node"),
        "beta-only": ("beta-only", "as-printed"),
        "uniform": ("uniform", "as-printed"),
        "cartesian": ("cartesian", "per-node"),
    }
    for name, (weighting, scale) in expected.items():
        model = make_method(name)
        assert type(model) is MCElmap and model.weighting == weighting
        assert model.coordinate_scale == scale


@pytest.mark.parametrize("name", ["nope", "MCCB", "", None, 3])
def test_unknown_method_names_the_valid_ones(name):
    with pytest.raises(
        ConfigurationError, match="valid methods: mc-elmap, mc-elmap/paper-alpha"
    ) as info:
        make_method(name)
    assert all(m in str(info.value) for m in METHODS)


# ---------------------------------------------------------------------- every method on LASA
@pytest.mark.parametrize("name", METHODS)
def test_lasa_reproduction_holds_the_paper_constraints(name, fitted, nshape):
    constraints = paper_constraints(nshape)
    path = fitted(name).reproduce(constraints)
    assert path.shape == (N_NODES, 2) and path.dtype == np.float64
    assert np.isfinite(path).all()
    if name == "dmp":
        assert_holds(path, constraints[:1])
        assert_holds(path, constraints[1:], tol=dmp_goal_tolerance(nshape))
    else:
        assert_holds(path, constraints)


@pytest.mark.parametrize("name", VIA_METHODS)
def test_lasa_via_point_and_partial_pins_hold(name, fitted, nshape):
    constraints = [
        *paper_constraints(nshape),
        Constraint(50, nshape[3][480] + 1.0),
        Constraint(20, [nshape[1][200, 0] - 2.0], dims=(0,)),
        Constraint(-10, [nshape[2][900, 1]], dims=(1,)),
    ]
    path = fitted(name).reproduce(constraints)
    assert path.shape == (N_NODES, 2) and np.isfinite(path).all()
    assert_holds(path, constraints)


@pytest.mark.parametrize("name", METHODS)
def test_refit_is_bitwise_deterministic(name, fitted, nshape):
    constraints = paper_constraints(nshape)
    again = make_method(name, n_nodes=N_NODES).fit(nshape).reproduce(constraints)
    assert np.array_equal(again, fitted(name).reproduce(constraints))
    # Reproducing does not change the fitted model.
    assert np.array_equal(again, fitted(name).reproduce(constraints))


@pytest.mark.parametrize("name", METHODS)
def test_three_dimensional_random_problem(name):
    rng = np.random.default_rng(7)
    demos = random_demos(rng, n_demos=4, length=150, dims=3)
    start, goal = demos[0][0] + 0.1, demos[1][-1] - 0.1
    constraints = [Constraint(0, start), Constraint(-1, goal)]
    path = make_method(name, n_nodes=60).fit(demos).reproduce(constraints)
    assert path.shape == (60, 3) and np.isfinite(path).all()
    if name == "dmp":
        assert_holds(path, constraints[:1])
        assert_holds(path, constraints[1:], tol=dmp_goal_tolerance(demos, relative=5e-2))
    else:
        assert_holds(path, constraints)
    if name in VIA_METHODS:
        via = [*constraints, Constraint(30, demos[2][75]), Constraint(45, [0.5], dims=(2,))]
        assert_holds(make_method(name, n_nodes=60).fit(demos).reproduce(via), via)


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize("name", METHODS)
def test_bad_demonstrations_raise_demonstration_error(name):
    method = make_method(name, n_nodes=20)
    good = np.cumsum(np.ones((30, 2)), axis=0)
    nan = good.copy()
    nan[4, 1] = np.nan
    for demos in ([], [nan], [good, good[:, :1]], [good[:2]], "abc"):
        with pytest.raises(DemonstrationError):
            method.fit(demos)


@pytest.mark.parametrize("name", BASELINES)
def test_reproduce_before_fit_raises_not_fitted(name):
    with pytest.raises(NotFittedError, match="not fitted"):
        make_method(name).reproduce([Constraint(0, [0.0, 0.0])])


@pytest.mark.parametrize("name", BASELINES)
@pytest.mark.parametrize(
    "constraint",
    [
        BallConstraint(10, [0.0, 0.0], radius=1.0),
        BoxConstraint(10, [0.0, 0.0], half_width=1.0),
        WorkspaceBounds([-1.0, -1.0], [1.0, 1.0]),
        "start",
    ],
)
def test_baselines_reject_other_constraint_kinds_by_class(name, constraint, fitted, nshape):
    with pytest.raises(ConstraintError, match=type(constraint).__name__):
        fitted(name).reproduce([*paper_constraints(nshape), constraint])


@pytest.mark.parametrize("name", BASELINES)
def test_baselines_reject_bad_pins(name, fitted):
    model = fitted(name)
    for bad in (
        Constraint(N_NODES, [0.0, 0.0]),  # out of range
        Constraint(0, [0.0, 0.0, 0.0]),  # wrong dimension
        Constraint(0, [np.inf, 0.0]),  # not finite
        Constraint(0, [0.0], dims=(5,)),  # no such dimension
    ):
        with pytest.raises(ConstraintError):
            model.reproduce([bad])
    with pytest.raises(ConstraintError, match="already pinned"):
        model.reproduce([Constraint(0, [0.0, 0.0]), Constraint(0, [1.0, 0.0])])


@pytest.mark.skipif("dmp" not in METHODS, reason="movement_primitives is not installed")
def test_dmp_rejects_via_points(fitted, nshape):
    with pytest.raises(ConstraintError, match="first and last nodes only"):
        fitted("dmp").reproduce([*paper_constraints(nshape), Constraint(50, [0.0, 0.0])])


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


def test_lte_bad_configuration(nshape):
    with pytest.raises(ConfigurationError, match="n_nodes"):
        LTE(n_nodes=2).fit(nshape)


# ---------------------------------------------------------------------- MCCB
def test_mccb_weights_on_the_simplex_and_scales_normalised(fitted):
    model = fitted("mccb")
    assert model.weights_.shape == (3,) and (model.weights_ >= 0).all()
    assert model.weights_.sum() == pytest.approx(1.0, abs=1e-12)
    assert model.scales_.sum() == pytest.approx(1.0, abs=1e-12) and (model.scales_ > 0).all()
    # SLSQP starts at the uniform weights and must not end worse than it started.
    uniform = _meta_objective(model._balance, model.demos_, np.full(3, 1 / 3))
    assert model.objective_ <= uniform * (1 + 1e-9)
    assert model.meta_result_ is not None and model.n_iter_ >= 1


def test_mccb_fitted_shapes(fitted, nshape):
    model = fitted("mccb")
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
    model = fitted("mccb")
    path = model.demos_[2] + np.random.default_rng(0).normal(0, 0.5, model.demos_[2].shape)
    hessian, gradient, constant = model.quadratic_form()
    x = path.reshape(-1)
    expected = float(model.weights_ / model.scales_ @ model.costs(path))
    assert x @ hessian @ x - 2 * gradient @ x + constant == pytest.approx(expected, rel=1e-9)


def test_mccb_qp_matches_an_independent_clarabel_solve(fitted, nshape):
    model = fitted("mccb")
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


# ---------------------------------------------------------------------- LTE
def test_lte_single_pin_reproduces_the_demo_up_to_translation(fitted, nshape):
    model = fitted("lte")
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
    model = fitted("lte")
    path = model.reproduce(paper_constraints(nshape))
    lap = laplacian_matrix(N_NODES)
    # The optimality condition on the free nodes: (L^T (L y - L D))_free = 0.
    residual = lap.T @ (lap @ path - model.laplacian_)
    np.testing.assert_allclose(residual[1:-1], 0.0, atol=1e-9)


# ---------------------------------------------------------------------- preprocessing, GMM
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


def test_gmm_and_gmr_recover_a_linear_gaussian():
    rng = np.random.default_rng(5)
    t = rng.uniform(0, 10, 4000)
    y = 2.0 * t + 1.0 + rng.normal(0, 0.5, t.size)
    model = fit_gmm(np.stack([t, y], axis=1), 1, seed=0)
    means, covs = gmr(model, np.array([2.0, 5.0]))
    np.testing.assert_allclose(means[:, 0], [5.0, 11.0], atol=0.05)
    np.testing.assert_allclose(covs[:, 0, 0], 0.25, rtol=0.1)
    again = fit_gmm(np.stack([t, y], axis=1), 1, seed=0)
    assert np.array_equal(again.means, model.means)


# ---------------------------------------------------------------------- DMP, ProMP
@needs_mp
def test_promp_joint_conditioning_equals_the_library_sequential_one(fitted, nshape):
    model = fitted("promp")
    constraints = [*paper_constraints(nshape), Constraint(50, nshape[3][500])]
    path = model.reproduce(constraints)
    conditioned = model.promp_
    for con in constraints:
        t = (con.index % N_NODES) / (N_NODES - 1)
        conditioned = conditioned.condition_position(np.asarray(con.point), t=t, t_max=1.0)
    library = conditioned.mean_trajectory(np.linspace(0, 1, N_NODES))
    np.testing.assert_allclose(path, library, rtol=0, atol=1e-8 * np.abs(library).max())


@needs_mp
def test_dmp_partial_goal_keeps_the_demo_goal_elsewhere(fitted, nshape):
    model = fitted("dmp")
    path = model.reproduce([Constraint(0, [-30.0, -40.0]), Constraint(-1, [5.0], dims=(0,))])
    np.testing.assert_array_equal(path[0], [-30.0, -40.0])
    tol = dmp_goal_tolerance(nshape)
    np.testing.assert_allclose(path[-1], [5.0, model.goal_[1]], rtol=0, atol=tol)
    assert model.demo_index_ == LTE(N_NODES).fit(nshape).demo_index_


@needs_mp
def test_promp_pins_hold_with_a_degenerate_covariance():
    # One demonstration: the library's learnt weight covariance is far from symmetric.
    rng = np.random.default_rng(0)
    model = make_method("promp", n_nodes=20).fit([np.cumsum(rng.normal(size=(200, 2)), axis=0)])
    constraints = [
        Constraint(0, [0.0, 0.0]),
        Constraint(-1, [1.0, 1.0]),
        Constraint(9, [3.0], dims=(1,)),
    ]
    assert_holds(model.reproduce(constraints), constraints)


def test_mccb_too_few_points_for_the_mixture(nshape):
    with pytest.raises(ConfigurationError, match="n_components=5"):
        MCCB(n_nodes=3).fit(nshape[:1])


def test_per_node_variants_are_mc_elmap_with_rescaled_coordinates():
    from mcelmap import MCElmap
    from mcelmap.baselines import ALL_METHODS, PER_NODE_METHODS

    assert ALL_METHODS[-len(PER_NODE_METHODS) :] == PER_NODE_METHODS
    for name in PER_NODE_METHODS:
        model = make_method(name, n_nodes=20)
        assert isinstance(model, MCElmap) and model.coordinate_scale == "per-node"
    assert make_method("beta-only/per-node").weighting == "beta-only"


def test_seed_reaches_mccb_only():
    assert make_method("mccb", seed=7).seed == 7
    assert not hasattr(make_method("lte", seed=7), "seed")
