"""Where a job writes, checked before it does any work.

``reports/`` holds what the documented full commands produce, and only they write there by
default. Any other run (a smoke or quick run, a subset of methods, users, shapes or
placements, another seed...) writes to :func:`run_folder`, ``runs/<job>/<name>/`` (ignored by
git), unless ``--out`` says otherwise. The folder's name is made from the options that decide
the results, so rerunning the same command finds the same folder and resumes there.

Every output path is checked at the start, before data is loaded or a model fitted
(:func:`check_output_dir`, :func:`check_output_file`): a path that is a file, lies under a
file, or cannot be written is one line naming the flag, exit status 2.
"""

from __future__ import annotations

import contextlib
import hashlib
import re
import tempfile
from pathlib import Path

from experiments.errors import UsageError

#: The root of the run folders, relative to the current directory.
RUNS_DIR = Path("runs")


class OutputError(UsageError):
    """An output path that cannot be used; the message names the flag and the path."""


def run_folder(job: str, options: str) -> Path:
    """``runs/<job>/<readable options>-<8 hex digits>``: the same options, the same folder."""
    slug = re.sub(r"[^A-Za-z0-9.=+]+", "-", options).strip("-")[:60] or "run"
    digest = hashlib.sha1(options.encode()).hexdigest()[:8]
    return RUNS_DIR / job / f"{slug}-{digest}"


def _blocking_file(path: Path) -> Path | None:
    """The first existing ancestor of ``path`` (itself included) that is not a directory."""
    for candidate in (path, *path.parents):
        if candidate.exists():
            return None if candidate.is_dir() else candidate
    return None


def check_output_dir(path: Path, flag: str, given: Path | None = None) -> None:
    """Check that ``path`` is, or can be made, a directory this process can write in (it is
    not created: a run that stops at a later check leaves nothing behind). Messages name
    ``flag`` and ``given`` (what the user gave, default ``path``)."""
    given = path if given is None else given
    blocking = _blocking_file(path)
    if blocking == given:
        raise OutputError(f"{flag} {given}: is a file, not a directory")
    if blocking is not None:
        raise OutputError(f"{flag} {given}: {blocking} is a file, not a directory")
    # A real write is the only reliable test (root passes os.access; /proc, a full disk or a
    # read-only mount do not show in permissions): make the folders, write, undo both.
    created = [p for p in (path, *path.parents) if not p.exists()]
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise OutputError(f"{flag} {given}: cannot write there ({exc.strerror or exc})") from None
    finally:
        for folder in created:  # deepest first
            with contextlib.suppress(OSError):
                folder.rmdir()


def check_output_file(path: Path, flag: str) -> None:
    """Check ``path`` can be written: its directory is usable and it is not a directory."""
    if path.is_dir():
        raise OutputError(f"{flag} {path}: is a directory, not a file")
    check_output_dir(path.parent, flag, given=path)


def free_path(path: Path) -> Path:
    """``path`` if nothing is there, else the first free ``<stem>-2<suffix>``, ``-3``...: a
    run never overwrites a file an earlier run wrote."""
    if not path.exists():
        return path
    number = 2
    while (candidate := path.with_name(f"{path.stem}-{number}{path.suffix}")).exists():
        number += 1
    return candidate
