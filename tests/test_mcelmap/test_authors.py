"""AuthorsMCElmap: what github.com/brenhertel/MC-Elmap (289dbd1) computes.

The literal transcriptions below follow their ``scripts/mc_elmap.py`` and
``scripts/downsampling.py`` line by line (dense matrices, Python loops, the same numpy
expressions), with OSQP replaced by an exact dense KKT solve; the vectorised class must agree
with them. The data checks compare with the outputs of their code recorded in
``shared/notes/authors-code.md``.
"""

from __future__ import annotations

from pathlib import Path

import data_dirs
import numpy as np
import pytest
from synthetic import random_demos

from mcelmap import ConfigurationError, Constraint, MCElmapError, NotFittedError
from mcelmap.authors import AuthorsIterationRecord, AuthorsMCElmap, douglas_peucker_points
from mcelmap.lasa import paper_constraints

RAIL_DIR = data_dirs.RAIL_DIR or Path("no RAIL data")


# ------------------------------------------------------------------ literal transcriptions
def _their_perpendicular_distance(pp, p1, p2):
    n = p2 - p1
    n = n / np.linalg.norm(n)
    return np.linalg.norm((p1 - pp) - (np.dot((p1 - pp), n) * n))


def _their_douglas_peucker_points(points, num_points):
    n_pts = len(points)
    result = np.vstack((points[0], points[n_pts - 1]))
    inds = [0, n_pts - 1]
    while len(inds) < num_points:
        dmax, index, segnum = 0, 0, 0
        for seg in range(len(inds) - 1):
            for i in range(inds[seg], inds[seg + 1]):
                d = _their_perpendicular_distance(points[i], result[seg], result[seg + 1])
                if d > dmax:
                    index, dmax, segnum = i, d, seg
        result = np.insert(result, segnum + 1, points[index, :], axis=0)
        inds.insert(segnum + 1, index)
    return result


def _their_laplacian(n):
    lap = np.zeros((n, n))
    lap[1:, 0 : n - 1] += 0.5 * np.diag(np.ones(n - 1))
    lap += -1 * np.eye(n)
    lap[:-1, 1:n] += 0.5 * np.diag(np.ones(n - 1))
    lap[0, 1] = 1
    lap[-1, -2] = 1
    return lap


def _their_tangent(n):
    tan = np.zeros((n, n))
    tan[1:, 0 : n - 1] += -1 * np.diag(np.ones(n - 1))
    tan[1:, 1:n] += np.diag(np.ones(n - 1))
    return tan


def _their_cluster(x, y):
    clusters = [[] for _ in range(len(y))]
    for i in range(len(x)):
        dist, idx = float("inf"), -1
        for j in range(len(y)):
            new_dist = np.linalg.norm(x[i] - y[j])
            if new_dist < dist:
                dist, idx = new_dist, j
        clusters[idx].append(i)
    return clusters


