"""The run layer: what every job does with its results folder, written once.

A job (RAIL, letters, sweep, LASA) plans its work as items, each with the results keys of the
rows it will produce, and hands them to a :class:`Run`. The run owns what a job must never get
wrong:

* **Skip what is done.** :meth:`Run.pending` gives the items with a key whose row is missing or
  a crash (the same code's finished rows are skipped; ``force`` reruns everything) and logs
  how many were skipped.
* **Each result at once.** :meth:`Run.execute` runs the pending items on an executor (the
  local process pool, :func:`experiments.running.executor.local_executor`, or a Ray cluster,
  :func:`experiments.running.ray_executor.ray_executor`); each result's rows are appended to
  ``results.csv`` as it arrives.
* **Crash rows, one convention.** An item whose worker raised or died gives its keys' rows
  with ``crashed`` True and the reason, ``"crashed: <reason>"``, in the job's reason column
  (:func:`crash_reason`); a rerun runs them again.
* **Interrupts keep everything.** On Ctrl-C or SIGTERM every finished row is saved, the
  command that resumes is printed, and :class:`RunInterrupted` is raised (exit status
  :data:`INTERRUPT_EXIT_STATUS`, through :func:`experiments.cli.job_main`).
* **Versions.** :meth:`Run.finish` drops the rows of other code versions when asked, saves the
  table in the job's order and returns the rows of this code version, the ones a report shows.
* **One writer per folder.** A run is a context manager: ``with run:`` takes the folder's
  lock (:class:`experiments.running.lock.FolderLock`; a second job fails in one line naming
  the holder, or waits with ``wait``) and checks the folder holds no other kind of job's
  results (:func:`experiments.running.lock.check_job_kind`), then reads the table; the lock is
  held for the whole run (planning, episodes, report) and let go however it ends.
* **True messages in every phase.** Inside ``with run:``, Ctrl-C or SIGTERM while planning,
  running the episodes or writing the report is a :class:`RunInterrupted` saying what is kept
  and what to run next; a full disk (``ENOSPC``, ``EDQUOT``, ``EROFS``) is
  :class:`OutputFull`, one line naming the path, saying every row written before is kept, and
  the command that resumes.
* **Provenance.** :meth:`Run.write_info` writes ``run.json`` (command, code version, machine,
  the run's counts and times). A rerun that ran nothing keeps the counts and times of the run
  that computed the rows (``computed_by``, :meth:`Run.computing_run`), and says so.
"""

from __future__ import annotations

import datetime
import errno
import json
import logging
import signal
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from pathlib import Path

from experiments.errors import JobError
from experiments.recording.selection import EpisodeSelection
from experiments.running.code_version import code_version
from experiments.running.executor import INTERRUPT_EXIT_STATUS, Executor, Interrupted
from experiments.running.lock import FolderLock, check_job_kind
from experiments.running.provenance import command_line, write_run_info
from experiments.running.results import ResultsTable

log = logging.getLogger(__name__)

#: The column that marks a crash row, and the prefix of its reason.
CRASH_COLUMN = "crashed"
CRASH_PREFIX = "crashed: "


def crash_reason(reason: str) -> str:
    """The reason cell of a crash row: ``"crashed: <reason>"``."""
    return f"{CRASH_PREFIX}{reason}"


def is_crash(row: dict[str, str]) -> bool:
    """Whether a results row records a crash (a rerun runs its item again)."""
    return row.get(CRASH_COLUMN) == "True"


@dataclass(frozen=True)
class RunOptions:
    """How a run is carried out, as opposed to what it computes (its protocol): where it
    writes, what it captures, how many workers, whether it reruns what is done.

    ``record`` is the Rerun recording (``.rrd``) to write, ``video`` the folder of MP4s, and
    ``record_episodes`` which episodes both capture (None: every one run); ``argv`` are the
    job's arguments (the resume command and the provenance repeat them).
    """

    out: Path
    data_dir: Path | None = None
    record: Path | None = None
    video: Path | None = None
    record_episodes: EpisodeSelection | None = None
    jobs: int = 1
    force: bool = False
    drop_other_versions: bool = False
    argv: tuple[str, ...] = ()
    wait: bool = False
    fit_timeout: float | None = None
    episode_timeout: float | None = None


class RunInterrupted(Exception):
    """A run stopped by Ctrl-C or SIGTERM after saving every finished row; the message says
    how many and how to resume. The job exits with :data:`INTERRUPT_EXIT_STATUS`."""

    exit_status = INTERRUPT_EXIT_STATUS


