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

_ROOT = Path(__file__).resolve().parent.parent
#: What the digest covers, relative to the project root: directories (every .py, .pyx and .xml
#: file under them) and single files.
SOURCES = (
    "mcelmap",
    "envs",
    "assets",
    "experiments/data",
    "experiments/cli.py",
    "experiments/episodes.py",
    "experiments/executor.py",
    "experiments/rail.py",
    "experiments/letters.py",
    "experiments/lasa.py",
)
_SUFFIXES = frozenset({".py", ".pyx", ".xml"})


def _source_files(root: Path) -> list[Path]:
    files = []
    for entry in SOURCES:
        path = root / entry
        if path.is_dir():
            files += [p for p in path.rglob("*") if p.suffix in _SUFFIXES and p.is_file()]
        elif path.is_file():
            files.append(path)
    return sorted(files)


@functools.cache
def code_version() -> str:
    """``"<release>+<12 hex digits>"``, e.g. ``"0.1.0+3f2a9c01b7de"`` (see the module doc)."""
    digest = hashlib.sha256()
    for path in _source_files(_ROOT):
        digest.update(path.relative_to(_ROOT).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return f"{mcelmap.__version__}+{digest.hexdigest()[:12]}"
