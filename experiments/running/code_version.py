"""The version of the code that computes a result, so that results of other code are told apart.

A row of a results table records :func:`code_version`; a rerun skips only the episodes whose
rows came from the same code. The version is the package's release plus a digest of the
source files that decide what a row holds: the method (``mcelmap``), the simulation (``envs``
and the MJCF ``assets``) and the jobs that plan the episodes and fill the rows (the job
modules and ``experiments/data``). Reports, figures and benchmarks are left out: changing how
results are shown does not make them stale. The digest is of the files' bytes, so it is the
same for a git checkout and an installed copy of the same code.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import mcelmap

#: What the digest covers: (label, path relative to its package) for the method, the
#: simulation, its MJCF files and the modules of the jobs that fill the rows.
_EXPERIMENT_SOURCES = ("data", "protocols", "running", "cli.py", "rail.py", "lasa.py")
_SUFFIXES = frozenset({".py", ".pyx", ".xml"})


def _roots() -> list[tuple[str, Path]]:
    """(label, file or directory) of every source the digest covers, located through the
    imported packages, so a checkout and an installed wheel give the same labels."""
    import envs
    import experiments
    from envs.robot import ASSETS_DIR

    experiments_dir = Path(experiments.__file__).resolve().parent
    return [
        ("mcelmap", Path(mcelmap.__file__).resolve().parent),
        ("envs", Path(envs.__file__).resolve().parent),
        ("assets", ASSETS_DIR),
        *((f"experiments/{name}", experiments_dir / name) for name in _EXPERIMENT_SOURCES),
    ]


def _source_files() -> list[tuple[str, Path]]:
    files = []
    for label, root in _roots():
        if root.is_file():
            files.append((label, root))
            continue
        for path in root.rglob("*"):
            inside = path.relative_to(root)
            # An installed envs/ holds the assets too: they are counted once, as assets/.
            if path.suffix in _SUFFIXES and path.is_file() and inside.parts[0] != "assets":
                files.append((f"{label}/{inside.as_posix()}", path))
    return sorted(files)


@functools.cache
def code_version() -> str:
    """``"<release>+<12 hex digits>"``, e.g. ``"0.1.0+3f2a9c01b7de"`` (see the module doc)."""
    digest = hashlib.sha256()
    for label, path in _source_files():
        digest.update(label.encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return f"{mcelmap.__version__}+{digest.hexdigest()[:12]}"
