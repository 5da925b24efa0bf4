"""A skill defined outside ``envs``, in one file, as a user would add one: hover.

Learned from the REACHING demonstrations; the scene has a marker sphere (no collisions) of
:data:`RADIUS` at the object's position, and the tool tip must end inside it.  The jobs take it
as ``--skill hover_skill:HOVER`` (this folder is on ``sys.path`` under pytest).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable

from envs.events import EventKind
from envs.skill import RecordedSignal, ReportColumn, SignalPlot, Skill, register
from envs.skills.reach import PLACEMENTS
from envs.task import RailTask, TaskMonitor

RADIUS = 0.05
#: The tip entered the marker (its distance to the centre): a kind of this skill's own, with
#: its unit, so its events' texts show it (``envs.describe_event``).
HOVER_ENTER = EventKind("hover_enter", "distance", "m")


class Marker(composer.Entity):
    """A translucent sphere at a point, touching nothing."""

    def _build(self, centre: np.ndarray) -> None:
        self._root = mjcf.RootElement(model="marker")
        self.geom = self._root.worldbody.add("geom", name="sphere", type="sphere", size=[RADIUS],
                                             pos=centre, rgba=[0.2, 0.4, 1.0, 0.3], contype=0,
                                             conaffinity=0)  # fmt: skip
        self.centre = np.asarray(centre, dtype=float)

    @property
    def mjcf_model(self):
        return self._root


@dataclass
class HoverSummary:
    """``final_distance`` (m) tip to the marker's centre at the end; ``lowest_tip`` (m) the
    tip's lowest height; ``entries`` the times the tip entered; success: it ends inside."""

    final_distance: float = np.inf
    lowest_tip: float = np.inf
    entries: int = 0
    success: bool = False


class HoverTask(RailTask):
    skill = "hover"

    def _compose(self, obj):
        self.marker = Marker(obj[:3])
        self._arena.attach(self.marker)

    def object_observables(self):
        centre = self.marker.centre.copy()
        return {"marker_position": observable.Generic(lambda physics: centre)}

    def make_monitor(self, model, data, log, n_steps):
        return _HoverMonitor(self, model, data, log, n_steps)


class _HoverMonitor(TaskMonitor):
    def __init__(self, task: HoverTask, model, data, log, n_steps):
        self.tip = data.site_xpos[model.site(task.tool.tip_site.full_identifier).id]
        self.centre, self.log = task.marker.centre, log
        self.summary_ = HoverSummary()
        self.inside = False
        self.series = {"tip_height": np.zeros(n_steps)}

    def step(self, k, time, contacts):
        s = self.summary_
        s.final_distance = float(np.linalg.norm(self.tip - self.centre))
        s.lowest_tip = min(s.lowest_tip, float(self.tip[2]))
        self.series["tip_height"][k] = self.tip[2]
        inside = s.final_distance <= RADIUS
        if inside and not self.inside:
            s.entries += 1
            self.log.add(time, HOVER_ENTER.kind, ("marker",), s.final_distance)
        self.inside = inside

    def reward(self):
        return float(self.inside)

    def summary(self, motion_end):
        self.summary_.success = self.inside
        return self.summary_


HOVER = register(
    Skill(
        name="hover",
        task=HoverTask,
        summary=HoverSummary,
        data="REACHING",
        placements=PLACEMENTS,
        success_text=lambda: f"the tool tip ends within {RADIUS * 1e3:g} mm of the marker",
        signal=SignalPlot(
            "tip_height", "tool-tip height (mm)", 1e3, "Tool-tip height per episode", threshold=0.0
        ),
        report_column=ReportColumn(
            "final distance (mm)",
            "final_distance",
            1e3,
            1,
            "the tool tip's distance to the marker at the end",
        ),
        recorded={"tip_height": RecordedSignal("tip_height_m")},
        extra_cells=lambda summary: {"entered": summary.entries > 0},
        extra_columns=("entered",),
        aliases=("hovering",),
        events=(HOVER_ENTER,),
    )
)
