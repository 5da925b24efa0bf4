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
* **Provenance.** :meth:`Run.write_info` writes ``run.json`` (command, code version, machine,
  the run's counts and times).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from experiments.recording.selection import EpisodeSelection
from experiments.running.code_version import code_version
from experiments.running.executor import INTERRUPT_EXIT_STATUS, Executor, Interrupted
from experiments.running.provenance import write_run_info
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
    fit_timeout: float | None = None
    episode_timeout: float | None = None


class RunInterrupted(Exception):
    """A run stopped by Ctrl-C or SIGTERM after saving every finished row; the message says
    how many and how to resume. The job exits with :data:`INTERRUPT_EXIT_STATUS`."""

    exit_status = INTERRUPT_EXIT_STATUS


class Run:
    """One job's run into one results table (see the module doc).

    Args:
        table: the results table (``results.csv`` of the output folder).
        order: the sort key of the saved rows.
        resume_command: the command that resumes this run (printed after an interrupt).
        noun: what the items are, in messages ("episodes", "shapes").
        force: rerun items whose rows are done.
        drop_other_versions: remove the rows of other code versions when finishing.
    """

    def __init__(
        self,
        table: ResultsTable,
        order: Callable[[dict[str, str]], tuple],
        resume_command: str,
        noun: str = "episodes",
        force: bool = False,
        drop_other_versions: bool = False,
    ) -> None:
        self.table = table
        self.order = order
        self.resume_command = resume_command
        self.noun = noun
        self.force = force
        self.drop_other_versions = drop_other_versions
        self.version = code_version()
        #: How many items :meth:`execute` ran, and the wall time it took (s).
        self.ran = 0
        self.seconds = 0.0

    def done(self, key: tuple[str, ...]) -> bool:
        """Whether the row of ``key`` is finished here (and ``force`` is off)."""
        return not self.force and self.table.done(key)

    def pending(self, keys: Sequence[tuple[str, ...]]) -> list[int]:
        """The indices of ``keys`` to run (see :meth:`done`); logs how many are skipped."""
        todo = [i for i, key in enumerate(keys) if not self.done(key)]
        if len(todo) < len(keys):
            log.warning("%d of %d %s are already in %s (same code, %s): skipped (--force reruns "
                        "them)", len(keys) - len(todo), len(keys), self.noun, self.table.path,
                        self.version)  # fmt: skip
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
        self.table.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            with self.table:
                executor(function, list(tasks), on_result, on_crash, desc)
        except Interrupted as stop:
            self.table.save(self.order)
            raise RunInterrupted(
                f"interrupted ({stop.signal_name}): {stop.finished} of {stop.total} {self.noun} "
                f"finished and kept in {self.table.path}; the report was not rebuilt. Resume "
                f"with:\n  {self.resume_command}"
            ) from None
        finally:
            self.seconds += time.perf_counter() - started
        self.ran += len(tasks)

    def finish(self) -> list[dict[str, str]]:
        """Drop other versions if asked, save in order; the rows of this code, in order."""
        if self.drop_other_versions:
            dropped = self.table.drop_other_versions(self.version)
            log.warning("dropped %d rows of other code versions from %s", dropped,
                        self.table.path)  # fmt: skip
        self.table.save(self.order)
        return sorted(self.current_rows(), key=self.order)

    def current_rows(self) -> list[dict[str, str]]:
        """The table's rows made by this code version."""
        return [row for row in self.table.rows if row.get("code_version") == self.version]

    @property
    def other_versions(self) -> int:
        """How many rows of the table other code versions made."""
        return len(self.table.rows) - len(self.current_rows())

    def write_info(self, folder: Path, job: str, argv: Sequence[str], **details) -> dict:
        """``folder/run.json``: the provenance of this run, its counts and ``details``."""
        return write_run_info(folder, job, list(argv), elapsed_seconds=round(self.seconds, 1),
                              ran=self.ran, other_versions=self.other_versions,
                              **details)  # fmt: skip
