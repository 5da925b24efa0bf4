"""The linear operators of MC-Elmap, exactly as printed in the paper (Sec. III-B).

All are returned as ``scipy.sparse.csr_array`` of float64. For ``n`` samples (or nodes):

* :func:`tangent_matrix` ``T`` (n, n): first row zero, row i >= 1 is ``x_i - x_{i-1}``.
* :func:`laplacian_matrix` ``L`` (n, n): ``1/2 * [-2 2 0 ...]`` first row, ``1/2 * [1 -2 1]``
  interior rows, ``1/2 * [... 0 2 -2]`` last row.
* :func:`edge_matrix` ``E`` (n-1, n): row i is ``x_{i+1} - x_i`` (stretching energy).
* :func:`rib_matrix` ``R`` (n-2, n): row i is ``x_i - 2 x_{i+1} + x_{i+2}`` (bending energy).

``T`` and ``L`` are square so that a demonstration of T samples maps to T tangent / Laplacian
samples (eqs. DT, DL); ``E`` and ``R`` have one row per edge and per rib.
"""

from __future__ import annotations

import numbers

import numpy as np
import scipy.sparse as sp

from mcelmap.errors import MCElmapError


def _check_size(n: int, minimum: int, name: str) -> int:
    try:
        whole = int(n) if isinstance(n, numbers.Real) else None
    except (ValueError, OverflowError):  # NaN, inf
        whole = None
    if whole is None or whole != n or whole < minimum:
        raise MCElmapError(f"{name} needs an integer size of at least {minimum}, got {n!r}")
    return whole


def tangent_matrix(n: int) -> sp.csr_array:
    """Graph tangent ``T`` of shape (n, n); ``(T x)_0 = 0`` and ``(T x)_i = x_i - x_{i-1}``."""
    n = _check_size(n, 2, "tangent_matrix")
    main = np.ones(n)
    main[0] = 0.0
    return sp.diags_array([-np.ones(n - 1), main], offsets=[-1, 0], shape=(n, n), format="csr")


def laplacian_matrix(n: int) -> sp.csr_array:
    """Graph Laplacian ``L`` of shape (n, n) with the paper's boundary rows (n >= 3)."""
    n = _check_size(n, 3, "laplacian_matrix")
    lower = np.full(n - 1, 0.5)
    upper = np.full(n - 1, 0.5)
    upper[0] = 1.0  # first row 1/2 * [-2, 2]
    lower[-1] = 1.0  # last row 1/2 * [2, -2]
    main = -np.ones(n)
    return sp.diags_array([lower, main, upper], offsets=[-1, 0, 1], shape=(n, n), format="csr")


def edge_matrix(n: int) -> sp.csr_array:
    """Edge matrix ``E`` of shape (n-1, n): one row ``[-1, 1]`` per pair of adjacent nodes."""
    n = _check_size(n, 2, "edge_matrix")
    return sp.diags_array(
        [-np.ones(n - 1), np.ones(n - 1)], offsets=[0, 1], shape=(n - 1, n), format="csr"
    )


def rib_matrix(n: int) -> sp.csr_array:
    """Rib matrix ``R`` of shape (n-2, n): one row ``[1, -2, 1]`` per triple of adjacent nodes."""
    n = _check_size(n, 3, "rib_matrix")
    return sp.diags_array(
        [np.ones(n - 2), -2.0 * np.ones(n - 2), np.ones(n - 2)],
        offsets=[0, 1, 2],
        shape=(n - 2, n),
        format="csr",
    )