def _their_fit(trajs, n, iters, cst_inds, cst_pts, weighting="auto"):
    """MC_elmap(trajs, n=n, weighting='auto' | 'half-auto'), setup_problem(),
    set_constraints(), solve_problem(iters); OSQP replaced by a KKT solve. Returns the nodes
    and, per solve, (consts, stretch_const, bend_const), plus the final state."""
    num, (n_pts, dims) = len(trajs), trajs[0].shape
    size = n * dims
    nodes = _their_douglas_peucker_points(trajs[0], n)
    stacked = np.reshape(nodes, (size, 1), order="F")
    alpha = np.ones(3) if weighting == "auto" else np.asarray(weighting, dtype=float)
    beta = np.ones(3)
    tan_trajs = [_their_tangent(n_pts) @ t for t in trajs]
    lap_trajs = [_their_laplacian(n_pts) @ t for t in trajs]
    demos_s, tan_s, lap_s = (
        np.concatenate([np.concatenate([t[:, j] for t in ts]) for j in range(dims)])[:, None]
        for ts in (trajs, tan_trajs, lap_trajs)
    )
    edge = np.diag(-1 * np.ones(n - 1), -1) + np.diag(np.ones(n))
    edge[0, 0] = 0
    e_cvx = np.kron(np.eye(dims), edge)
    r_cvx = np.kron(np.eye(dims), _their_laplacian(n))  # R: built as gen_laplacian

    def matrices(points, n_total):
        clusters = _their_cluster(points, nodes)
        a = np.zeros((size, size))
        b = np.zeros((size, n_total * dims))
        for i in range(n):
            for pt in clusters[i]:
                for j in range(dims):
                    b[i + n * j, pt + n_total * j] = 1
            for j in range(dims):
                a[i + n * j, i + n * j] = np.sum(b[i + n * j, :])
        return a, b

    def setup():
        nonlocal beta, alpha
        a, b = matrices(np.vstack(trajs), num * n_pts)
        if weighting == "auto":
            err = np.zeros(3)
            for i in range(num):
                a_i, b_i = matrices(trajs[i], n_pts)
                for k, (op, targets) in enumerate(
                    [(np.eye(size), trajs), (e_cvx, tan_trajs), (r_cvx, lap_trajs)]
                ):
                    flat = np.reshape(targets[i], (n_pts * dims), order="F")  # 1-D
                    err[k] += np.linalg.norm(a_i @ (op @ stacked) - b_i @ flat)
            beta = err / err.sum()
            alpha = np.full(3, 1 / 3)  # what SLSQP returns from (1, 1, 1)
        consts = alpha / beta
        approx = (
            consts[0] * np.linalg.norm(a @ stacked - b @ demos_s)
            + consts[1] * np.linalg.norm(a @ (e_cvx @ stacked) - b @ tan_s)
            + consts[2] * np.linalg.norm(a @ (r_cvx @ stacked) - b @ lap_s)
        )
        stretch = 10.0 * approx / np.linalg.norm(e_cvx @ stacked)
        bend = 10.0 * approx / np.linalg.norm(r_cvx @ stacked)
        return a, b, consts, stretch, bend, beta.copy()

    def solve(a, b, consts, stretch, bend):
        terms = [(a, demos_s), (a @ e_cvx, tan_s), (a @ r_cvx, lap_s)]
        hess = sum(c * m.T @ m for c, (m, _) in zip(consts, terms, strict=True))
        hess = hess + stretch * e_cvx.T @ e_cvx + bend * r_cvx.T @ r_cvx
        grad = sum(c * m.T @ (b @ g) for c, (m, g) in zip(consts, terms, strict=True))
        rows = [ind + n * j for ind in cst_inds for j in range(dims)]
        vals = [pt[j] for pt in cst_pts for j in range(dims)]
        c = np.zeros((len(rows), size))
        c[np.arange(len(rows)), rows] = 1.0
        kkt = np.block([[hess, c.T], [c, np.zeros((len(rows), len(rows)))]])
        return np.linalg.solve(kkt, np.concatenate([grad[:, 0], vals]))[:size, None]

    state = setup()
    records = []
    for _ in range(iters):
        records.append(state[2:])
        stacked = solve(*state[:5])
        nodes = np.reshape(stacked, (n, dims), order="F")
        state = setup()
    return nodes, records, state[2:]


# ------------------------------------------------------------------ against the transcriptions
@pytest.mark.parametrize("dims, samples, points", [(2, 150, 20), (3, 90, 30), (2, 40, 40)])
def test_douglas_peucker_matches_their_greedy_insertion(dims, samples, points):
    rng = np.random.default_rng(samples)
    curve = np.cumsum(rng.standard_normal((samples, dims)), axis=0)
    ours = douglas_peucker_points(curve, points)
    np.testing.assert_array_equal(ours, _their_douglas_peucker_points(curve, points))


def test_douglas_peucker_degenerate_cases_match_theirs():
    line = np.stack([np.linspace(0.0, 1.0, 30), np.full(30, 3.0)], axis=1)
    # Nothing off the line (distances exactly 0): theirs re-inserts sample 0, so does ours.
    np.testing.assert_array_equal(
        douglas_peucker_points(line, 6), _their_douglas_peucker_points(line, 6)
    )
    loop = np.stack([np.cos(np.linspace(0, 2 * np.pi, 50)), np.sin(np.linspace(0, 2 * np.pi, 50))])
    loop = loop.T  # first and last samples coincide: NaN distances on the first segment
    with np.errstate(invalid="ignore"):
        theirs = _their_douglas_peucker_points(loop, 5)
    np.testing.assert_array_equal(douglas_peucker_points(loop, 5), theirs)


