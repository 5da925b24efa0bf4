"""Nothing lost, nothing silently wrong (issue 19): the run layer around the rows.

2. a damaged or foreign results.csv is moved aside and is one line, every row kept.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from experiments.running.results import DamagedResults, ResultsTable
from experiments.running.run import is_crash

ROOT = Path(__file__).parents[2]


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


# ------------------------------------------------------------------ 2. damaged results files

COLUMNS = ("item", "code_version", "value", "crashed", "reason")
KEYS = ("item", "code_version")


@pytest.mark.parametrize(
    ("text", "what"),
    [
        ("a,b,c\n1,2,3\n", "is not this job's results table"),
        ("item,code_version,value\n1,v,\"x\n2,v,y\n3,v,z\n", "does not parse"),
        ("item,code_version,value\n1,v,x\n2,v,y,extra\n", "line 3 has 4 cells, the header 3"),
        ("item,code_version,value\n1,v\n", "line 2 has 2 cells, the header 3"),
    ],
)
def test_a_damaged_or_foreign_table_is_moved_aside_and_one_line(tmp_path, text, what):
    path = tmp_path / "results.csv"
    path.write_text(text)
    table = ResultsTable(path, COLUMNS, KEYS, is_crash=is_crash)
    with pytest.raises(DamagedResults) as info:
        table.load()
    message = str(info.value)
    assert "\n" not in message and what in message and str(path) in message
    moved = info.value.moved_to
    assert moved.name.startswith("results.csv.damaged-") and moved.read_text() == text
    assert not path.exists()
    assert "Rerun the same command to start a fresh results.csv" in message
    # A second damaged file never overwrites the first one moved aside.
    path.write_text(text)
    with pytest.raises(DamagedResults) as again:
        ResultsTable(path, COLUMNS, KEYS).load()
    assert again.value.moved_to != moved and moved.read_text() == text


def test_an_older_jobs_table_and_a_cut_off_last_line_are_not_damage(tmp_path, caplog):
    path = tmp_path / "results.csv"
    path.write_text("item,code_version,old\n1,v,x\n2,v,y\n3,v")  # killed while writing row 3
    table = ResultsTable(path, COLUMNS, KEYS)
    assert [r["item"] for r in table.rows] == ["1", "2"]
    assert "incomplete last line" in caplog.text
    with table:  # the cut-off line is not glued to the next row appended
        table.add({"item": 4, "code_version": "v", "value": "z"})
    assert [r["item"] for r in _rows(path)] == ["1", "2", "4"]
    assert _rows(path)[0]["old"] == "x"


def test_the_committed_reports_are_read_as_this_jobs_tables_not_damage(tmp_path):
    """Every committed results.csv (older columns included) reads with every row, untouched."""
    import shutil

    from experiments.protocols import lasa as lasa_protocol
    from experiments.protocols.letters import LETTER_COLUMNS, LETTER_KEY_COLUMNS
    from experiments.running.episode_row import KEY_COLUMNS, result_columns

    tables = {}
    for path in sorted((ROOT / "reports/rail").glob("*/results.csv")):
        if path.parent.name.startswith("write_"):
            tables[path] = (LETTER_COLUMNS, LETTER_KEY_COLUMNS)
        else:
            tables[path] = (result_columns(path.parent.name.split("_")[0]), KEY_COLUMNS)
    for part in ("paper", "per-demo"):
        tables[ROOT / "reports/lasa" / part / "results.csv"] = (lasa_protocol.COLUMNS,
                                                                lasa_protocol.KEY_COLUMNS)
    assert len(tables) >= 9
    for number, (path, (columns, keys)) in enumerate(tables.items()):
        copy = tmp_path / str(number) / "results.csv"
        copy.parent.mkdir()
        shutil.copy(path, copy)
        table = ResultsTable(copy, columns, keys, is_crash=is_crash)
        assert len(table.rows) == len(_rows(path)), path
        assert copy.read_bytes() == path.read_bytes()
