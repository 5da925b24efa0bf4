"""The validated tuning: its criterion against a dense brute force solved by clarabel."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import random_demos

from mcelmap import Constraint, MCElmap
from mcelmap import reference as dense
from mcelmap.clustering import cluster_statistics, nearest_nodes
from mcelmap.constraints import compile_constraints
from mcelmap.demonstrations import resample, stack_demonstrations
from mcelmap.errors import ConfigurationError
from mcelmap.node_weights import agreement, node_factors
from mcelmap.problem import EqualitySolver, node_operators
from mcelmap.tuning import simplex_grid
from mcelmap.validation import (
    HeldOutProblems,
    SingleDemonstrationWarning,
    solve_pinned_ends,
    validated_gain,
    validated_search,
)

N_NODES = 12


def _small_problem(seed: int = 0, n_demos: int = 3):
    rng = np.random.default_rng(seed)
    demos = random_demos(rng, n_demos, 40, 2)
    data = stack_demonstrations(demos, N_NODES, "per-node")
    reference = np.mean([resample(d, N_NODES) for d in demos], axis=0)
    labels = nearest_nodes(data.points, reference)
    return demos, data, reference, labels


def _brute_force_criterion(demos, data, labels, reference, weights, gain, power=0.0, kappa=None):
    """C of mcelmap.validation from dense matrices: each held-out map a clarabel QP, its
    node factors those of the other demonstrations, each sample weighed by kappa."""
    total, samples = 0.0, 0.0
    kappa = np.ones(N_NODES) if kappa is None else kappa
    ops = [np.eye(N_NODES), dense.tangent_dense(N_NODES), dense.laplacian_dense(N_NODES)]
    stats = cluster_statistics(data, labels, N_NODES)
    for j, demo in enumerate(demos):
        keep = data.demo_index != j if len(demos) > 1 else np.ones_like(labels, bool)
        others = [n for n in range(len(demos)) if n != j] or [0]
        rho = node_factors(stats.demo_counts[others], stats.demo_sums[:, others], power)
        k = np.zeros((N_NODES, int(keep.sum())))
        k[labels[keep], np.arange(int(keep.sum()))] = 1.0
        problem = dense.DenseProblem(K=k, W=np.diag(k.sum(axis=1)), g=data.coordinates[:, keep])
        approximation = sum(
            w * np.sum(r[:, None] * (problem.W @ a @ reference - problem.K @ g) ** 2)
            for w, r, a, g in zip(weights, rho, ops, problem.g, strict=True)
        )
        stretch = gain * approximation / np.sum(np.diff(reference, axis=0) ** 2)
        bend = gain * approximation / np.sum(np.diff(reference, n=2, axis=0) ** 2)
        pins = {(0, c): demo[0, c] for c in range(2)} | {
            (N_NODES - 1, c): demo[-1, c] for c in range(2)
        }
        y = dense.solve_qp(problem, weights, stretch, bend, pins, node_factors=rho)
        own = data.demo_index == j
        weight = kappa[labels[own]]
        total += float(np.sum(weight * ((y[labels[own]] - data.points[own]) ** 2).sum(axis=1)))
        samples += float(weight.sum())
    return total / samples


def _held_out(demos, data, labels, reference, power=0.0, kappa=None):
    stats = cluster_statistics(data, labels, N_NODES)
    ends = np.stack([d[[0, -1]] for d in demos])
    squared = np.bincount(labels, (data.points**2).sum(axis=1), minlength=N_NODES)
    return HeldOutProblems(
        node_operators(N_NODES), stats, ends, squared, reference, power, kappa
    )


@pytest.mark.parametrize("m", [3, 4, 5, 30])
def test_batched_pinned_solve_equals_the_banded_elimination(m):
    rng = np.random.default_rng(m)
    ops = node_operators(m)
    bands = np.stack(
        [
            np.tensordot(rng.uniform(0.1, 1, 3), ops.gram_bands(rng.uniform(0, 5, m) ** 2), 1)
            + rng.uniform(0, 1) * ops.stretch_band
            + rng.uniform(0, 1) * ops.bend_band
            for _ in range(6)
        ]
    )
    rhs, ends = rng.standard_normal((6, m, 3)), rng.standard_normal((6, 2, 3))
    batched = solve_pinned_ends(bands, rhs, ends)
    for b in range(6):
        cons = compile_constraints([Constraint(0, ends[b, 0]), Constraint(-1, ends[b, 1])], m, 3)
        np.testing.assert_allclose(
            batched[b], EqualitySolver(cons).solve(bands[b], rhs[b]), rtol=1e-10, atol=1e-10
        )


def test_a_singular_system_gives_nan_not_a_number():
    ops = node_operators(6)
    bands = np.stack([np.zeros((3, 6)), ops.stretch_band])
    y = solve_pinned_ends(bands, np.zeros((2, 6, 1)), np.ones((2, 2, 1)))
    assert np.isnan(y[0, 1:-1]).all() and np.allclose(y[1], 1.0)


@pytest.mark.parametrize(
    ("n_demos", "power", "weighed"),
    [(1, 0.0, False), (3, 0.0, False), (3, 1.0, True), (4, 2.0, True)],
)
def test_criterion_equals_the_dense_brute_force(n_demos, power, weighed):
    demos, data, reference, labels = _small_problem(n_demos=n_demos)
    kappa = None
    if weighed:
        stats = cluster_statistics(data, labels, N_NODES)
        kappa = agreement(stats.demo_counts, stats.demo_sums)
    problems = _held_out(demos, data, labels, reference, power, kappa)
    candidates = [((1.0, 0.0, 0.0), 0.1), ((0.2, 0.5, 0.3), 1.0), ((0.05, 0.05, 0.9), 3.0)]
    weights = np.array([w for w, _ in candidates])
    gains = np.array([g for _, g in candidates])
    fast = problems.score(weights, gains)
    slow = [
        _brute_force_criterion(demos, data, labels, reference, w, g, power, kappa)
        for w, g in candidates
    ]
    np.testing.assert_allclose(fast, slow, rtol=1e-6)


def test_search_finds_at_least_the_best_of_a_brute_force_grid():
    demos, data, reference, labels = _small_problem(seed=3, n_demos=4)
    problems = _held_out(demos, data, labels, reference)
    betas = np.array([0.5, 0.3, 0.2])
    gains = np.array([0.01, 0.1, 1.0, 10.0])
    divisions = 4
    result = validated_search([(problems, betas)], gains, divisions, alpha_tol=0.01)
    best = np.inf
    for alpha in simplex_grid(divisions):
        alpha = np.clip(alpha, [0.01, 0, 0], 1)
        alpha = alpha / alpha.sum()
        raw = alpha / betas
        for gain in gains:
            value = _brute_force_criterion(demos, data, labels, reference, raw / raw.sum(), gain)
            best = min(best, value)
    chosen = result.alphas / betas
    at_choice = _brute_force_criterion(
        demos, data, labels, reference, chosen / chosen.sum(), result.gain
    )
    assert result.score**2 == pytest.approx(at_choice, rel=1e-6)
    assert at_choice <= best * (1 + 1e-9)
    assert gains.min() <= result.gain <= gains.max()
    assert result.held_out


@pytest.mark.parametrize("weights", [(1.0, 0.0, 0.0), (1 / 3, 1 / 3, 1 / 3)])
def test_gain_search_at_fixed_weights_is_the_brute_force_argmin(weights):
    demos, data, reference, labels = _small_problem(seed=5, n_demos=4)
    problems = _held_out(demos, data, labels, reference)
    gains = np.array([0.01, 0.1, 1.0, 10.0])
    result = validated_gain(problems, np.array(weights), gains)
    brute = [_brute_force_criterion(demos, data, labels, reference, weights, g) for g in gains]
    assert result.gain == gains[int(np.argmin(brute))]
    assert result.score**2 == pytest.approx(min(brute), rel=1e-6)
    assert result.alphas is None and result.n_candidates == gains.size and result.held_out


def test_a_fixed_weighting_with_tune_gain_chooses_its_gain_on_the_pilot_clustering(lasa):
    demos = lasa("Sshape")
    model = MCElmap(weighting="uniform", tune_gain=True).fit(demos)
    np.testing.assert_allclose(model.weights_, [1 / 3, 1 / 3, 1 / 3])
    assert model.stretch_gain_ == model.bend_gain_ and model.stretch_gain_ in model.gains
    assert model.node_power_ == 0.0 and np.isfinite(model.validation_score_)
    # Its map is the one solve on the Cartesian pilot's clustering, as "validated" makes.
    pilot = MCElmap(weighting="cartesian").fit(demos)
    assert model.n_iter_ == pilot.n_iter_ + 1
    untuned = MCElmap(weighting="uniform").fit(demos)
    assert untuned.validation_score_ is None and untuned.stretch_gain_ == 2.0


def test_tune_gain_needs_fixed_weights():
    demos = random_demos(np.random.default_rng(2), 3, 40, 2)
    for weighting in ("auto", "beta-only", "validated"):
        with pytest.raises(ConfigurationError, match="tune_gain=True needs fixed weights"):
            MCElmap(n_nodes=10, weighting=weighting, tune_gain=True).fit(demos)
    with pytest.raises(ConfigurationError, match="tune_gain"):
        MCElmap(n_nodes=10, weighting="cartesian", tune_gain=1).fit(demos)


def test_one_demonstration_is_scored_in_sample_with_a_warning():
    demo = random_demos(np.random.default_rng(1), 1, 60, 2)
    with pytest.warns(SingleDemonstrationWarning, match="one demonstration"):
        model = MCElmap(n_nodes=15).fit(demo)
    assert np.isfinite(model.validation_score_)


def test_fit_records_the_choice_and_reproduce_solves_on_its_clustering(lasa):
    demos = lasa("Sine")
    model = MCElmap().fit(demos)
    assert model.weighting == "validated"
    assert model.stretch_gain_ == model.bend_gain_
    assert min(model.gains) <= model.stretch_gain_ <= max(model.gains)
    np.testing.assert_allclose(model.weights_.sum(), 1.0)
    np.testing.assert_allclose(model.weights_, model.history_[-1].weights)
    assert model.validation_score_ > 0
    # No constraints: the reproduction is the fitted map itself.
    np.testing.assert_allclose(model.reproduce(), model.nodes_, atol=1e-9)
    start, goal = demos[2][0], demos[2][-1]
    path = model.reproduce([Constraint(0, start), Constraint(-1, goal)])
    np.testing.assert_allclose(path[[0, -1]], [start, goal])