class OutputFull(JobError):
    """A write under the run's folder or recording failed for want of space (or a read-only
    mount); the message names the path and the command that resumes."""

    exit_status = 1


#: The errors of a full disk, a full quota and a read-only file system.
FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)


class _Terminated(KeyboardInterrupt):
    """SIGTERM inside a run, handled as Ctrl-C is."""


def _raise_terminated(_signum, _frame) -> None:
    raise _Terminated("SIGTERM")


def tag_path(function: Callable, path: Path | None) -> Callable:
    """``function``, its ``OSError`` naming ``path`` when it names no file (a write to an open
    file, e.g. a recording): so a full disk's message says where."""

    def tagged(*args, **kwargs):
        try:
            return function(*args, **kwargs)
        except OSError as exc:
            if exc.filename is None and path is not None:
                exc.filename = str(path)
            raise

    return tagged


def capture_note(options: RunOptions, specs: Sequence, todo: Sequence[int], out: Path) -> None:
    """Say in one line (a warning) when episodes chosen for ``--record``/``--video`` were
    skipped as done: they are not captured; how to capture them."""
    flags = " and ".join(f for f, v in (("--record", options.record),
                                        ("--video", options.video)) if v is not None)  # fmt: skip
    if not flags:
        return
    running = set(todo)
    chosen = [i for i, spec in enumerate(specs) if spec.record or spec.video]
    skipped = [i for i in chosen if i not in running]
    if not skipped:
        return
    how = ("rerun with --force to run them again and capture them (--force reruns every "
           "episode planned; with --record-episodes SELECTION --force only the selection is "
           "captured)")  # fmt: skip
    if len(skipped) == len(chosen):
        log.warning("%s: the %d episodes to capture are already done in %s and were skipped, so "
                    "nothing was captured; %s", flags, len(chosen), out, how)  # fmt: skip
    else:
        log.warning("%s: %d of the %d episodes to capture are already done in %s and were "
                    "skipped, so they were not captured; %s", flags, len(skipped), len(chosen),
                    out, how)  # fmt: skip


