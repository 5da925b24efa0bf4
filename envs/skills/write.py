"""Write: draw on the whiteboard with the spring-loaded pen.

The board (:class:`envs.props.Whiteboard`) lies on the table at the RAIL object pose; the
pen's nib rides on a spring.  Success: the nib touches the board during at least
:data:`MIN_PEN_ON_FRACTION` of the motion.  Each demonstration starts at its own point on the
board, so the per-start grouping fits one model over all of them (``pooled_starts``).

Series: ``pen_force`` (S,) N nib-board normal force, ``pen_compression`` (S,) m.
Observables: ``pen_compression`` (1,) m.  Reward: 1 while the nib is on the board, else 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from dm_control.composer.observation import observable

from envs.events import EventKind
from envs.props import Whiteboard
from envs.skills.base import RecordedSignal, ReportColumn, SignalPlot, Skill
from envs.task import RailTask, TaskMonitor

#: The nib touched / left the board (the nib's normal force on it; 0 when it leaves).
PEN_DOWN = EventKind("pen_down", "force", "N")
PEN_UP = EventKind("pen_up", "force", "N")

#: The RAIL object pose (position m, quaternion xyzw) of the one placement.
PLACEMENTS = ((0.43, -0.555, -0.022, 0.0, 0.0, 0.0, 1.0),)
#: The fraction of the motion the nib must touch the board for.
MIN_PEN_ON_FRACTION = 0.9


@dataclass
class WriteSummary:
    """Pen scores.

    Attributes:
        pen_on_fraction: fraction of the motion phase's steps with the nib on the board.
        trace: the ink trace (K, 3): nib-board contact points, world, m, one per step in
            contact (on the board plane to within half the contact penetration: 0.4 mm
            measured at 3 N).
        trace_times: (K,) s.
        peak_force: maximum nib-board normal force, N.
        success: pen_on_fraction >= 0.9.
    """

    pen_on_fraction: float = 0.0
    trace: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    trace_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    peak_force: float = 0.0
    success: bool = False


class WriteTask(RailTask):
    """Draw on the whiteboard (:class:`envs.props.Whiteboard`) with the spring-loaded pen."""

    skill = "write"
    tool_kind = "pen"

    def _compose(self, obj):
        self.board = Whiteboard(obj)
        self._arena.attach(self.board)

    def target_geoms(self):
        return [self.board.geom]

    def object_observables(self):
        return {"pen_compression": observable.MJCFFeature("qpos", self.tool.pen_joint)}

    def prepare_start(self, model, data):
        """Push the pen back so its nib rests on the board rather than inside it (a path
        that starts on the board would otherwise start with the nib deep in the board,
        and the contact would push it through)."""
        pen = model.joint(self.tool.pen_joint.full_identifier)
        adr, travel = pen.qposadr[0], pen.range[1]
        nib = model.geom(self.tool.working_geom.full_identifier).id
        board = model.geom(self.board.geom.full_identifier).id
        for _ in range(5):  # the pen may be tilted: a few fixed-point iterations
            mujoco.mj_kinematics(model, data)
            distance = mujoco.mj_geomDistance(model, data, nib, board, 0.01, None)
            if distance >= 0.0 or data.qpos[adr] >= travel:
                break
            data.qpos[adr] = min(travel, data.qpos[adr] - distance)
        mujoco.mj_forward(model, data)

    def make_monitor(self, model, data, log, n_steps):
        return _WriteMonitor(self, model, data, log, n_steps)


class _WriteMonitor(TaskMonitor):
    def __init__(self, task: WriteTask, model, data, log, n_steps: int):
        self.data, self.log = data, log
        self.dt = model.opt.timestep
        self.board = model.geom(task.board.geom.full_identifier).id
        self.pen_adr = model.joint(task.tool.pen_joint.full_identifier).qposadr[0]
        self.points: list[np.ndarray] = []
        self.times: list[float] = []
        self.peak_force = 0.0
        self.on = False
        self.series = {"pen_force": np.zeros(n_steps), "pen_compression": np.zeros(n_steps)}
        self._force, self._compression = self.series["pen_force"], self.series["pen_compression"]

    def step(self, k, time, contacts):
        force = contacts.task_force_by_geom.get(self.board)
        on_board = force is not None
        if on_board:  # one ink point per step
            self.points.append(contacts.task_position(self.board))
            self.times.append(time)
        else:
            force = 0.0
        self.peak_force = max(self.peak_force, force)
        self._force[k] = force
        self._compression[k] = self.data.qpos[self.pen_adr]
        if on_board != self.on:
            self.on = on_board
            kind = PEN_DOWN.kind if self.on else PEN_UP.kind
            self.log.add(time, kind, ("pen", "board"), force)

    def reward(self):
        return float(self.on)

    def summary(self, motion_end):
        times = np.asarray(self.times)
        n_motion = max(1, int(round(motion_end / self.dt)))
        fraction = min(1.0, int(np.count_nonzero(times <= motion_end + 1e-9)) / n_motion)
        return WriteSummary(
            pen_on_fraction=fraction,
            trace=np.asarray(self.points).reshape(-1, 3),
            trace_times=times,
            peak_force=self.peak_force,
            success=bool(fraction >= MIN_PEN_ON_FRACTION),
        )


WRITE = Skill(
    name="write",
    task=WriteTask,
    summary=WriteSummary,
    data="WRITING",
    placements=PLACEMENTS,
    success_text=lambda: (
        f"the pen's nib touches the board during at least {MIN_PEN_ON_FRACTION:.0%} of the motion"
    ),
    signal=SignalPlot(
        "pen_compression", "pen compression (mm)", 1e3, "Pen spring compression, per episode"
    ),
    report_column=ReportColumn(
        "pen on board",
        "pen_on_fraction",
        1.0,
        2,
        "the fraction of the motion with the nib on the board (no unit)",
    ),
    recorded={"pen_compression": RecordedSignal("pen_compression_m")},
    extra_cells=lambda summary: {"ink_points": len(summary.trace)},
    extra_columns=("ink_points",),
    trace="trace",
    pooled_starts=True,
    events=(PEN_DOWN, PEN_UP),
)
