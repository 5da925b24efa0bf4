"""The episode's parameters: one object owns the control period, the rates and the tolerances.

Every clock of a scene derives from :class:`EpisodeConfig`: the physics timestep and the
control period are ``dt``; the IK (the mink tracker) runs every ``ik_period`` control steps,
which is also the control period of an :func:`envs.make` environment (one action per IK
solve); the trajectory is sampled every ``dt``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from envs.tracker import TrackerConfig

#: The simulation modes of an episode: "dynamic" (position servos with velocity
#: feed-forward, physics stepped) or "kinematic" (the arm placed on the IK solution, nothing
#: else moves: for tracking checks only).
MODES = ("dynamic", "kinematic")


@dataclass(frozen=True)
class EpisodeConfig:
    """Episode parameters (units: s, m, rad).

    Attributes:
        dt: physics timestep and control-step period, s.
        ramp_in, ramp_out, hold: trajectory ramps and end hold, s (see
            :func:`envs.trajectory.time_parametrize`).
        settle: dynamic-mode hold at the start pose before tracking, s.
        ik_period: control steps per IK solve.  The IK solves for the target at the end
            of each period; in between, the servo targets follow the solution's joint
            velocity (linear interpolation in joint space, exact at the solves).
        ik_tolerance: reference tip error above which an IK solve counts as a failure, m.
        follow_tolerance: reference tip error that ends the episode ("ik: cannot
            follow"), m.
        joint_limit_margin: distance to a joint range limit counted as a hit, rad.
        max_tracking_error: the largest tool-tip tracking error of a valid episode, m (see
            :func:`envs.episode.validity`).
        record: keep the per-step :class:`envs.episode.TimeSeries` and the scene geometry in
            the result (off for benchmarks).
        tracker: the mink tracker's costs and limits.
    """

    dt: float = 0.002
    ramp_in: float = 0.5
    ramp_out: float = 0.3
    hold: float = 0.5
    settle: float = 0.2
    ik_period: int = 4
    ik_tolerance: float = 0.001
    follow_tolerance: float = 0.02
    joint_limit_margin: float = np.radians(1.0)
    max_tracking_error: float = 0.03
    record: bool = True
    tracker: TrackerConfig = field(default_factory=TrackerConfig)

    def __post_init__(self) -> None:
        if not (isinstance(self.ik_period, int) and self.ik_period >= 1):
            raise ValueError(f"ik_period must be an integer >= 1, got {self.ik_period!r}")
        if not self.dt > 0:
            raise ValueError(f"dt must be > 0, got {self.dt}")
        if self.settle < 0:
            raise ValueError(f"settle must be >= 0, got {self.settle}")

    @property
    def ik_dt(self) -> float:
        """The IK period (the control period of an environment), s."""
        return self.ik_period * self.dt

    @property
    def settle_steps(self) -> int:
        """Physics steps of the start hold."""
        return int(round(self.settle / self.dt))
