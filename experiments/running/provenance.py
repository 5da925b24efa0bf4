"""Where a result came from: ``run.json`` beside every report.

:func:`provenance` says what ran (the command as the user typed it, the code version, the git
commit when the code is a git checkout, else the installed package's version), with what (the
versions of the packages that decide the numbers), where (the machine) and when (UTC).
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import shlex
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import mcelmap
from experiments.running.code_version import code_version
from experiments.running.files import write_text_atomically

#: The distributions whose versions are recorded.
PACKAGES = ("numpy", "scipy", "clarabel", "mujoco", "dm-control", "mink", "rerun-sdk", "pandas")
_ROOT = Path(__file__).resolve().parent.parent


def command_line(job: str, argv: list[str] | tuple[str, ...]) -> str:
    """The command as typed: ``mcelmap <job> ...`` when run through the console command, else
    ``python -m experiments.<job> ...``; ``argv`` are the job's own arguments (so a job called
    from Python, e.g. by the tests, records its arguments, not the caller's)."""
    via_console = Path(sys.argv[0]).name == "mcelmap"
    program = ["mcelmap", job] if via_console else ["python", "-m", f"experiments.{job}"]
    return shlex.join([*program, *argv])


def _git_commit() -> str | None:
    """``<sha>`` or ``<sha>+dirty`` of the checkout the code runs from; None if it is not
    one (an installed wheel) or git is missing."""
    if not (_ROOT / ".git").exists():
        return None
    try:
        sha = subprocess.run(["git", "-C", str(_ROOT), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run(["git", "-C", str(_ROOT), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return sha + ("+dirty" if dirty else "")


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def provenance(job: str, argv: list[str] | tuple[str, ...], **details) -> dict:
    """The record of one run of ``job`` with arguments ``argv``; ``details`` (elapsed time,
    processes, counts...) are added as given."""
    return {
        "command": command_line(job, argv),
        "cwd": os.getcwd(),
        "code_version": code_version(),
        "git_commit": _git_commit(),
        "mcelmap_version": mcelmap.__version__,
        "python": platform.python_version(),
        "packages": {name: _version(name) for name in PACKAGES},
        "machine": {
            "node": platform.node(),
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
        },
        "date_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        **details,
    }


def write_run_info(folder: Path, job: str, argv, **details) -> dict:
    """Write ``folder/run.json`` (:func:`provenance`) atomically; the record."""
    record = provenance(job, argv, **details)
    write_text_atomically(folder / "run.json", json.dumps(record, indent=1, default=str) + "\n")
    return record
