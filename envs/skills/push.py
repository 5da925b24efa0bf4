"""Push: push the block into its goal region with the presser's rod.

The block (:class:`envs.props.Block`) starts where RAIL's object pose puts it; its goal
region is a disc of ``BlockParams.goal_radius`` on the table.  Success: the block's centre
ends within the goal radius (horizontally), the block moved only by the tool (less than
2 mm of travel while the rod had not touched it for 50 ms: a pushed block glides briefly)
and it ends tilted less than 0.2 rad.  Tool: the presser.

Series: ``block_pos`` (S, 3) m, ``block_quat`` (S, 4) xyzw, ``block_force`` (S,) N.
Observables: ``block_position`` (3,) m, ``block_quaternion`` (4,) xyzw, ``goal_position``
(3,) m.  Reward: 1 while the success conditions hold, else 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from dm_control.composer.observation import observable

from envs.geometry import XYZW
from envs.props import Block, BlockParams
from envs.skills.base import ReportColumn, SignalPlot, Skill
from envs.task import RailTask, TaskMonitor

#: The RAIL object pose (position m, quaternion xyzw) of each placement.
PLACEMENTS = (
    (0.846, 0.064, 0.078, -0.0500, -0.0450, 0.8702, -0.4881),
    (0.814, 0.393, 0.075, 0.0020, 0.0490, -0.2039, 0.9778),
)
#: Travel without the tool (m) under which the block counts as moved only by the tool.
WITHOUT_TOOL_TOLERANCE = 0.002
#: The largest final tilt of a successful push, rad.
MAX_TILT = 0.2


@dataclass
class PushSummary:
    """Block scores.

    Attributes:
        displacement: horizontal displacement of the block centre, m.
        final_goal_distance: horizontal distance block centre - goal centre at the end, m.
        moved_without_tool: horizontal path length the block travelled while the tool's
            rod had not touched it for more than 50 ms (a pushed block glides briefly), m.
        moved_only_by_tool: ``moved_without_tool`` < 2 mm.
        peak_force: maximum rod-block normal force, N.
        tilt: final tilt of the block from upright, rad.
        success: final_goal_distance < goal radius, moved only by the tool, tilt < 0.2 rad.
    """

    displacement: float = 0.0
    final_goal_distance: float = np.inf
    moved_without_tool: float = 0.0
    moved_only_by_tool: bool = True
    peak_force: float = 0.0
    tilt: float = 0.0
    success: bool = False


class PushTask(RailTask):
    """Push the block (:class:`envs.props.Block`) into its goal region with the rod."""

    skill = "push"

    def __init__(self, obj, config=None, control="pose", params: BlockParams | None = None):
        self._params = params or BlockParams()
        super().__init__(obj, config, control)

    def _compose(self, obj):
        self.block = Block(obj, params=self._params)
        frame = self._arena.add_free_entity(self.block)
        frame.pos, frame.quat = self.block.start, self.block.start_quat
        self._arena.mjcf_model.worldbody.add(
            "geom",
            name="goal",
            type="cylinder",
            pos=self.block.goal,
            size=[self._params.goal_radius, 0.0005],
            rgba=[0, 1, 0, 0.4],
            contype=0,
            conaffinity=0,
            group=2,
        )

    def target_geoms(self):
        return [self.block.geom]

    def object_observables(self):
        body, goal = self.block.body, np.array(self.block.goal, dtype=float)

        def quaternion(physics) -> np.ndarray:
            return np.array(physics.bind(body).xquat)[[1, 2, 3, 0]]

        return {
            "block_position": observable.MJCFFeature("xpos", body),
            "block_quaternion": observable.Generic(quaternion),
            "goal_position": observable.Generic(lambda physics: goal.copy()),
        }

    def make_monitor(self, model, data, log, n_steps):
        return _PushMonitor(self.block, model, data, n_steps)


class _PushMonitor(TaskMonitor):
    #: How long a pushed block may glide after the last tool contact, s.
    GLIDE = 0.05

    def __init__(self, block: Block, model, data, n_steps: int):
        self.data, self.block = data, block
        self.body = model.body(block.body.full_identifier).id
        self.pos, self.quat = data.xpos[self.body], data.xquat[self.body]  # views, (3,), (4,)
        self.start = self.pos.copy()
        self.last = self.start.copy()
        self.last_touch = -np.inf
        self.moved_without_tool = 0.0
        self.peak_force = 0.0
        self.series = {
            "block_pos": np.zeros((n_steps, 3)),
            "block_quat": np.zeros((n_steps, 4)),
            "block_force": np.zeros(n_steps),
        }
        self._pos, self._quat = self.series["block_pos"], self.series["block_quat"]
        self._force = self.series["block_force"]

    def step(self, k, time, contacts):
        pos = self.pos
        force = contacts.task_force_by_body.get(self.body, 0.0)
        if force > 0.0:
            self.last_touch = time
        elif time - self.last_touch > self.GLIDE:
            # np.linalg.norm's own sum for a vector, without its overhead: same bits.
            delta = pos[:2] - self.last[:2]
            self.moved_without_tool += math.sqrt(delta.dot(delta))
        self.peak_force = max(self.peak_force, force)
        self.last[:] = pos
        self._pos[k] = pos
        self.quat.take(XYZW, out=self._quat[k], mode="clip")  # unbuffered; valid indices
        self._force[k] = force

    def _now(self) -> PushSummary:
        """The scores of the block where it is now."""
        pos = self.data.xpos[self.body]
        goal_distance = float(np.linalg.norm(pos[:2] - self.block.goal[:2]))
        z_axis = self.data.xmat[self.body].reshape(3, 3)[:, 2]
        tilt = float(np.arccos(np.clip(z_axis[2], -1.0, 1.0)))
        only_tool = self.moved_without_tool < WITHOUT_TOOL_TOLERANCE
        return PushSummary(
            displacement=float(np.linalg.norm(pos[:2] - self.start[:2])),
            final_goal_distance=goal_distance,
            moved_without_tool=self.moved_without_tool,
            moved_only_by_tool=bool(only_tool),
            peak_force=self.peak_force,
            tilt=tilt,
            success=bool(
                goal_distance < self.block.params.goal_radius and only_tool and tilt < MAX_TILT
            ),
        )

    def reward(self):
        return float(self._now().success)

    def summary(self, motion_end):
        return self._now()


def _success_text() -> str:
    goal_mm = 1e3 * BlockParams().goal_radius
    return (f"the block's centre ends within {goal_mm:g} mm (horizontally) of the goal's centre, "
            f"the block moved only by the tool (less than {WITHOUT_TOOL_TOLERANCE * 1e3:g} mm of "
            f"travel while the rod had not touched it for {_PushMonitor.GLIDE * 1e3:g} ms) and "
            f"it ends tilted less than {MAX_TILT:g} rad")  # fmt: skip


PUSH = Skill(
    name="push",
    task=PushTask,
    summary=PushSummary,
    data="PUSHING",
    placements=PLACEMENTS,
    success_text=_success_text,
    signal=SignalPlot(
        "block_pos",
        "block displacement (mm)",
        1e3,
        "Block displacement from its start, per episode",
        from_start=True,
    ),
    report_column=ReportColumn(
        "goal distance (mm)",
        "final_goal_distance",
        1e3,
        1,
        "the block centre's final horizontal distance to the goal centre",
    ),
)