class Run:
    """One job's run into one results table (see the module doc).

    Args:
        table: the results table (``results.csv`` of the output folder).
        order: the sort key of the saved rows.
        resume_command: the command that resumes this run (printed after an interrupt).
        noun: what the items are, in messages ("episodes", "shapes").
        force: rerun items whose rows are done.
        drop_other_versions: remove the rows of other code versions when finishing.
        versions: the code versions of the rows this run makes (default: this package's,
            :func:`experiments.running.code_version.code_version`; each protocol with plug-ins
            has its own, and a sweep's protocols may differ).
        kind: the job's kind (``rail``, ``letter``, ``sweep``, ``lasa``): a folder holding
            another kind's results is refused. None: not checked.
        folder: the folder locked (default: the table's).
        wait: wait for another job holding the folder instead of failing.
    """

    def __init__(
        self,
        table: ResultsTable,
        order: Callable[[dict[str, str]], tuple],
        resume_command: str,
        noun: str = "episodes",
        force: bool = False,
        drop_other_versions: bool = False,
        versions: Collection[str] = (),
        kind: str | None = None,
        folder: Path | None = None,
        wait: bool = False,
    ) -> None:
        self.table = table
        self.order = order
        self.resume_command = resume_command
        self.noun = noun
        self.force = force
        self.drop_other_versions = drop_other_versions
        self.versions = frozenset(versions) or frozenset({code_version()})
        #: How many items :meth:`execute` ran, and the wall time it took (s).
        self.ran = 0
        self.seconds = 0.0
        self.kind = kind
        self.folder = Path(folder) if folder is not None else table.path.parent
        #: "planning", "episodes" or "reporting": what an interrupt stops.
        self.phase = "planning"
        self.lock = FolderLock(self.folder, resume_command, wait=wait)
        self._sigterm = None
        self._computing: dict[Path, dict] = {}

    @property
    def version(self) -> str:
        """The code version of this run's rows, for a run whose rows have one (not a sweep
        over protocols with different plug-ins: :attr:`versions`)."""
        if len(self.versions) != 1:
            raise ValueError(f"this run's rows have {len(self.versions)} code versions")
        return next(iter(self.versions))

    def __enter__(self) -> Run:
        """Take the folder's lock, check the folder's job kind, read the table."""
        try:
            self.lock.acquire()
        except KeyboardInterrupt:  # while waiting for another job (--wait)
            raise RunInterrupted(f"interrupted while waiting for {self.lock.label} to be free: "
                                 f"nothing ran. Start again with:\n  {self.resume_command}"
                                 ) from None  # fmt: skip
        except OSError as exc:  # the lock file itself cannot be written
            self.lock.release()
            if exc.errno in FULL_ERRNOS:
                exc.filename = exc.filename or str(self.lock.path)
                raise OutputFull(self._full_text(exc)) from None
            raise
        try:
            if self.kind is not None:
                check_job_kind(self.folder, self.kind, self.lock.label)
            self.table.load()
        except OSError as exc:
            self.lock.release()
            if exc.errno in FULL_ERRNOS:
                raise OutputFull(self._full_text(exc)) from None
            raise
        except BaseException:
            self.lock.release()
            raise
        try:
            self._sigterm = signal.signal(signal.SIGTERM, _raise_terminated)
        except ValueError:  # not the main thread: SIGTERM keeps its handler
            self._sigterm = None
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        try:
            if self._sigterm is not None:
                signal.signal(signal.SIGTERM, self._sigterm)
                self._sigterm = None
            if isinstance(exc, KeyboardInterrupt | Interrupted):
                name = getattr(exc, "signal_name", None) or (
                    "SIGTERM" if isinstance(exc, _Terminated) else "SIGINT")
                raise RunInterrupted(self._interrupted_text(name)) from None
            if isinstance(exc, OSError) and exc.errno in FULL_ERRNOS:
                raise OutputFull(self._full_text(exc)) from None
        finally:
            self.lock.release()

    def _interrupted_text(self, signal_name: str) -> str:
        path = self.table.path
        if self.phase == "planning":
            return (f"interrupted ({signal_name}) while planning, before any {self.noun} ran: "
                    f"nothing new was written to {path} (its earlier rows are kept). Start "
                    f"again with:\n  {self.resume_command}")  # fmt: skip
        if self.phase == "episodes":
            return (f"interrupted ({signal_name}) while running the {self.noun}: every one "
                    f"finished is kept in {path}; the report was not rebuilt. Resume with:\n  "
                    f"{self.resume_command}")  # fmt: skip
        return (f"interrupted ({signal_name}) while writing the report: every {self.noun[:-1]} "
                f"row is saved in {path} ({self.ran} run now), but the report was not (fully) "
                f"rebuilt. Rerun the same command to rebuild it (it skips every finished "
                f"{self.noun[:-1]}):\n  {self.resume_command}")  # fmt: skip

    def _full_text(self, exc: OSError) -> str:
        where = exc.filename or f"under {self.folder}"
        kept = {
            "planning": f"no {self.noun} ran and the rows already in {self.table.path} are kept",
            "episodes": f"every row written before is kept in {self.table.path}",
            "reporting": f"every row is saved in {self.table.path}, but the report was not "
                         "(fully) rebuilt",
        }[self.phase]  # fmt: skip
        doing = {"planning": "planning", "episodes": f"running the {self.noun}",
                 "reporting": "writing the report"}[self.phase]  # fmt: skip
        return (f"cannot write {where}: {exc.strerror or exc} (while {doing}); {kept}. Free "
                f"space (or make it writable) and resume with: "
                f"{self.resume_command}")  # fmt: skip

    def done(self, key: tuple[str, ...]) -> bool:
        """Whether the row of ``key`` is finished here (and ``force`` is off)."""
        return not self.force and self.table.done(key)

    def pending(self, keys: Sequence[tuple[str, ...]]) -> list[int]:
        """The indices of ``keys`` to run (see :meth:`done`); logs how many are skipped."""
        todo = [i for i, key in enumerate(keys) if not self.done(key)]
        if len(todo) < len(keys):
            log.warning("%d of %d %s are already in %s (same code, %s): skipped (--force reruns "
                        "them)", len(keys) - len(todo), len(keys), self.noun, self.table.path,
                        ", ".join(sorted(self.versions)))  # fmt: skip
        return todo

    def execute(
        self,
        function: Callable,
        tasks: Sequence,
        executor: Executor,
        desc: str,
        on_result: Callable[[int, object], None],
        on_crash: Callable[[int, str], None],
    ) -> None:
        """Run ``function`` on each of ``tasks`` with ``executor``, the table open for appending:
        ``on_result(index, result)`` adds each result's rows, ``on_crash(index, reason)`` its
        crash rows. Raises :class:`RunInterrupted` after a signal, every finished row saved."""
        started = time.perf_counter()
        self.phase = "episodes"
        self.table.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            with self.table:
                executor(function, list(tasks), on_result, on_crash, desc)
        except Interrupted as stop:
            try:
                self.table.save(self.order)
            except OSError as exc:
                if exc.errno not in FULL_ERRNOS:
                    raise
                log.warning("%s was not sorted (%s): its rows are all there",
                            self.table.path, exc.strerror)  # fmt: skip
            raise RunInterrupted(
                f"interrupted ({stop.signal_name}): {stop.finished} of {stop.total} {self.noun} "
                f"finished and kept in {self.table.path}; the report was not rebuilt. Resume "
                f"with:\n  {self.resume_command}"
            ) from None
        finally:
            self.seconds += time.perf_counter() - started
        self.ran += len(tasks)
        self.phase = "reporting"

    def finish(self) -> list[dict[str, str]]:
        """Drop other versions if asked, save in order; the rows of this code, in order."""
        self.phase = "reporting"
        if self.drop_other_versions:
            dropped = self.table.drop_other_versions(self.versions)
            log.warning("dropped %d rows of other code versions from %s", dropped,
                        self.table.path)  # fmt: skip
        self.table.save(self.order)
        return sorted(self.current_rows(), key=self.order)

    def current_rows(self) -> list[dict[str, str]]:
        """The table's rows made by this code version."""
        return [row for row in self.table.rows if row.get("code_version") in self.versions]

    @property
    def other_versions(self) -> int:
        """How many rows of the table other code versions made."""
        return len(self.table.rows) - len(self.current_rows())

    def computing_run(self, folder: Path | None = None, timing: dict | None = None) -> dict:
        """The run that computed the rows of ``folder`` (default the run's): this one if it ran
        any (``now`` True), else the last one that did, as ``folder/run.json`` records it
        (``now`` False). Keys: ``command`` (None: this run's), ``date_utc``, ``ran``,
        ``elapsed_seconds``, ``now``, and a run's own ``timing`` (e.g. a sweep's phases)."""
        folder = Path(folder) if folder is not None else self.folder
        if folder in self._computing:
            return self._computing[folder]
        computed = {"command": None, "date_utc": None, "ran": self.ran,
                    "elapsed_seconds": self.seconds, "now": True,
                    **(timing or {})}  # fmt: skip
        if self.ran == 0:
            try:
                info = json.loads((folder / "run.json").read_text(encoding="utf-8"))
            except (OSError, ValueError):
                info = {}
            earlier = info.get("computed_by") if isinstance(info, dict) else None
            if not isinstance(earlier, dict) and isinstance(info, dict) and info.get("ran"):
                earlier = {"command": info.get("command"), "date_utc": info.get("date_utc"),
                           "ran": info.get("ran"),
                           "elapsed_seconds": info.get("elapsed_seconds"),
                           **({"phases_seconds": info["phases_seconds"]}
                              if "phases_seconds" in info else {})}  # fmt: skip
            if isinstance(earlier, dict) and earlier.get("ran"):
                computed = {**earlier, "now": False}
        self._computing[folder] = computed
        return computed

    def write_info(self, folder: Path, job: str, argv: Sequence[str], timing: dict | None = None,
                   **details) -> dict:  # fmt: skip
        """``folder/run.json``: the provenance of this run, its counts and ``details``. Its
        ``ran`` and ``elapsed_seconds`` (and ``timing``, e.g. a sweep's ``phases_seconds``)
        are those of the run that computed the rows (:meth:`computing_run`, also in
        ``computed_by``): a rerun that ran nothing keeps the figures of the one that did, and
        records its own in ``this_run``."""
        computed = dict(self.computing_run(folder, timing))
        now = computed.pop("now")
        if now:
            computed["elapsed_seconds"] = round(self.seconds, 1)
            computed["command"] = command_line(job, list(argv))
            computed["date_utc"] = datetime.datetime.now(datetime.UTC).isoformat(
                timespec="seconds")
        figures = {k: v for k, v in computed.items() if k not in ("command", "date_utc")}
        this_run = {} if now else {"this_run": {"ran": self.ran,
                                                "elapsed_seconds": round(self.seconds, 1),
                                                **(timing or {})}}  # fmt: skip
        return write_run_info(folder, job, list(argv), **figures, job_kind=self.kind,
                              other_versions=self.other_versions, computed_by=computed,
                              **this_run, **details)  # fmt: skip
