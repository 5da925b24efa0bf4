"""The E-step: the nearest-node assignment and the cluster statistics (mcelmap.clustering)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from synthetic import random_demos

from mcelmap.clustering import NodeAssignment, cluster_statistics, nearest_nodes
from mcelmap.demonstrations import stack_demonstrations


def exhaustive(points, nodes):
    """First minimum of the squared distances, summed dimension by dimension."""
    return ((points[:, None] - nodes[None]) ** 2).sum(-1).argmin(axis=1)


def test_incremental_assignment_equals_exhaustive_search():
    rng = np.random.default_rng(11)
    points = rng.standard_normal((3000, 3))
    nodes = rng.standard_normal((60, 3))
    assignment = NodeAssignment(points)
    for step in [0.0, 1e-4, 1e-2, 0.3, 1e-3, 2.0]:
        nodes = nodes + step * rng.standard_normal(nodes.shape)
        brute = exhaustive(points, nodes)
        np.testing.assert_array_equal(assignment.assign(nodes), brute)


def test_ties_go_to_the_lowest_node():
    nodes = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 5.0]])
    points = np.array([[1.0, 0.0], [1.0, 1.0], [3.0, 0.0]])
    np.testing.assert_array_equal(nearest_nodes(points, nodes), [0, 0, 1])
    # Incremental path: move node 1 so point 0 becomes an exact tie again after a move.
    assignment = NodeAssignment(points)
    assignment.assign(nodes)
    np.testing.assert_array_equal(assignment.assign(nodes + [0.0, 0.0]), [0, 0, 1])


@given(st.integers(0, 2**32 - 1), st.integers(2, 40), st.sampled_from([1, 2, 3]))
@settings(max_examples=40, deadline=None)
def test_assignment_equals_exhaustive_search_with_ties_and_jumps(seed, n_nodes, dims):
    """Integer grids make exact ties common; node moves range from none to jumps."""
    rng = np.random.default_rng(seed)
    points = rng.integers(-4, 5, size=(400, dims)).astype(np.float64)
    nodes = rng.integers(-4, 5, size=(n_nodes, dims)).astype(np.float64)
    assignment = NodeAssignment(points)
    for step in (0.0, 1.0, 0.5, 3.0, 0.0):
        nodes = nodes + step * rng.integers(-1, 2, size=nodes.shape)
        np.testing.assert_array_equal(assignment.assign(nodes), exhaustive(points, nodes))


def test_assignment_along_a_curve_in_and_out_of_order():
    """Samples in order along a curve (the scan's guess is good) and shuffled (it is not)."""
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 2000)
    points = np.stack([np.cos(6 * t), np.sin(4 * t), t], axis=1)
    points += 0.01 * rng.standard_normal(points.shape)
    nodes = np.stack([np.cos(6 * t[::20]), np.sin(4 * t[::20]), t[::20]], axis=1)
    for order in (np.arange(len(points)), rng.permutation(len(points))):
        assignment = NodeAssignment(points[order])
        moved = nodes.copy()
        for _ in range(4):
            np.testing.assert_array_equal(
                assignment.assign(moved), exhaustive(points[order], moved)
            )
            moved = moved + 0.02 * rng.standard_normal(moved.shape)


def test_a_copy_continues_independently():
    rng = np.random.default_rng(4)
    points = rng.standard_normal((500, 2))
    nodes = rng.standard_normal((30, 2))
    assignment = NodeAssignment(points)
    assignment.assign(nodes)
    twin = assignment.copy()
    moved = nodes + 0.5
    np.testing.assert_array_equal(twin.assign(moved), exhaustive(points, moved))
    np.testing.assert_array_equal(assignment.assign(nodes - 0.5), exhaustive(points, nodes - 0.5))


def test_most_samples_keep_their_node_without_a_scan_when_nodes_barely_move():
    rng = np.random.default_rng(5)
    points = rng.standard_normal((4000, 2))
    nodes = rng.standard_normal((100, 2))
    assignment = NodeAssignment(points)
    assignment.assign(nodes)
    assignment.assign(nodes + 1e-4)
    assert assignment.n_scans_ < 0.05 * len(points)


def test_samples_in_order_share_scans_on_the_first_call():
    """A sample near the last one scanned borrows its candidates instead of a scan."""
    t = np.linspace(0, 1, 2000)
    points = np.stack([np.cos(3 * t), np.sin(5 * t)], axis=1)
    nodes = points[::20] + 0.01
    assignment = NodeAssignment(points)
    np.testing.assert_array_equal(assignment.assign(nodes), exhaustive(points, nodes))
    assert assignment.n_scans_ < 0.2 * len(points)


def test_a_single_node_takes_every_sample():
    points = np.random.default_rng(8).standard_normal((50, 2))
    assignment = NodeAssignment(points)
    for node in ([[0.0, 0.0]], [[3.0, -1.0]]):
        np.testing.assert_array_equal(assignment.assign(np.array(node)), np.zeros(50))


@pytest.mark.parametrize("in_runs", [False, True])
def test_cluster_statistics_equal_bincount_sums(in_runs):
    """Labels at random, and in runs along each demonstration (as nearest nodes come)."""
    rng = np.random.default_rng(6)
    demos = random_demos(rng, 3, 200, 3)
    data = stack_demonstrations(demos, 25)
    labels = rng.integers(0, 25, size=len(data.points))
    if in_runs:
        labels = np.concatenate([np.sort(labels[data.demo_index == j]) for j in range(3)])
    stats = cluster_statistics(data, labels, 25)
    for j in range(3):
        mine = data.demo_index == j
        counts = np.bincount(labels[mine], minlength=25)
        np.testing.assert_array_equal(stats.demo_counts[j], counts)
        for k in range(3):
            for c in range(3):
                sums = np.bincount(labels[mine], weights=data.coordinates[k][mine, c], minlength=25)
                np.testing.assert_array_equal(stats.demo_sums[k, j, :, c], sums)
    np.testing.assert_array_equal(stats.counts.sum(), len(labels))


@pytest.mark.parametrize("label", [-1, 25])
def test_cluster_statistics_reject_a_label_out_of_range(label):
    rng = np.random.default_rng(7)
    data = stack_demonstrations(random_demos(rng, 2, 50, 2), 25)
    labels = np.zeros(len(data.points), dtype=np.intp)
    labels[17] = label
    with pytest.raises(ValueError, match="sample 17"):
        cluster_statistics(data, labels, 25)
