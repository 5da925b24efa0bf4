"""Where the tests find the RAIL demonstrations: the way the job does
(:func:`experiments.data.rail.find_or_download`: ``$MCELMAP_RAIL_DIR``, else a complete
download in the cache), then the copy beside a development checkout (``../shared/data/rail``),
then a download into the cache. Found once per session; ``tests/conftest.py`` exports it as
``$MCELMAP_RAIL_DIR`` so that every job a test runs, in the process or in a subprocess, reads the
same copy. Without data and without a network the tests that need the data are skipped with one
line saying how to point at a copy (:data:`needs_rail_data`)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from experiments.data import rail as rail_data

#: The copy beside a development checkout.
SHARED_COPY = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rail"


def _find() -> tuple[Path | None, str]:
    """(the data folder, or None; why there is none)."""
    try:
        return rail_data.resolve_data_dir(None), ""
    except rail_data.RailDataNotFoundError as exc:
        if os.environ.get(rail_data.ENV_VAR):
            return None, f"{exc}"  # a variable naming a wrong folder is an error, not a download
    if SHARED_COPY.is_dir():
        return SHARED_COPY, ""
    try:
        return rail_data.download(), ""
    except rail_data.RailDataError:
        return None, (f"no RAIL data, and the download failed (offline?): set "
                      f"{rail_data.ENV_VAR}=DIR to a copy, or run `mcelmap rail download` with a "
                      "network")  # fmt: skip


RAIL_DIR, WHY_NO_DATA = _find()
#: Skips a test without the data, saying in one line how to get it.
needs_rail_data = pytest.mark.skipif(RAIL_DIR is None, reason=WHY_NO_DATA)
