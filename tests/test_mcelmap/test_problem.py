"""The M-step against an independent formulation: dense matrices, one generic clarabel QP."""

import numpy as np
import pytest
from synthetic import random_demos

from mcelmap import Constraint, reference
from mcelmap.clustering import cluster_statistics, nearest_nodes
from mcelmap.constraints import compile_constraints
from mcelmap.demonstrations import resample, stack_demonstrations
from mcelmap.energies import energies
from mcelmap.lasa import paper_constraints
from mcelmap.problem import ClusteredProblem, EqualitySolver, NodeOperators


def fast_mstep(demos, nodes, weights, stretch, bend, constraints):
    m, d = nodes.shape
    data = stack_demonstrations(demos, m)
    ops = NodeOperators(m)
    stats = cluster_statistics(data, nearest_nodes(data.points, nodes), m)
    problem = ClusteredProblem(ops, stats)
    solver = EqualitySolver(compile_constraints(constraints, m, d))
    y = solver.solve(
        problem.band(np.asarray(weights), stretch, bend), problem.rhs_for(np.asarray(weights))
    )
    return y, (ops, stats)


def dense_mstep(demos, nodes, weights, stretch, bend, constraints):
    g = reference.stacked_data(demos)
    k, w = reference.clustering_matrices(g[0], nodes)
    problem = reference.DenseProblem(K=k, W=w, g=g)
    m = len(nodes)
    pinned = {}
    for c in constraints:
        for dim, value in enumerate(np.atleast_1d(c.point)):
            pinned[(c.index % m, dim)] = float(value)
    return reference.solve_qp(problem, weights, stretch, bend, pinned), problem


CASES = [
    ((1.0, 0.0, 0.0), 1.0, 1.0),
    ((1 / 3, 1 / 3, 1 / 3), 10.0, 100.0),
    ((0.01, 0.07, 0.92), 0.5, 3.0),
    ((0.2, 0.5, 0.3), 0.0, 0.0),
]


@pytest.mark.parametrize("weights, stretch, bend", CASES)
@pytest.mark.parametrize("seed", [0, 1])
def test_mstep_equals_dense_qp_on_random_data(weights, stretch, bend, seed):
    rng = np.random.default_rng(seed)
    demos = random_demos(rng, n_demos=3, length=60, dims=3)
    nodes = resample(np.mean(demos, axis=0), 25) + 0.01 * rng.standard_normal((25, 3))
    cons = [Constraint(0, demos[0][0]), Constraint(-1, demos[1][-1]), Constraint(12, demos[2][30])]
    fast, _ = fast_mstep(demos, nodes, weights, stretch, bend, cons)
    dense, _ = dense_mstep(demos, nodes, weights, stretch, bend, cons)
    np.testing.assert_allclose(fast, dense, rtol=1e-6, atol=1e-6 * np.abs(dense).max())


@pytest.mark.parametrize("shape", ["NShape", "GShape", "Sine"])
@pytest.mark.parametrize("weights", [(1.0, 0.0, 0.0), (0.001, 0.18, 0.819)])
def test_mstep_equals_dense_qp_on_lasa(lasa, shape, weights):
    demos = lasa(shape)
    nodes = np.mean([resample(d, 100) for d in demos], axis=0)
    cons = paper_constraints(demos)
    fast, (ops, stats) = fast_mstep(demos, nodes, weights, 100.0, 1000.0, cons)
    dense, problem = dense_mstep(demos, nodes, weights, 100.0, 1000.0, cons)
    scale = np.abs(dense).max()
    np.testing.assert_allclose(fast, dense, rtol=1e-6, atol=1e-6 * scale)
    # Same objective value from both formulations of the energies.
    fast_value = energies(ops, stats, fast, np.asarray(weights), 100.0, 1000.0).total
    dense_value = reference.objective(problem, fast, weights, 100.0, 1000.0)
    assert fast_value == pytest.approx(dense_value, rel=1e-9)


def test_mstep_is_optimal_under_feasible_perturbations():
    rng = np.random.default_rng(3)
    demos = random_demos(rng, n_demos=4, length=80, dims=2)
    nodes = resample(np.mean(demos, axis=0), 30)
    cons = [Constraint(0, [0.0, 0.0]), Constraint(-1, [1.0, 1.0]), Constraint(10, [0.5], dims=[1])]
    weights = (0.3, 0.3, 0.4)
    y, (ops, stats) = fast_mstep(demos, nodes, weights, 2.0, 5.0, cons)
    pinned = compile_constraints(cons, 30, 2).pinned
    best = energies(ops, stats, y, np.asarray(weights), 2.0, 5.0).total
    for _ in range(200):
        step = rng.standard_normal(y.shape) * rng.choice([1e-4, 1e-2, 1.0])
        step[pinned] = 0.0
        assert energies(ops, stats, y + step, np.asarray(weights), 2.0, 5.0).total >= best
    assert y[0] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert y[-1] == pytest.approx([1.0, 1.0], abs=1e-12)
    assert y[10, 1] == pytest.approx(0.5, abs=1e-12)