@pytest.mark.parametrize("weighting", ["beta-only", (0.5, 0.2, 0.3)])
def test_em_matches_the_literal_transcription(weighting):
    rng = np.random.default_rng(4)
    demos = [50.0 * d for d in random_demos(rng, 3, 60, 2)]
    n, iters = 12, 4
    start, goal = np.mean([d[0] for d in demos], axis=0), demos[0][-1]
    theirs = "auto" if weighting == "beta-only" else weighting  # their name for beta-only
    nodes, records, final = _their_fit(demos, n, iters, [0, n - 1], [start, goal], theirs)
    model = AuthorsMCElmap(n_nodes=n, n_iter=iters, weighting=weighting)
    model.fit(demos, [Constraint(0, start), Constraint(-1, goal)])
    scale = np.abs(nodes).max()
    np.testing.assert_allclose(model.nodes_, nodes, rtol=1e-8, atol=1e-9 * scale)
    assert len(model.history_) == model.n_iter_ == iters and model.converged_ is False
    for ours, (consts, stretch, bend, betas) in zip(model.history_, records, strict=True):
        assert isinstance(ours, AuthorsIterationRecord)
        np.testing.assert_allclose(ours.raw_weights, consts, rtol=1e-9)
        np.testing.assert_allclose(ours.weights, consts / consts.sum(), rtol=1e-9)
        np.testing.assert_allclose(ours.betas, betas, rtol=1e-9)
        # Their lambda, mu go with the unnormalised weights: the same map, scaled energies.
        assert ours.stretch * consts.sum() == pytest.approx(stretch, rel=1e-9)
        assert ours.bend * consts.sum() == pytest.approx(bend, rel=1e-9)
    consts, stretch, bend, betas = final  # the state their object is left in
    np.testing.assert_allclose(model.weights_, consts / consts.sum(), rtol=1e-9)
    np.testing.assert_allclose(model.betas_, betas, rtol=1e-9)
    assert model.stretch_ * consts.sum() == pytest.approx(stretch, rel=1e-9)
    assert model.bend_ * consts.sum() == pytest.approx(bend, rel=1e-9)
    np.testing.assert_allclose(model.first_betas_, records[0][3], rtol=1e-9)


def test_reproduce_reruns_the_constrained_em():
    rng = np.random.default_rng(7)
    demos = [10.0 * d for d in random_demos(rng, 4, 200, 3)]
    goal = demos[1][-1] + 0.5
    cons = [Constraint(0, demos[1][0]), Constraint(-1, goal)]
    fitted = AuthorsMCElmap(n_nodes=30).fit(demos, cons)
    free = AuthorsMCElmap(n_nodes=30).fit(demos)
    path = free.reproduce(cons)
    np.testing.assert_array_equal(path, fitted.nodes_)  # same EM, from the same start
    np.testing.assert_array_equal(path[0], demos[1][0])
    np.testing.assert_array_equal(path[-1], goal)
    assert not np.array_equal(free.nodes_, path)
    np.testing.assert_array_equal(free.reproduce(None), free.nodes_)


def test_fixed_weighting_state():
    rng = np.random.default_rng(1)
    demos = random_demos(rng, 3, 100, 2)
    model = AuthorsMCElmap(n_nodes=20, n_iter=3, weighting=(2.0, 1.0, 1.0)).fit(demos)
    np.testing.assert_allclose(model.weights_, [0.5, 0.25, 0.25])
    np.testing.assert_allclose(model.alphas_, [0.5, 0.25, 0.25])
    np.testing.assert_array_equal(model.betas_, np.ones(3))
    np.testing.assert_array_equal(model.first_betas_, np.ones(3))
    assert model.n_features_in_ == 2 and model.nodes_.shape == (20, 2)
    auto = AuthorsMCElmap(n_nodes=20, n_iter=3).fit(demos)
    np.testing.assert_allclose(auto.alphas_, np.full(3, 1 / 3))
    assert auto.betas_.sum() == pytest.approx(1.0) and auto.weights_.sum() == pytest.approx(1.0)
    np.testing.assert_array_equal(auto.first_betas_, auto.history_[0].betas)


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize(
    "params, name",
    [
        ({"n_nodes": 2}, "n_nodes"),
        ({"n_nodes": 10.0}, "n_nodes"),
        ({"n_iter": 0}, "n_iter"),
        ({"n_iter": True}, "n_iter"),
        ({"stretch_gain": 0.0}, "stretch_gain"),
        ({"bend_gain": float("nan")}, "bend_gain"),
        ({"bend_gain": "10"}, "bend_gain"),
        ({"weighting": "validated"}, "weighting"),
        ({"weighting": (1.0, -1.0, 1.0)}, "weighting"),
        ({"weighting": (0.0, 0.0, 0.0)}, "weighting"),
        ({"weighting": (1.0, 1.0)}, "weighting"),
        ({"weighting": ("a", "b", "c")}, "weighting"),
    ],
)
def test_invalid_parameters_are_named(params, name):
    demos = random_demos(np.random.default_rng(0), 2, 50, 2)
    with pytest.raises(ConfigurationError, match=name):
        AuthorsMCElmap(**params).fit(demos)


def test_reproduce_before_fit_raises():
    with pytest.raises(NotFittedError, match="fit"):
        AuthorsMCElmap().reproduce([])
    assert issubclass(NotFittedError, MCElmapError)


