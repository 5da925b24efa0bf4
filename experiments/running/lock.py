"""One writer per results folder: the ``.lock`` file a run holds, and the kind of job whose
rows a folder holds.

:class:`FolderLock` is an exclusive :func:`fcntl.flock` on ``<folder>/.lock``, a file that
says who holds it (pid, host, command, start time). The kernel releases the lock when its
holder ends, however it ends; the holder also removes the file when it lets go. So:

* a second job on the folder fails at once with one line naming the holder
  (:class:`FolderBusy`, exit status 2), or with ``wait`` waits until the holder is done;
* a ``.lock`` file left by a holder that died (``kill -9``, a power cut) is not held by
  anyone: it is taken over, with a warning naming the dead holder.

After taking the lock, the file is checked to still be the one at ``<folder>/.lock`` (a holder
that let go removes it; a job that opened the old file then locks a file no one else sees, and
tries again).

:func:`check_job_kind` keeps a folder's rows to one kind of job (``rail``, ``letter``,
``sweep``, ``lasa``): the kind is written to ``<folder>/.job`` when a run takes the folder, and
a job of another kind is refused (:class:`FolderOfAnotherJob`, exit status 2) while the
folder holds a ``results.csv``. A folder written before the marker existed is recognised by
its ``run.json``.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import fcntl
import json
import logging
import os
import socket
import time
from pathlib import Path

from experiments.errors import UsageError

log = logging.getLogger(__name__)

LOCK_NAME = ".lock"
KIND_NAME = ".job"
#: The kinds of job, each with its own results.
JOB_KINDS = ("rail", "letter", "sweep", "lasa", "generalise")
#: How often a waiting job looks at the lock again, s.
POLL_SECONDS = 0.2


class FolderBusy(UsageError):
    """Another live job holds the folder's lock."""


class FolderOfAnotherJob(UsageError):
    """The folder holds another kind of job's results."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _describe(holder: dict) -> str:
    """``pid 123 (python -m experiments.rail ...) since 10:02``"""
    started = holder.get("started_utc", "")
    try:
        since = datetime.datetime.fromisoformat(started).astimezone().strftime("%H:%M")
    except ValueError:
        since = started or "an unknown time"
    host = holder.get("host")
    where = f" on {host}" if host and host != socket.gethostname() else ""
    command = holder.get("command", "unknown command")
    return f"pid {holder.get('pid', '?')}{where} ({command}) since {since}"


def read_holder(path: Path) -> dict:
    """What a lock file says about its holder ({} if it says nothing readable)."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


class FolderLock:
    """The exclusive lock of ``folder`` (a context manager; see the module doc).

    Args:
        folder: the results folder (created if missing).
        command: the holder's command, as the lock file and a waiting job show it.
        label: how messages name the folder (default ``--out <folder>``).
        wait: wait for a holder instead of failing.
    """

    def __init__(self, folder: Path, command: str, label: str | None = None,
                 wait: bool = False) -> None:  # fmt: skip
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.command = command
        self.label = label or f"--out {self.folder}"
        self.wait = wait
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def _try_once(self) -> bool:
        """Take the lock if it is free (True), else False; the file checked to be current."""
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                return False
            raise
        try:
            current = os.stat(self.path)
        except FileNotFoundError:
            current = None
        if current is None or not os.path.samestat(current, os.fstat(fd)):
            os.close(fd)  # the holder let go and removed it: try the new file
            return self._try_once()
        self._fd = fd
        return True

    def acquire(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        said = False
        while not self._try_once():
            holder = read_holder(self.path)
            if not self.wait:
                raise FolderBusy(f"{self.label} is being written by {_describe(holder)}; wait "
                                 "for it or pass --wait")  # fmt: skip
            if not said:
                log.warning("%s is being written by %s: waiting for it to finish", self.label,
                            _describe(holder))  # fmt: skip
                said = True
            time.sleep(POLL_SECONDS)
        stale = read_holder(self.path)
        if stale and not (stale.get("host") == socket.gethostname()
                          and stale.get("pid") == os.getpid()):  # fmt: skip
            here = stale.get("host") == socket.gethostname()
            gone = ("that process is gone" if here and not _alive(int(stale.get("pid") or 0))
                    else "it no longer holds the lock")  # fmt: skip
            log.warning("%s: took over the lock left by %s (%s)", self.label, _describe(stale),
                        gone)  # fmt: skip
        record = {"pid": os.getpid(), "host": socket.gethostname(), "command": self.command,
                  "started_utc": datetime.datetime.now(datetime.UTC).isoformat(
                      timespec="seconds")}  # fmt: skip
        data = (json.dumps(record) + "\n").encode()
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, data, 0)

    def release(self) -> None:
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        with contextlib.suppress(OSError):
            self.path.unlink()  # before letting go: no one locks a file that is going away
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)

    def __enter__(self) -> FolderLock:
        self.acquire()
        return self

    def __exit__(self, *exc_info) -> None:
        self.release()


def _results_files(folder: Path) -> list[Path]:
    return [p for p in (folder / "results.csv", *folder.glob("*/results.csv")) if p.is_file()]


def recorded_kind(folder: Path) -> str | None:
    """The kind of job whose rows ``folder`` holds: its ``.job`` marker, else what its
    ``run.json`` says (a folder from before the marker), else None."""
    marker = folder / KIND_NAME
    with contextlib.suppress(OSError):
        kind = marker.read_text(encoding="utf-8").strip()
        if kind in JOB_KINDS:
            return kind
    info = read_holder(folder / "run.json")  # the same: a JSON object or {}
    if info.get("job_kind") in JOB_KINDS:
        return info["job_kind"]
    kind = _command_kind(str(info.get("command", "")))
    if kind is None:  # LASA keeps its run.json in each part's folder
        parts = (_command_kind(str(read_holder(p).get("command", "")))
                 for p in sorted(folder.glob("*/run.json")))  # fmt: skip
        kind = "lasa" if "lasa" in parts else None
    return kind


def _command_kind(command: str) -> str | None:
    """The kind of job a recorded command ran (``python -m experiments.<job>`` or ``mcelmap
    <job>``; ``rail --letter`` is a letter job)."""
    words = command.split()
    for job in ("sweep", "lasa", "generalise", "rail"):
        if f"experiments.{job}" in words or job in words[1:2]:
            return "letter" if job == "rail" and "--letter" in words else job
    return None


def check_job_kind(folder: Path, kind: str, label: str | None = None) -> None:
    """Refuse (:class:`FolderOfAnotherJob`) a ``kind`` job in a folder holding another kind's
    results; else mark the folder as ``kind``'s."""
    if kind not in JOB_KINDS:
        raise ValueError(f"unknown job kind {kind!r}")
    label = label or f"--out {folder}"
    found = recorded_kind(folder)
    results = _results_files(folder)
    if found is not None and found != kind and results:
        raise FolderOfAnotherJob(
            f"{label} holds the results of a {found} job ({results[0]}), not of a {kind} job: "
            "give this job another --out (one folder, one kind of job)"
        )
    if found != kind or not (folder / KIND_NAME).exists():
        (folder / KIND_NAME).write_text(kind + "\n", encoding="utf-8")
