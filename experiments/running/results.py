"""Results tables keyed by identity: a run adds and replaces only its own rows.

A :class:`ResultsTable` is one CSV file with one row per key, the key being the values of its
``key_columns`` (for an episode: skill, grouping, placement, start pose, method and its
parameters, users, demonstration, seed, mode, and the :func:`~experiments.running.code_version`).
What it guarantees:

* Rows already in the file whose keys this run does not produce are kept as they are, whatever
  code or command made them.
* Each finished row is appended and flushed at once, so an interrupted or killed run keeps
  every row it finished; :meth:`ResultsTable.save` then rewrites the file sorted, one row per
  key (the newest wins), through a temporary file and a rename.
* An incomplete last line (a run killed while writing it) is dropped with a warning when the
  file is read; a file with other columns (an older version of the job: it has more than half
  of the key columns, e.g. the committed RAIL reports' ``config`` before it was named
  ``placement``) keeps its rows, with the columns it lacks left empty.
* **A damaged or foreign file is never rewritten.** A file that is not this job's (a header
  without half or more of the key columns: another job's table, or no header at all) or whose
  rows do not parse (an unterminated quote, a row with more or fewer cells than the header) is
  moved aside to ``results.csv.damaged-<UTC time>`` (never over an earlier one) and reading it
  raises :class:`DamagedResults`, one line naming both files and what is wrong (exit status
  2). The job stops there, before any episode runs: every row of the file is kept, untouched,
  in the moved file, and nothing is recomputed behind the user's back. Rerunning the same
  command then starts a fresh table (and runs every episode); to keep the old rows instead,
  repair the moved file and move it back. (Starting a fresh table at once would lose nothing
  either, but would silently rerun what may be hours of episodes, and a second run could not
  tell the user why its first rows are gone.)

The file is read when the table is first used (:meth:`ResultsTable.load`), not when it is
made, so a run reads it only once it holds the folder's lock (:mod:`experiments.running.lock`).

Cells are strings, as the CSV holds them (``"True"``, ``"0.0123"``, ``""`` for none), in memory
as on disk, so a row read back equals the row written.
"""

from __future__ import annotations

import csv
import datetime
import io
import logging
import os
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from pathlib import Path

from experiments.errors import UsageError
from experiments.running.files import write_csv_atomically

log = logging.getLogger(__name__)


class DamagedResults(UsageError):
    """A results file that is not this job's or does not parse; it has been moved aside
    (``moved_to``) with every row in it, and the message says what is wrong and what to do."""

    def __init__(self, message: str, moved_to: Path) -> None:
        super().__init__(message)
        self.moved_to = moved_to


def damaged_path(path: Path) -> Path:
    """``<path>.damaged-<UTC time>``, with ``-2``, ``-3``... if that is taken: never an earlier
    one's name."""
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%SZ")
    candidate = path.with_name(f"{path.name}.damaged-{stamp}")
    number = 2
    while candidate.exists():
        candidate = path.with_name(f"{path.name}.damaged-{stamp}-{number}")
        number += 1
    return candidate


def as_cell(value: object) -> str:
    """A value as the CSV cell :mod:`csv` writes for it (None -> ``""``)."""
    return "" if value is None else str(value)


