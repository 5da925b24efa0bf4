"""Validation of demonstrations and their concatenation in the three coordinates.

A demonstration is an array of shape (T_i, d): T_i >= 3 time-aligned samples of a d-dimensional
point (d >= 1). Lengths may differ between demonstrations; d may not.

The paper transforms each demonstration with the tangent and Laplacian operators of its own
length (eqs. DT, DL) and concatenates the results (``g``, ``g_T``, ``g_L``). When a
demonstration has many more samples than the map has nodes, its differential coordinates are
in "per sample" units: a tangent at 1000 samples is about ten times smaller than the tangent
of a 100-node map along the same curve, and a Laplacian about a hundred times smaller.
``coordinate_scale`` chooses how to treat this:

* ``"as-printed"`` (default): the paper's equations literally, no rescaling.
* ``"per-node"``: the tangent of demonstration i is multiplied by h_i = (T_i - 1) / (M - 1)
  and its Laplacian by h_i**2, so that a demonstration and a map tracing the same curve at
  the same speed have equal differential coordinates.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np
import scipy.sparse as sp

from mcelmap.errors import DemonstrationError, MCElmapError
from mcelmap.operators import laplacian_matrix, tangent_matrix

CoordinateScale = Literal["as-printed", "per-node"]
COORDINATE_SCALES: tuple[str, ...] = ("as-printed", "per-node")
MIN_SAMPLES = 3
#: Largest |coordinate| accepted. The fit squares coordinates and multiplies them by cluster
#: sizes: its largest intermediate values, the approximation residuals, are about
#: (P max|x|)^2 M d for P samples, M nodes and d dimensions, finite (below 1.8e308) while
#: max|x| < 1.3e154 / (P sqrt(M d)). 1e100 keeps them finite for any P sqrt(M d) up to 1e54;
#: at 1e200 a single squared distance overflows and the map came out all NaN.
MAX_ABS_COORDINATE = 1e100


def real_array(
    value: object, what: str, error: type[MCElmapError] = DemonstrationError
) -> np.ndarray:
    """``value`` as a new float64 array if it holds real numbers (integer or floating dtype),
    else ``error`` naming ``what``.

    Refused: complex values (a cast would drop the imaginary part), object arrays (a mix of
    anything: ``None`` would become NaN, a string a number), strings (``"1.5"`` would be
    parsed), booleans, and sequences that make no array (ragged).  A real array is copied
    as ``np.array(value, dtype=np.float64)`` would, bit for bit.
    """
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise error(f"{what} is not a numeric array: {exc}") from None
    if raw.dtype.kind not in "iuf":
        kind = {"c": "complex", "O": "object", "U": "string", "S": "bytes", "b": "boolean"}
        found = kind.get(raw.dtype.kind, str(raw.dtype))
        raise error(
            f"{what} is not a numeric array of real numbers (integer or floating): got "
            f"{found} values (dtype {raw.dtype})"
        )
    return np.array(raw, dtype=np.float64)


def validate_demonstrations(demos: Sequence[np.ndarray] | np.ndarray) -> list[np.ndarray]:
    """Check demonstrations and return them as a list of float64 arrays of shape (T_i, d).

    A single 2-D array is taken as one demonstration; a 3-D array (N, T, d) as N of them;
    a 1-D demonstration of shape (T,) as (T, 1).

    Raises
    ------
    DemonstrationError
        No demonstrations, a non-numeric one (complex, object, string or boolean values
        included: :func:`real_array`) or a mis-shaped one, mismatched d, fewer than 3
        samples, NaN / inf values, or values beyond +-``MAX_ABS_COORDINATE`` (1e100), whose
        squares the fit cannot represent (the message names the demonstration and sample).
    """
    demos = _demonstration_list(demos)
    out: list[np.ndarray] = []
    for i, demo in enumerate(demos):
        out.append(_checked_demonstration(i, demo, out[0].shape[1] if out else None))
    return out


def _demonstration_list(demos: Sequence[np.ndarray] | np.ndarray) -> list:
    """The demonstrations as a non-empty list (of arrays not yet checked)."""
    if isinstance(demos, np.ndarray):
        if demos.ndim == 2:
            demos = [demos]
        elif demos.ndim == 3:
            demos = list(demos)
        else:
            raise DemonstrationError(
                f"demonstrations as one array must be 2-D (T, d) or 3-D (N, T, d), "
                f"got shape {demos.shape}"
            )
    try:
        demos = list(demos)
    except TypeError as exc:
        raise DemonstrationError(
            f"demonstrations must be a sequence of (T_i, d) arrays, got {type(demos).__name__}"
        ) from exc
    if not demos:
        raise DemonstrationError("no demonstrations given: pass at least one (T, d) array")
    return demos


def _checked_demonstration(i: int, demo: object, n_dims: int | None) -> np.ndarray:
    """Demonstration ``i`` as a float64 (T, d) array, d = ``n_dims`` (that of demonstration
    0; None for demonstration 0 itself), else :class:`DemonstrationError`."""
    arr = real_array(demo, f"demonstration {i}")
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] < 1:
        raise DemonstrationError(f"demonstration {i} must have shape (T, d), got shape {arr.shape}")
    if arr.shape[0] < MIN_SAMPLES:
        raise DemonstrationError(
            f"demonstration {i} has {arr.shape[0]} samples; at least {MIN_SAMPLES} are "
            f"needed for its Laplacian"
        )
    if n_dims is not None and arr.shape[1] != n_dims:
        raise DemonstrationError(
            f"demonstration {i} has dimension {arr.shape[1]} but demonstration 0 has {n_dims}"
        )
    bad = ~np.isfinite(arr)
    if bad.any():
        sample, dim = np.argwhere(bad)[0]
        raise DemonstrationError(
            f"demonstration {i} has a non-finite value ({arr[sample, dim]}) at sample "
            f"{sample}, dimension {dim}; {int(bad.sum())} such values in all"
        )
    huge = np.abs(arr) > MAX_ABS_COORDINATE
    if huge.any():
        sample, dim = np.argwhere(huge)[0]
        raise DemonstrationError(
            f"demonstration {i} has a value of {arr[sample, dim]:.3g} at sample {sample}, "
            f"dimension {dim}, beyond +-{MAX_ABS_COORDINATE:.0e}: the fit's sums of squared "
            f"coordinates would overflow float64; express the data in larger units"
        )
    return arr


@dataclass(frozen=True)
class DemonstrationSet:
    """Demonstrations concatenated in Cartesian, tangent and Laplacian coordinates.

    Attributes
    ----------
    coordinates:
        (3, P, d): ``g``, ``g_T`` and ``g_L`` of the paper, P = sum of T_i.
    demo_index:
        (P,) index of the demonstration each sample belongs to.
    lengths:
        T_i of each demonstration.
    """

    coordinates: np.ndarray
    demo_index: np.ndarray
    lengths: tuple[int, ...]

    @property
    def points(self) -> np.ndarray:
        """(P, d) the Cartesian samples ``g``."""
        return self.coordinates[0]

    @property
    def n_demos(self) -> int:
        return len(self.lengths)

    @property
    def n_dims(self) -> int:
        return self.coordinates.shape[2]


@lru_cache(maxsize=8)
def _differential_operators(lengths: tuple[int, ...]):
    """T and L of demonstrations of these lengths, each block-diagonal over their
    concatenation (sparse, shared: never modified in place). One product over all samples
    computes every row as each demonstration's own operator would, in a fraction of the time
    of one product per demonstration."""
    return (
        sp.block_diag([tangent_matrix(n) for n in lengths], format="csr"),
        sp.block_diag([laplacian_matrix(n) for n in lengths], format="csr"),
    )


def stack_demonstrations(
    demos: Sequence[np.ndarray], n_nodes: int, coordinate_scale: CoordinateScale = "as-printed"
) -> DemonstrationSet:
    """Transform validated demonstrations into the three coordinates and concatenate them.

    ``n_nodes`` (M) is used only by ``coordinate_scale="per-node"`` (see module docstring).
    """
    if coordinate_scale not in COORDINATE_SCALES:
        raise DemonstrationError(
            f"coordinate_scale must be one of {COORDINATE_SCALES}, got {coordinate_scale!r}"
        )
    lengths = tuple(demo.shape[0] for demo in demos)
    points = np.concatenate(demos)
    tangent, laplacian = _differential_operators(lengths)
    coordinates = np.stack([points, tangent @ points, laplacian @ points])
    if coordinate_scale == "per-node":
        scales = [(n - 1) / (n_nodes - 1) for n in lengths]
        coordinates[1] *= np.repeat(scales, lengths)[:, None]
        coordinates[2] *= np.repeat([h**2 for h in scales], lengths)[:, None]
    return DemonstrationSet(
        coordinates=coordinates,
        demo_index=np.repeat(np.arange(len(demos)), lengths),
        lengths=lengths,
    )


def resample(curve: np.ndarray, n: int) -> np.ndarray:
    """Resample a (T, d) curve to (n, d) by linear interpolation over normalised sample index."""
    src, dst = _unit_grid(curve.shape[0]), _unit_grid(n)
    return np.stack([np.interp(dst, src, curve[:, k]) for k in range(curve.shape[1])], axis=1)


@lru_cache(maxsize=32)
def _unit_grid(n: int) -> np.ndarray:
    """``np.linspace(0, 1, n)``, read-only and shared (a fit resamples every demonstration
    onto the same two grids)."""
    grid = np.linspace(0.0, 1.0, n)
    grid.flags.writeable = False
    return grid
