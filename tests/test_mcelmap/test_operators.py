import numpy as np
import pytest

from mcelmap import MCElmapError, edge_matrix, laplacian_matrix, rib_matrix, tangent_matrix
from mcelmap.demonstrations import stack_demonstrations
from mcelmap.problem import NodeOperators, band_from_sparse, band_matvec, band_to_sparse


def test_tangent_matches_paper():
    expected = np.array([[0, 0, 0, 0], [-1, 1, 0, 0], [0, -1, 1, 0], [0, 0, -1, 1]])
    np.testing.assert_array_equal(tangent_matrix(4).toarray(), expected)


def test_laplacian_matches_paper():
    expected = 0.5 * np.array(
        [
            [-2, 2, 0, 0, 0],
            [1, -2, 1, 0, 0],
            [0, 1, -2, 1, 0],
            [0, 0, 1, -2, 1],
            [0, 0, 0, 2, -2],
        ]
    )
    np.testing.assert_array_equal(laplacian_matrix(5).toarray(), expected)


def test_edges_and_ribs_match_paper():
    np.testing.assert_array_equal(
        edge_matrix(4).toarray(), [[-1, 1, 0, 0], [0, -1, 1, 0], [0, 0, -1, 1]]
    )
    np.testing.assert_array_equal(
        rib_matrix(5).toarray(), [[1, -2, 1, 0, 0], [0, 1, -2, 1, 0], [0, 0, 1, -2, 1]]
    )


@pytest.mark.parametrize("n", [3, 4, 7, 50])
def test_shapes_and_sparsity(n):
    assert tangent_matrix(n).shape == (n, n) and tangent_matrix(n).nnz == 2 * (n - 1)
    assert laplacian_matrix(n).shape == (n, n) and laplacian_matrix(n).nnz == 3 * n - 2
    assert edge_matrix(n).shape == (n - 1, n)
    assert rib_matrix(n).shape == (n - 2, n)


@pytest.mark.parametrize("bad", [1, 2.5, -3])
def test_bad_sizes_raise(bad):
    with pytest.raises(MCElmapError):
        laplacian_matrix(bad)


@pytest.mark.parametrize("n", [3, 5, 12])
def test_band_forms_equal_sparse_products(n):
    rng = np.random.default_rng(n)
    ops = NodeOperators(n)
    weights = rng.random(n)
    x = rng.standard_normal((n, 2))
    stacked = rng.standard_normal((3, n, 2))
    bands, images, transposed = (
        ops.gram_bands(weights),
        ops.apply(x),
        ops.apply_transpose(stacked),
    )
    for k, a in enumerate(ops.matrices):
        dense = a.T.toarray() @ np.diag(weights) @ a.toarray()
        np.testing.assert_allclose(band_to_sparse(bands[k]).toarray(), dense)
        np.testing.assert_allclose(images[k], a @ x)
        np.testing.assert_allclose(transposed[k], a.T @ stacked[k])
        # One coordinate alone gives the same as its slice of all three.
        np.testing.assert_array_equal(ops.gram_bands(weights, (k,))[0], bands[k])
        np.testing.assert_array_equal(ops.apply(x, (k,))[0], images[k])
        np.testing.assert_array_equal(
            ops.apply_transpose(stacked[k : k + 1], (k,))[0], transposed[k]
        )
    np.testing.assert_allclose(
        band_to_sparse(ops.stretch_band).toarray(), (ops.edge.T @ ops.edge).toarray()
    )
    np.testing.assert_allclose(
        band_to_sparse(ops.bend_band).toarray(), (ops.rib.T @ ops.rib).toarray()
    )
    x = rng.standard_normal((n, 3))
    band = band_from_sparse(band_to_sparse(ops.bend_band))
    np.testing.assert_array_equal(band, ops.bend_band)
    np.testing.assert_allclose(band_matvec(band, x), band_to_sparse(band) @ x)


@pytest.mark.parametrize("scale", ["as-printed", "per-node"])
def test_stacked_coordinates_are_each_demonstrations_own_products(scale):
    """One block-diagonal product over the concatenation gives, to the bit, each
    demonstration's own T and L products, scaled by its own h and h**2."""
    rng = np.random.default_rng(9)
    demos = [rng.standard_normal((n, 3)) for n in (40, 7, 123)]
    data = stack_demonstrations(demos, 25, scale)
    start = 0
    for demo in demos:
        n = len(demo)
        h = (n - 1) / 24 if scale == "per-node" else 1.0
        block = data.coordinates[:, start : start + n]
        np.testing.assert_array_equal(block[0], demo)
        np.testing.assert_array_equal(block[1], h * (tangent_matrix(n) @ demo))
        np.testing.assert_array_equal(block[2], h**2 * (laplacian_matrix(n) @ demo))
        start += n
    np.testing.assert_array_equal(data.demo_index, np.repeat([0, 1, 2], [40, 7, 123]))
