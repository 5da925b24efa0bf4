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
  file is read; a file with other columns (an older version of the job) keeps its rows, with
  the columns it lacks left empty.

Cells are strings, as the CSV holds them (``"True"``, ``"0.0123"``, ``""`` for none), in memory
as on disk, so a row read back equals the row written.
"""

from __future__ import annotations

import csv
import io
import logging
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from pathlib import Path

from experiments.running.files import write_csv_atomically

log = logging.getLogger(__name__)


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
        if self.path.exists():
            self._read()

    def key(self, row: Mapping) -> tuple[str, ...]:
        return tuple(as_cell(row.get(c)) for c in self.key_columns)

    @property
    def rows(self) -> list[dict[str, str]]:
        return list(self._rows.values())

    def __contains__(self, key: tuple[str, ...]) -> bool:
        return key in self._rows

    def get(self, key: tuple[str, ...]) -> dict[str, str] | None:
        return self._rows.get(key)

    def done(self, key: tuple[str, ...]) -> bool:
        """Whether the row of ``key`` is here and finished (not a crash): a rerun skips it."""
        row = self._rows.get(key)
        return row is not None and not self.is_crash(row)

    def _read(self) -> None:
        text = self.path.read_text(encoding="utf-8")
        if text and not text.endswith("\n"):
            cut = text.rfind("\n") + 1
            log.warning("%s: dropped an incomplete last line (a run was killed while writing "
                        "it): %r", self.path, text[cut:][:80])  # fmt: skip
            text = text[:cut]
        reader = csv.DictReader(io.StringIO(text, newline=""))
        header = tuple(reader.fieldnames or ())
        # Columns an older job wrote that this one does not: kept, after this job's own.
        self._extra_columns = tuple(c for c in header if c not in self.columns)
        for row in reader:
            row.pop(None, None)  # cells beyond the header (never written by this module)
            clean = {k: ("" if v is None else v) for k, v in row.items()}
            self._rows[self.key(clean)] = clean
        if header and header != self.all_columns:
            log.info("%s: columns changed; its %d rows are kept", self.path, len(self._rows))

    @property
    def all_columns(self) -> tuple[str, ...]:
        return (*self.columns, *self._extra_columns)

    def __enter__(self) -> ResultsTable:
        """Open the file for appending (rewriting it first if its header is not this job's)."""
        header_ok = False
        if self.path.exists():
            with open(self.path, newline="", encoding="utf-8") as handle:
                header_ok = tuple(next(csv.reader(handle), ())) == self.all_columns
        if not header_ok:
            write_csv_atomically(self.path, self.all_columns, self._rows.values())
        self._handle = open(self.path, "a", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(self._handle, fieldnames=self.all_columns,
                                      extrasaction="ignore", restval="")  # fmt: skip
        return self

    def __exit__(self, *exc_info) -> None:
        if self._handle is not None:
            self._handle.close()
        self._handle = self._writer = None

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
            self._writer.writerow(cells)
            self._handle.flush()
        return cells

    def drop_other_versions(self, versions: Collection[str], column: str = "code_version") -> int:
        """Remove the rows whose ``column`` is none of ``versions`` (asked for explicitly, e.g.
        by ``--drop-other-versions`` after a full rerun), and the columns of an older job that
        no row left fills; how many rows were removed."""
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
        rows: Iterable[dict[str, str]] = self._rows.values()
        if order is not None:
            rows = sorted(rows, key=order)
        write_csv_atomically(self.path, self.all_columns, rows)
