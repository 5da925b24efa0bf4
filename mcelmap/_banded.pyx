# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
# cython: initializedcheck=False
"""Compiled kernel of the validated tuning (:mod:`mcelmap.validation`).

:func:`solve_pinned_ends` solves a batch of symmetric positive definite band systems of
half-bandwidth 2 (LAPACK's upper band storage) with the first and last unknowns pinned: a
banded Cholesky factorisation and two substitutions per system, O(M d) each. A system whose
matrix is not positive definite gets NaN in its solution.
"""

import numpy as np

from libc.math cimport NAN, sqrt


def solve_pinned_ends(
    const double[:, :, ::1] band,
    const double[:, :, ::1] rhs,
    const double[:, :, ::1] ends,
    double[:, :, ::1] out,
):
    """out[b] = argmin y' H_b y - 2 rhs[b]' y with y[0] = ends[b, 0], y[-1] = ends[b, 1].

    band (B, 3, M), rhs (B, M, d), ends (B, 2, d), out (B, M, d); M >= 3.
    """
    cdef Py_ssize_t n_batch = band.shape[0], m = band.shape[2], d = rhs.shape[2]
    cdef Py_ssize_t b, j, c, n = m - 2
    cdef bint definite
    cdef double z
    # Rows: the factor's super-diagonals u1, u2 and the reciprocal of its diagonal.
    cdef double[:, ::1] u = np.zeros((3, n))
    with nogil:
        for b in range(n_batch):
            # Factor the free block (nodes 1..M-2): U'U = H, U upper with diagonals u0, u1, u2.
            definite = True
            for j in range(n):
                u[2, j] = band[b, 0, j + 1] * u[0, j - 2] if j >= 2 else 0.0
                u[1, j] = (band[b, 1, j + 1] - u[1, j - 1] * u[2, j]) * u[0, j - 1] if j >= 1 else 0.0
                z = band[b, 2, j + 1] - u[1, j] * u[1, j] - u[2, j] * u[2, j]
                if not z > 0.0:
                    definite = False
                    break
                u[0, j] = 1.0 / sqrt(z)
            for c in range(d):
                out[b, 0, c] = ends[b, 0, c]
                out[b, m - 1, c] = ends[b, 1, c]
                if not definite:
                    for j in range(1, m - 1):
                        out[b, j, c] = NAN
                    continue
                # b - H y_fixed on the free nodes: only H[1, 0], H[2, 0], H[M-3, M-1] and
                # H[M-2, M-1] reach a pinned node.
                for j in range(n):
                    out[b, j + 1, c] = rhs[b, j + 1, c]
                out[b, 1, c] -= band[b, 1, 1] * ends[b, 0, c]
                out[b, m - 2, c] -= band[b, 1, m - 1] * ends[b, 1, c]
                if n >= 2:
                    out[b, 2, c] -= band[b, 0, 2] * ends[b, 0, c]
                    out[b, m - 3, c] -= band[b, 0, m - 1] * ends[b, 1, c]
                # Forward substitution U' z = b, then back substitution U x = z, in place.
                for j in range(n):
                    z = out[b, j + 1, c]
                    if j >= 1:
                        z = z - u[1, j] * out[b, j, c]
                    if j >= 2:
                        z = z - u[2, j] * out[b, j - 1, c]
                    out[b, j + 1, c] = z * u[0, j]
                for j in range(n - 1, -1, -1):
                    z = out[b, j + 1, c]
                    if j + 1 < n:
                        z = z - u[1, j + 1] * out[b, j + 2, c]
                    if j + 2 < n:
                        z = z - u[2, j + 2] * out[b, j + 3, c]
                    out[b, j + 1, c] = z * u[0, j]
