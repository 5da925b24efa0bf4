"""Press: press the two buttons of the panel, first ``cap_0`` then ``cap_1``.

Every RAIL pressing demonstration presses two buttons in that order, so the panel
(:class:`envs.props.ButtonPanel`) has both and success is both pressed in that order.  A
press is the cap's travel rising to ``ButtonParams.press_threshold`` (released below
``release_threshold``: hysteresis).  Tool: the presser.

Series: ``button_travel`` (S, 2) m, ``button_force`` (S, 2) N (tool on each cap).
Observables: ``button_travel`` (2,) m.  Reward: the caps pressed so far in the panel's
order, as a fraction of the caps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from dm_control.composer.observation import observable

from envs.events import EventKind, HysteresisDetector
from envs.props import ButtonPanel, ButtonParams
from envs.skills.base import RecordedSignal, ReportColumn, SignalPlot, Skill
from envs.task import RailTask, TaskMonitor

#: A cap's travel rose to the press threshold / fell below the release threshold (the travel).
PRESS_ONSET = EventKind("press_onset", "travel", "m")
PRESS_RELEASE = EventKind("press_release", "travel", "m")

#: The RAIL object pose (position m, quaternion xyzw) of each placement.
PLACEMENTS = (
    (0.799, -0.282, 0.056, 0.018, -0.013, -0.663, 0.748),
    (0.727, -0.27, 0.057, 0.052, -0.02, 0.997, -0.053),
)


@dataclass
class ButtonScore:
    """One button of the panel.

    Attributes:
        onset_times: times (s) the cap travel rose to the press threshold.
        release_times: times (s) it fell below the release threshold.
        n_presses: number of press onsets.
        peak_travel: maximum cap travel, m.
        peak_force: maximum normal force of the tool on the cap, N.
    """

    onset_times: list[float] = field(default_factory=list)
    release_times: list[float] = field(default_factory=list)
    n_presses: int = 0
    peak_travel: float = 0.0
    peak_force: float = 0.0


@dataclass
class PressSummary:
    """Button panel scores.

    Attributes:
        buttons: one :class:`ButtonScore` per cap, in the demonstrated press order.
        n_presses: press onsets over all buttons.
        peak_travel: maximum travel over the caps, m.
        peak_force: maximum tool-cap normal force over the caps, N.
        in_order: every button was pressed, and their first presses came in panel order.
        success: ``in_order`` (every button pressed, in the demonstrated order).
    """

    buttons: list[ButtonScore] = field(default_factory=list)
    n_presses: int = 0
    peak_travel: float = 0.0
    peak_force: float = 0.0
    in_order: bool = False
    success: bool = False


class PressTask(RailTask):
    """Press the buttons of the panel (:class:`envs.props.ButtonPanel`), in order."""

    skill = "press"

    def __init__(self, obj, config=None, control="pose", params: ButtonParams | None = None):
        self._params = params or ButtonParams()
        super().__init__(obj, config, control)

    def _compose(self, obj):
        self.panel = ButtonPanel(obj, params=self._params)
        self._arena.attach(self.panel)

    def target_geoms(self):
        return list(self.panel.caps)

    def prop_geoms(self):
        return [self.panel.housing]

    def object_observables(self):
        return {"button_travel": observable.MJCFFeature("qpos", self.panel.slides)}

    def make_monitor(self, model, data, log, n_steps):
        return _PressMonitor(self.panel, model, data, log, n_steps)


class _PressMonitor(TaskMonitor):
    def __init__(self, panel: ButtonPanel, model, data, log, n_steps: int):
        self.qpos, self.log = data.qpos, log
        p = panel.params
        self._adr = [int(model.joint(j.full_identifier).qposadr[0]) for j in panel.slides]
        self.bodies = [model.body(b.full_identifier).id for b in panel.cap_bodies]
        self.names = [model.body(b).name for b in self.bodies]
        self.detectors = [
            HysteresisDetector(p.press_threshold, p.release_threshold) for _ in self.bodies
        ]
        self.scores = [ButtonScore() for _ in self.bodies]
        n = len(self.bodies)
        self.series = {
            "button_travel": np.zeros((n_steps, n)),
            "button_force": np.zeros((n_steps, n)),
        }
        self._travel, self._force = self.series["button_travel"], self.series["button_force"]

    def step(self, k, time, contacts):
        # The step's values go straight into the series' rows (the peaks are taken from
        # them); qpos.item gives each travel as a Python float, the cheapest read.
        by_body = contacts.task_force_by_body
        if by_body:
            force = self._force[k]
            for i, body in enumerate(self.bodies):
                force[i] = by_body.get(body, 0.0)
        travel, qpos = self._travel[k], self.qpos
        for i, adr in enumerate(self._adr):
            travel[i] = value = qpos.item(adr)
            edge = self.detectors[i].update(value)
            if edge > 0:
                self.scores[i].onset_times.append(time)
                self.log.add(time, PRESS_ONSET.kind, (self.names[i],), value)
            elif edge < 0:
                self.scores[i].release_times.append(time)
                self.log.add(time, PRESS_RELEASE.kind, (self.names[i],), value)

    def reward(self):
        in_order, last = 0, -np.inf
        for score in self.scores:
            if not score.onset_times or score.onset_times[0] <= last:
                break
            in_order, last = in_order + 1, score.onset_times[0]
        return in_order / len(self.scores)

    def summary(self, motion_end):
        # The largest value of each column, and 0: the running np.maximum from zeros the
        # peaks are.  A positive maximum has one bit pattern whichever element gives it;
        # "+ 0.0" makes a zero maximum +0.0, as np.maximum(+0.0, -0.0) gives.  The rows of
        # steps not taken are zeros: they change neither.
        peak_travel = self._travel.max(axis=0, initial=0.0) + 0.0
        peak_force = self._force.max(axis=0, initial=0.0) + 0.0
        for score, travel, force in zip(self.scores, peak_travel, peak_force, strict=True):
            score.n_presses = len(score.onset_times)
            score.peak_travel, score.peak_force = float(travel), float(force)
        firsts = [s.onset_times[0] for s in self.scores if s.onset_times]
        in_order = len(firsts) == len(self.scores) and bool(np.all(np.diff(firsts) > 0))
        return PressSummary(
            buttons=self.scores,
            n_presses=sum(s.n_presses for s in self.scores),
            peak_travel=float(peak_travel.max()),
            peak_force=float(peak_force.max()),
            in_order=in_order,
            success=in_order,
        )


def _extra_cells(summary: PressSummary) -> dict:
    buttons = summary.buttons
    cells = {f"cap_{k}_presses": buttons[k].n_presses if k < len(buttons) else 0 for k in range(2)}
    onsets = [t for b in buttons for t in b.onset_times]
    return cells | {"first_onset": min(onsets) if onsets else ""}


def _success_text() -> str:
    press_mm = 1e3 * ButtonParams().press_threshold
    return (f"both caps pressed (a press: the cap travels at least {press_mm:g} mm), the first "
            "press of each in the demonstrated (panel) order")  # fmt: skip


PRESS = Skill(
    name="press",
    task=PressTask,
    summary=PressSummary,
    data="PRESSING",
    placements=PLACEMENTS,
    success_text=_success_text,
    signal=SignalPlot(
        "button_travel",
        "cap travel (mm)",
        1e3,
        "Cap travel per episode (one colour per episode): first cap solid, second dashed; "
        "dotted: the press threshold",
        threshold=ButtonParams().press_threshold,
    ),  # fmt: skip
    report_column=ReportColumn(
        "presses (mean)",
        "n_presses",
        1.0,
        2,
        "press onsets per episode over both caps (a count)",
    ),
    recorded={
        "button_travel": RecordedSignal("button_travel_m", "cap"),
        "button_force": RecordedSignal("contact_force_n", "cap"),
    },
    extra_cells=_extra_cells,
    extra_columns=("cap_0_presses", "cap_1_presses", "first_onset"),
    events=(PRESS_ONSET, PRESS_RELEASE),
)
