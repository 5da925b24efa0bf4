"""MCCB's published LASA results (Ravichandar et al., ICRA 2019), as extracted to
``../shared/data/mccb/`` (see its README for the provenance and the caveats).

The directory holds ``lasa_curves.npz`` (per shape: ``<Shape>/demos``, the 7 preprocessed
demonstrations (7, 100, 2) in mm; ``<Shape>/mccb``, their MCCB reproduction of each
demonstration, pinned to its first and last samples; ``<Shape>/weights_lap_grad_pos``) and
``lasa_metrics.csv`` (``shape, method, metric, demo, value``, one row per demonstration).

:func:`resolve_reference_dir` picks the directory: the ``--mccb-dir`` flag, else
``$MCELMAP_MCCB_DIR``, else ``../shared/data/mccb`` relative to the current directory.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ENV_VAR = "MCELMAP_MCCB_DIR"
DEFAULT_DIR = Path("../shared/data/mccb")
CURVES_FILE = "lasa_curves.npz"
METRICS_FILE = "lasa_metrics.csv"
#: Their name for MCCB in ``lasa_metrics.csv`` (the other methods are MCCB's cost with fixed
#: weights: ``position-only``, ``tangent-only``, ``laplace-only``, ``uniform weighting``).
PUBLISHED_METHOD = "optimal weighting"


class ReferenceNotFoundError(FileNotFoundError):
    """The MCCB reference directory, or one of its files, is missing or unreadable."""


def resolve_reference_dir(flag: str | Path | None = None) -> Path:
    """The reference directory: ``flag``, else ``$MCELMAP_MCCB_DIR``, else :data:`DEFAULT_DIR`.

    Raises :class:`ReferenceNotFoundError` (a one-line message naming the path and where it
    came from) if the directory or one of its two files is missing.
    """
    if flag is not None and str(flag) != "":
        path, source = Path(flag).expanduser(), "--mccb-dir"
    elif os.environ.get(ENV_VAR, ""):
        path, source = Path(os.environ[ENV_VAR]).expanduser(), ENV_VAR
    else:
        path, source = DEFAULT_DIR, f"the default (no --mccb-dir, {ENV_VAR} unset)"
    if not path.is_dir():
        raise ReferenceNotFoundError(
            f"MCCB reference directory {path} ({source}) does not exist; it must hold "
            f"{CURVES_FILE} and {METRICS_FILE} (set --mccb-dir or {ENV_VAR})"
        )
    missing = [name for name in (CURVES_FILE, METRICS_FILE) if not (path / name).is_file()]
    if missing:
        raise ReferenceNotFoundError(
            f"MCCB reference directory {path} ({source}) has no {' or '.join(missing)}"
        )
    return path


@dataclass(frozen=True)
class ShapeReference:
    """One shape of MCCB's published results.

    Attributes
    ----------
    demos : (7, 100, 2) their preprocessed demonstrations (mm).
    reproductions : (7, 100, 2) their MCCB reproduction of each demonstration (mm).
    weights : (3,) their MCCB weights, reordered to (position, gradient, Laplacian).
    published : metric name (``SSE``, ``DTWD``, ``FD``, ...) -> (7,) values per demonstration.
    """

    name: str
    demos: np.ndarray
    reproductions: np.ndarray
    weights: np.ndarray
    published: dict[str, np.ndarray]


def load_reference(directory: Path, shapes: tuple[str, ...]) -> dict[str, ShapeReference]:
    """The published MCCB results of ``shapes`` from ``directory`` (see the module docstring).

    Raises :class:`ReferenceNotFoundError` naming the file and key for a shape or a metric
    that the files lack.
    """
    published: dict[tuple[str, str], dict[int, float]] = {}
    metrics_path = directory / METRICS_FILE
    try:
        with open(metrics_path, newline="") as handle:
            for row in csv.DictReader(handle):
                if row["method"] == PUBLISHED_METHOD:
                    key = (row["shape"], row["metric"])
                    published.setdefault(key, {})[int(row["demo"])] = float(row["value"])
    except (OSError, KeyError, ValueError) as exc:
        raise ReferenceNotFoundError(f"{metrics_path}: unreadable ({exc})") from exc
    curves_path = directory / CURVES_FILE
    out = {}
    try:
        with np.load(curves_path) as curves:
            for shape in shapes:
                keys = (f"{shape}/demos", f"{shape}/mccb", f"{shape}/weights_lap_grad_pos")
                absent = [k for k in keys if k not in curves.files]
                if absent:
                    raise ReferenceNotFoundError(f"{curves_path} has no {absent[0]!r}")
                demos, reproductions, weights = (np.asarray(curves[k], np.float64) for k in keys)
                values = {}
                for (name, metric), per_demo in published.items():
                    if name == shape:
                        values[metric] = np.array([per_demo[i] for i in sorted(per_demo)])
                if not values:
                    raise ReferenceNotFoundError(
                        f"{metrics_path} has no {PUBLISHED_METHOD!r} rows for shape {shape!r}"
                    )
                out[shape] = ShapeReference(shape, demos, reproductions, weights[::-1], values)
    except (OSError, ValueError) as exc:
        raise ReferenceNotFoundError(f"{curves_path}: unreadable ({exc})") from exc
    return out