class ResultsTable:
    """The rows of ``path``, keyed by ``key_columns`` (see the module doc).

    Args:
        path: the CSV file; it need not exist yet.
        columns: the columns written, in order; must include ``key_columns``.
        key_columns: the columns whose values identify a row.
        is_crash: whether a row records a crash (its task is run again; default: its
            ``crashed`` cell is ``"True"``).
    """

    def __init__(
        self,
        path: Path,
        columns: Sequence[str],
        key_columns: Sequence[str],
        is_crash: Callable[[dict[str, str]], bool] = lambda row: row.get("crashed") == "True",
    ) -> None:
        missing = [c for c in key_columns if c not in columns]
        if missing:
            raise ValueError(f"key columns {missing} are not among the columns")
        self.path = Path(path)
        self.columns = tuple(columns)
        self.key_columns = tuple(key_columns)
        self.is_crash = is_crash
        self._rows: dict[tuple[str, ...], dict[str, str]] = {}
        self._extra_columns: tuple[str, ...] = ()
        self._handle = None
        self._writer = None
        self._loaded = False
        self._cut_tail = False  # the file ends in a cut-off line (rewritten before appending)

    def key(self, row: Mapping) -> tuple[str, ...]:
        return tuple(as_cell(row.get(c)) for c in self.key_columns)

    @property
    def rows(self) -> list[dict[str, str]]:
        self.load()
        return list(self._rows.values())

    def __contains__(self, key: tuple[str, ...]) -> bool:
        self.load()
        return key in self._rows

    def get(self, key: tuple[str, ...]) -> dict[str, str] | None:
        self.load()
        return self._rows.get(key)

    def done(self, key: tuple[str, ...]) -> bool:
        """Whether the row of ``key`` is here and finished (not a crash): a rerun skips it."""
        row = self.get(key)
        return row is not None and not self.is_crash(row)

    def load(self) -> None:
        """Read the file once (if it exists); a damaged or foreign one is moved aside and
        raises :class:`DamagedResults` (see the module doc)."""
        if self._loaded:
            return
        self._loaded = True
        if self.path.exists():
            try:
                self._read()
            except BaseException:
                self._loaded = False
                raise

    def _damaged(self, what: str) -> DamagedResults:
        aside = damaged_path(self.path)
        os.replace(self.path, aside)
        return DamagedResults(
            f"{self.path}: {what}; moved it to {aside} with every row it holds. Nothing was run. "
            f"Rerun the same command to start a fresh {self.path.name} (every row computed "
            f"again), or repair {aside.name} and move it back to {self.path.name} to keep its rows",
            aside,
        )

    def _read(self) -> None:
        text = self.path.read_text(encoding="utf-8")
        if text and not text.endswith("\n"):
            cut = text.rfind("\n") + 1
            log.warning("%s: dropped an incomplete last line (a run was killed while writing "
                        "it): %r", self.path, text[cut:][:80])  # fmt: skip
            text = text[:cut]
            self._cut_tail = True
        if not text:
            return
        reader = csv.reader(io.StringIO(text, newline=""), strict=True)
        rows: dict[tuple[str, ...], dict[str, str]] = {}
        try:
            header = tuple(next(reader, ()))
            missing = [c for c in self.key_columns if c not in header]
            if 2 * len(missing) >= len(self.key_columns):  # not an older version of this job
                raise self._damaged(
                    "is not this job's results table (its header "
                    f"{','.join(header)[:60]!r} lacks the key columns {', '.join(missing)})"
                )
            for cells in reader:
                if not cells:
                    continue
                if len(cells) != len(header):
                    raise self._damaged(
                        f"line {reader.line_num} has {len(cells)} cells, the header "
                        f"{len(header)} (a damaged row)"
                    )
                row = dict(zip(header, cells, strict=True))
                rows[self.key(row)] = row
        except csv.Error as exc:
            raise self._damaged(f"line {reader.line_num} does not parse ({exc}: an unterminated "
                                "quote?)") from None  # fmt: skip
        # Columns an older job wrote that this one does not: kept, after this job's own.
        self._extra_columns = tuple(c for c in header if c not in self.columns)
        self._rows = rows
        if header != self.all_columns:
            log.info("%s: columns changed; its %d rows are kept", self.path, len(self._rows))

    @property
    def all_columns(self) -> tuple[str, ...]:
        self.load()
        return (*self.columns, *self._extra_columns)

    def __enter__(self) -> ResultsTable:
        """Open the file for appending (rewriting it first if its header is not this job's)."""
        self.load()
        header_ok = False
        if self.path.exists():
            with open(self.path, newline="", encoding="utf-8") as handle:
                header_ok = tuple(next(csv.reader(handle), ())) == self.all_columns
        if not header_ok or self._cut_tail:
            self._cut_tail = False
            write_csv_atomically(self.path, self.all_columns, self._rows.values())
        self._handle = open(self.path, "a", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(self._handle, fieldnames=self.all_columns,
                                      extrasaction="ignore", restval="")  # fmt: skip
        return self

    def __exit__(self, *exc_info) -> None:
        handle, self._handle, self._writer = self._handle, None, None
        if handle is None:
            return
        try:
            handle.close()
        except OSError as exc:
            if exc_info[0] is not None:  # already failing (a full disk): that error stands
                return
            exc.filename = exc.filename or str(self.path)
            raise

    def add(self, row: Mapping) -> dict[str, str]:
        """Add (or replace) one row; appended to the file at once when it is open.  Raises
        ValueError for a cell that is not one of the table's columns (nothing is dropped
        silently)."""
        unknown = [c for c in row if c not in self.all_columns]
        if unknown:
            raise ValueError(f"{self.path}: {unknown} are not columns of this table")
        cells = {c: as_cell(row.get(c)) for c in self.all_columns}
        self._rows[self.key(cells)] = cells
        if self._writer is not None:
            try:
                self._writer.writerow(cells)
                self._handle.flush()
            except OSError as exc:
                exc.filename = exc.filename or str(self.path)
                raise
        return cells

    def drop_other_versions(self, versions: Collection[str], column: str = "code_version") -> int:
        """Remove the rows whose ``column`` is none of ``versions`` (asked for explicitly, e.g.
        by ``--drop-other-versions`` after a full rerun), and the columns of an older job that
        no row left fills; how many rows were removed."""
        self.load()
        versions = {versions} if isinstance(versions, str) else set(versions)
        stale = [key for key, row in self._rows.items() if row.get(column, "") not in versions]
        for key in stale:
            del self._rows[key]
        # An older job's columns go with the last row that filled them.
        self._extra_columns = tuple(c for c in self._extra_columns
                                    if any(row.get(c) for row in self._rows.values()))  # fmt: skip
        return len(stale)

    def save(self, order: Callable[[dict[str, str]], object] | None = None) -> None:
        """Rewrite the file atomically: one row per key, sorted by ``order``."""
        self.load()
        rows: Iterable[dict[str, str]] = self._rows.values()
        if order is not None:
            rows = sorted(rows, key=order)
        write_csv_atomically(self.path, self.all_columns, rows)
