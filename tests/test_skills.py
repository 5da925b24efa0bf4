"""Skills: the registry, the schema each skill's module declares, and a skill defined outside
``envs`` (:mod:`hover_skill`, one file) running through the RAIL job and its report."""

import csv
import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

import envs
from envs.skill import ReportColumn, SignalPlot, Skill, UnknownSkillError, get_skill, register
from experiments import rail
from experiments.data import rail as rail_data
from experiments.episode_row import BASE_COLUMNS, EpisodeRow, result_columns
from experiments.results import ResultsTable

ROOT = Path(__file__).parents[1]
DATA = Path(os.environ.get(rail_data.ENV_VAR, ROOT.parent / "shared/data/rail"))
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"no RAIL data at {DATA}")
BUILT_IN = ("press", "push", "reach", "write")


def test_the_built_in_skills_are_registered_under_their_rail_names_too():
    assert envs.skill_names()[:4] == BUILT_IN
    for name in BUILT_IN:
        skill = get_skill(name)
        assert get_skill(skill.data) is skill and get_skill(skill.data.lower()) is skill
        assert skill.task.skill == name
    assert get_skill("write").tool == "pen" and get_skill("push").tool == "presser"


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("fly", "unknown skill 'fly'; the skills are press, push, reach, write"),
        ("no_such_module:SKILL", "cannot import 'no_such_module'"),
        ("hover_skill:Missing", "has no envs.skill.Skill named 'Missing'"),
        ("hover_skill:RADIUS", "has no envs.skill.Skill named 'RADIUS'"),
    ],
)
def test_an_unknown_skill_is_a_clear_error(name, message):
    with pytest.raises(UnknownSkillError, match=message):
        get_skill(name)


def test_a_second_skill_under_a_taken_name_is_refused():
    press = get_skill("press")
    with pytest.raises(ValueError, match="'press' is already registered"):
        register(dataclasses.replace(press, aliases=("other",)))
    assert register(press) is press  # the same object again is harmless


def test_a_summary_without_a_success_flag_is_refused():
    @dataclasses.dataclass
    class NoSuccess:
        distance: float = 0.0

    with pytest.raises(TypeError, match="needs a field 'success: bool'"):
        dataclasses.replace(get_skill("reach"), name="bad", summary=NoSuccess)


@pytest.mark.parametrize("name", BUILT_IN)
def test_the_columns_are_the_committed_reports_columns(name):
    """The schema derived from the record and the skill module is the one the committed
    reports were written with (the restructuring changed no column)."""
    with open(ROOT / "reports/rail" / name / "results.csv", newline="") as handle:
        header = tuple(next(csv.reader(handle)))
    assert result_columns(name) == header


def test_a_row_cell_the_schema_does_not_have_is_an_error(tmp_path):
    identity = {c: "" for c in BASE_COLUMNS[: BASE_COLUMNS.index("success")]}
    row = EpisodeRow(**(identity | {"skill": "reach"}), task={"closest_approach": 0.1})
    assert row.cells()["closest_approach"] == 0.1 and row.cells()["time_within"] is None
    with pytest.raises(ValueError, match=r"reach has no result columns \['n_presses'\]"):
        EpisodeRow(**(identity | {"skill": "reach"}), task={"n_presses": 2}).cells()
    table = ResultsTable(tmp_path / "results.csv", ("a", "b"), ("a",))
    with pytest.raises(ValueError, match=r"\['c'\] are not columns"):
        table.add({"a": 1, "c": 2})


def test_summary_cells_follow_the_summary_fields():
    press = get_skill("press")
    summary = envs.PressSummary(buttons=[envs.ButtonScore(onset_times=[1.5], n_presses=1)],
                                n_presses=1, success=False)  # fmt: skip
    cells = press.summary_cells(summary)
    assert cells["n_presses"] == 1 and cells["cap_0_presses"] == 1 and cells["cap_1_presses"] == 0
    assert cells["first_onset"] == 1.5 and cells["task_success"] is False
    assert "buttons" not in cells  # a list is not a column
    assert press.summary_cells(None) == {}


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
    assert len(rows) == rail.SMOKE_EPISODES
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


def test_a_skill_declares_its_plots_and_report_column_once():
    hover = get_skill("hover_skill:HOVER")
    assert isinstance(hover.signal, SignalPlot) and isinstance(hover.report_column, ReportColumn)
    assert hover.summary_columns == ("final_distance", "lowest_tip", "entries", "entered",
                                     "task_success")  # fmt: skip
    assert isinstance(hover, Skill) and get_skill("hovering") is hover
    assert np.allclose(hover.placements, get_skill("reach").placements)


def test_a_skill_declares_its_own_event_kinds_and_their_units():
    hover = get_skill("hover_skill:HOVER")
    assert [k.kind for k in hover.events] == ["hover_enter"]
    event = envs.Event(1.0, "hover_enter", ("marker",), 0.0123)
    assert envs.describe_event(event) == "marker: distance 12.3 mm"
    moved = envs.EventKind("press_onset", "travel", "N")  # a built-in kind, another unit
    with pytest.raises(ValueError, match="event .*press_onset.* is already"):
        register(dataclasses.replace(hover, name="other", events=(moved,)))
    assert "other" not in envs.skill_names()
