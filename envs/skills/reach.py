"""Reach: bring the tool tip into the target region.

The target (:class:`envs.props.TargetRegion`) is a sphere of :data:`TARGET_RADIUS` at the
RAIL object's position; success is the tip coming within it.  Tool: the presser.

Series: ``target_distance`` (S,) m, tool tip to target centre.  Observables:
``target_position`` (3,) m.  Reward: 1 while the tip is within the target, else 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from dm_control.composer.observation import observable

from envs.events import EventKind
from envs.props import TargetRegion
from envs.skills.base import RecordedSignal, ReportColumn, SignalPlot, Skill
from envs.task import RailTask, TaskMonitor

#: The tip entered / left the target region (its distance to the target's centre).
TARGET_ENTER = EventKind("target_enter", "distance", "m")
TARGET_EXIT = EventKind("target_exit", "distance", "m")

#: The RAIL object pose (position m, quaternion xyzw) of each placement.
PLACEMENTS = (
    (0.697, -0.032, 0.018, -0.0300, 0.0110, -0.6730, 0.7390),
    (0.619, 0.453, 0.020, -0.0250, -0.0120, -0.6746, 0.7376),
)
#: The target's radius (the tolerance of a reach), m.
TARGET_RADIUS = 0.03


@dataclass
class ReachSummary:
    """Target scores.

    Attributes:
        closest_approach: minimum distance tool tip - target centre, m.
        time_within: time the tip spent within the target radius (the tolerance), s.
        final_distance: tip - target distance at the end, m.
        success: closest_approach <= target radius.
    """

    closest_approach: float = np.inf
    time_within: float = 0.0
    final_distance: float = np.inf
    success: bool = False


class ReachTask(RailTask):
    """Bring the tool tip into the target region (:class:`envs.props.TargetRegion`)."""

    skill = "reach"

    def __init__(self, obj, config=None, control="pose", radius: float = TARGET_RADIUS):
        self._radius = radius
        super().__init__(obj, config, control)

    def _compose(self, obj):
        self.target = TargetRegion(obj, radius=self._radius)
        self._arena.attach(self.target)

    def object_observables(self):
        centre = np.array(self.target.centre, dtype=float)
        return {"target_position": observable.Generic(lambda physics: centre.copy())}

    def make_monitor(self, model, data, log, n_steps):
        tip = model.site(self.tool.tip_site.full_identifier).id
        return _ReachMonitor(self.target, tip, model, data, log, n_steps)


class _ReachMonitor(TaskMonitor):
    def __init__(self, target: TargetRegion, tip: int, model, data, log, n_steps: int):
        self.tip, self.log = data.site_xpos[tip], log  # a view, (3,) m
        self.dt = model.opt.timestep
        self.centre, self.radius = target.centre, target.radius
        self.inside = False
        self.summary_ = ReachSummary()
        self.series = {"target_distance": np.zeros(n_steps)}
        self._distance = self.series["target_distance"]

    def step(self, k, time, contacts):
        # np.linalg.norm's own sum for a vector, without its overhead: same bits.
        offset = self.tip - self.centre
        dist = math.sqrt(offset.dot(offset))
        s = self.summary_
        s.closest_approach = min(s.closest_approach, dist)
        s.final_distance = dist
        self._distance[k] = dist
        inside = dist <= self.radius
        if inside:
            s.time_within += self.dt
        if inside != self.inside:
            kind = TARGET_ENTER.kind if inside else TARGET_EXIT.kind
            self.log.add(time, kind, ("target",), dist)
            self.inside = inside

    def reward(self):
        return float(self.inside)

    def summary(self, motion_end):
        self.summary_.success = bool(self.summary_.closest_approach <= self.radius)
        return self.summary_


REACH = Skill(
    name="reach",
    task=ReachTask,
    summary=ReachSummary,
    data="REACHING",
    placements=PLACEMENTS,
    success_text=lambda: (
        f"the tool tip comes within {TARGET_RADIUS * 1e3:g} mm of the target's centre"
    ),
    signal=SignalPlot(
        "target_distance",
        "distance to target (mm)",
        1e3,
        "Tool-tip distance to the target centre, per episode",
    ),
    report_column=ReportColumn(
        "closest approach (mm)",
        "closest_approach",
        1e3,
        1,
        "the smallest tool tip - target centre distance",
    ),
    recorded={"target_distance": RecordedSignal("target_distance_m")},
    events=(TARGET_ENTER, TARGET_EXIT),
)