# ------------------------------------------------------------------ LASA (measured: the note)
FIRST_BETAS = {
    "Angle": (0.949, 0.039, 0.012),
    "CShape": (0.920, 0.049, 0.031),
    "GShape": (0.909, 0.068, 0.023),
    "heee": (0.946, 0.042, 0.013),
    "Leaf_1": (0.968, 0.025, 0.007),
    "Sine": (0.952, 0.037, 0.011),
    "Snake": (0.881, 0.076, 0.044),
    "WShape": (0.936, 0.049, 0.014),
}


@pytest.mark.parametrize("shape", sorted(FIRST_BETAS))
def test_lasa_first_iteration_betas_match_their_code(lasa, shape):
    demos = lasa(shape)
    model = AuthorsMCElmap(n_nodes=100).fit(demos, paper_constraints(demos))
    np.testing.assert_allclose(model.first_betas_, FIRST_BETAS[shape], atol=0.01)
    np.testing.assert_allclose(model.nodes_[0], np.mean([d[0] for d in demos], axis=0))
    np.testing.assert_allclose(model.nodes_[-1], demos[0][-1])


# ------------------------------------------------------------------ RAIL PRESSING
CAP_OFFSET = np.array((-0.030, -0.065))  # first cap, in the object's yaw frame (m)
CAP_PROTRUSION = 0.014  # cap top above the object pose height (m)
CAP_RADIUS = 0.022  # m


def _first_cap(obj: np.ndarray) -> tuple[np.ndarray, float]:
    """World xy (2,) of the first cap's centre and its top height (m), from obj (7,) =
    position + quaternion (x, y, z, w), as envs.props.local_to_world places it."""
    x, y, z, w = obj[3:7]
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    c, s = np.cos(yaw), np.sin(yaw)
    lx, ly = CAP_OFFSET
    return obj[:2] + np.array([c * lx - s * ly, s * lx + c * ly]), obj[2] + CAP_PROTRUSION


@pytest.fixture(scope="module")
def pressing():
    if not RAIL_DIR.is_dir():
        pytest.skip(data_dirs.WHY_NO_DATA)
    from experiments.data.rail import load_skill

    demos = load_skill(RAIL_DIR, "PRESSING", users=[1, 2, 3, 4, 5, 6])
    chosen = [d for d in demos if d.demo == 0]
    assert [d.user for d in chosen] == [1, 2, 3, 4, 5, 6]
    assert {(d.placement, d.start_pose) for d in chosen} == {(0, 0)}
    return chosen


def test_rail_pressing_weights_match_their_code(pressing):
    """mc_rail.rail_pressing's first model (start 0): the state its object ends in."""
    trajs = [d.pos for d in pressing]
    first = pressing[0].pos
    model = AuthorsMCElmap().fit(trajs, [Constraint(0, first[0]), Constraint(-1, first[-1])])
    np.testing.assert_allclose(model.weights_, (0.0005, 0.16, 0.84), atol=0.02)
    np.testing.assert_allclose(model.betas_, (0.9963, 0.0031, 0.0006), atol=5e-4)
    their_scale = (model.alphas_ / model.betas_).sum()  # their weights are not normalised
    assert model.stretch_ * their_scale == pytest.approx(1.0e5, rel=0.1)
    assert model.bend_ * their_scale == pytest.approx(1.5e6, rel=0.1)


def test_rail_pressing_reproductions_turn_above_the_first_cap(pressing):
    """From each demonstration's first and last points the map turns 5-10 mm above the first
    cap's top, about 17-23 mm from the demonstration's first press."""
    model = AuthorsMCElmap().fit([d.pos for d in pressing])
    for demo in pressing:
        path = model.reproduce([Constraint(0, demo.pos[0]), Constraint(-1, demo.pos[-1])])
        centre, top = _first_cap(demo.obj)
        over = np.linalg.norm(path[:, :2] - centre, axis=1) < CAP_RADIUS
        assert over.any(), f"user {demo.user}: the map never passes over the first cap"
        turn = path[over][np.argmin(path[over, 2])]
        on_cap = np.linalg.norm(demo.pos[:, :2] - centre, axis=1) < CAP_RADIUS
        press = demo.pos[on_cap][np.argmin(demo.pos[on_cap, 2])]
        assert press[2] < top, f"user {demo.user}: the demonstration does not press"
        height = turn[2] - top
        assert 0.004 < height < 0.012, f"user {demo.user}: turns {1e3 * height:.1f} mm above"
        miss = np.linalg.norm(turn - press)
        assert 0.015 < miss < 0.025, f"user {demo.user}: {1e3 * miss:.1f} mm from the press"
