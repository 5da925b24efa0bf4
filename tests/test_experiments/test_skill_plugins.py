"""Skills in the jobs: the result columns each skill's module declares, and a skill defined
outside ``envs`` (:mod:`hover_skill`, one file) running through the RAIL job and its report
(the registry and the Skill type themselves: tests/test_envs/test_skill_registry.py)."""

import csv
from pathlib import Path

import pytest
from data_dirs import RAIL_DIR, needs_rail_data

from experiments import rail
from experiments.protocols.rail import SMOKE_EPISODES
from experiments.running.episode_row import BASE_COLUMNS, EpisodeRow, result_columns
from experiments.running.results import ResultsTable

ROOT = Path(__file__).parents[2]
DATA = RAIL_DIR or Path("no RAIL data")
needs_data = needs_rail_data
BUILT_IN = ("press", "push", "reach", "write")


@pytest.mark.parametrize("name", BUILT_IN)
def test_the_columns_are_the_committed_reports_columns(name):
    """The schema derived from the record and the skill module is the one the committed
    reports were written with (the restructuring changed no column)."""
    with open(ROOT / "reports/rail" / name / "results.csv", newline="") as handle:
        header = tuple(next(csv.reader(handle)))
    assert result_columns(name) == header


def test_a_row_cell_the_schema_does_not_have_is_an_error(tmp_path):
    identity = {c: "" for c in BASE_COLUMNS[: BASE_COLUMNS.index("success")]}
    row = EpisodeRow(**(identity | {"skill": "reach"}), summary={"closest_approach": 0.1})
    assert row.cells()["closest_approach"] == 0.1 and row.cells()["time_within"] is None
    with pytest.raises(ValueError, match=r"reach has no result columns \['n_presses'\]"):
        EpisodeRow(**(identity | {"skill": "reach"}), summary={"n_presses": 2}).cells()
    table = ResultsTable(tmp_path / "results.csv", ("a", "b"), ("a",))
    with pytest.raises(ValueError, match=r"\['c'\] are not columns"):
        table.add({"a": 1, "c": 2})


@needs_data
@pytest.mark.slow
def test_a_skill_in_one_outside_file_runs_through_the_job_and_its_report(tmp_path):
    out = tmp_path / "hover"
    argv = ["--skill", "hover_skill:HOVER", "--method", "cartesian", "--smoke", "--data-dir",
            str(DATA), "--out", str(out), "--jobs", "2",
            "--record", str(tmp_path / "h.rrd")]  # fmt: skip
    assert rail.main(argv) == 0
    with open(out / "results.csv", newline="") as handle:
        reader = csv.DictReader(handle)
        assert tuple(reader.fieldnames) == result_columns("hover")
        rows = list(reader)
    assert len(rows) == SMOKE_EPISODES
    assert {"final_distance", "lowest_tip", "entries", "entered"} <= set(rows[0])
    for row in rows:
        assert row["skill"] == "hover" and row["completed"] == "True"
        # REACHING demonstrations end at their target; the reproduction ends there too.
        assert float(row["final_distance"]) < 0.05 and row["success"] == "True"
        assert row["entered"] == "True" and int(row["entries"]) >= 1
    text = (out / "README.md").read_text()
    assert text.startswith("# RAIL hover")
    assert "the tool tip ends within 50 mm of the marker" in text
    assert "final distance (mm)" in text and "Tool-tip height per episode" not in text
    for name in ("paths.png", "signals.png", "success.png"):
        assert (out / name).stat().st_size > 0
    assert (tmp_path / "h.rrd").stat().st_size > 0
