"""Result files written whole or not at all: a temporary file in the same directory, then a
rename, so an interrupted run never leaves a half-written file under the final name. The
files get the permissions ``open`` would give a new file (0666 less the umask), not the 0600
of a temporary file."""

from __future__ import annotations

import csv
import io
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename: never half-written.
    An ``OSError`` (a full disk...) names ``path``, and leaves the file as it was."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                             suffix=".tmp")  # fmt: skip
    except OSError as exc:
        exc.filename = str(path)
        raise
    try:
        os.fchmod(handle, 0o666 & ~_umask())
        with os.fdopen(handle, "w", encoding="utf-8", newline="") as stream:
            stream.write(text)
        os.replace(temporary, path)
    except BaseException as exc:
        Path(temporary).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            exc.filename = str(path)
        raise


def write_csv_atomically(path: Path, columns: Sequence[str], rows: Iterable[Mapping]) -> None:
    """Write ``rows`` (dicts; keys beyond ``columns`` are left out) as a CSV, atomically."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomically(path, buffer.getvalue())
