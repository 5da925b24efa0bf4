"""The skills' registry (:mod:`envs.skills`) and the :class:`Skill` type each skill's module
declares (:mod:`envs.skills.base`), with a skill defined outside ``envs``
(:mod:`hover_skill`, one file, found as ``hover_skill:HOVER``)."""

import dataclasses

import numpy as np
import pytest

import envs
from envs.skill import ReportColumn, SignalPlot, Skill, UnknownSkillError, get_skill, register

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


def test_summary_cells_follow_the_summary_fields():
    press = get_skill("press")
    summary = envs.PressSummary(buttons=[envs.ButtonScore(onset_times=[1.5], n_presses=1)],
                                n_presses=1, success=False)  # fmt: skip
    cells = press.summary_cells(summary)
    assert cells["n_presses"] == 1 and cells["cap_0_presses"] == 1 and cells["cap_1_presses"] == 0
    assert cells["first_onset"] == 1.5 and cells["task_success"] is False
    assert "buttons" not in cells  # a list is not a column
    assert press.summary_cells(None) == {}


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
