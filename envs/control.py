"""The arm's controllers: what an action becomes at the servos.

A control period is ``n`` physics steps of ``dt`` (``EpisodeConfig.ik_period`` in an
environment; the runner's last period may be shorter).  :meth:`Controller.begin_period`
takes the action at its start; :meth:`Controller.reference` then gives, for substep
``i = 1..n``, the servo reference ``q_ref`` (6,) rad and its velocity ``v_ref`` (6,)
rad/s; the task sends ``ctrl = q_ref + (kv / kp) v_ref`` to the position servos (velocity
feed-forward).

* :class:`PoseController` (action (7,): tool-tip position m, orientation quaternion xyzw,
  the pose to reach at the period's end): one mink QP (:class:`envs.tracker.Tracker`) per
  period gives ``v_ref``; ``q_ref`` moves linearly in joint space from the period's start,
  exact at the solve.  It counts IK failures (the reference tip more than ``ik_tolerance``
  from the target, or no QP solution) and joint-limit hits, and sets ``failure`` when the
  episode cannot go on (no QP solution; reference tip more than ``follow_tolerance`` off).
* :class:`JointController` (action (6,): joint position targets, rad): ``q_ref`` moves
  linearly from the previous target to the new one over the period, ``v_ref`` its slope.

:func:`check_action` is what an environment's step does first (``RailTask.before_step``): an
action that is not a real, finite array of the controller's shape, within the action spec's
bounds (pose: a non-zero quaternion too), raises ``ValueError`` naming what was expected,
before anything of the episode changes (the episode goes on with the next valid action).  A
well-formed action that the arm cannot reach ends the episode with ``failure`` saying why.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from envs.config import EpisodeConfig
from envs.events import EventKind, EventLog
from envs.robot import JOINT_NAMES
from envs.tracker import StartResult, Tracker

#: A joint of the IK solution entered the margin of its range (the joint's angle).
JOINT_LIMIT = EventKind("joint_limit", "angle", "rad")
#: The IK reference tip is more than ``follow_tolerance`` from the target (that distance).
IK_CANNOT_FOLLOW = EventKind("ik_cannot_follow", "reference tip error", "m")
#: The events the controllers log.
CONTROL_EVENTS = (JOINT_LIMIT, IK_CANNOT_FOLLOW)


@dataclass(frozen=True)
class ArmBinding:
    """Where the arm lives in a compiled scene: slices of qpos, qvel and ctrl, the servos'
    velocity feed-forward gains kv / kp (6,) s, and the joint ranges (6, 2) rad."""

    qpos: slice
    qvel: slice
    ctrl: slice
    feed_forward: np.ndarray
    range: np.ndarray

    @classmethod
    def of(cls, robot, model: mujoco.MjModel) -> ArmBinding:
        """The binding of a :class:`envs.robot.UR5e` entity in ``model``."""
        joints = [model.joint(j.full_identifier).id for j in robot.joints]
        actuators = [model.actuator(a.full_identifier).id for a in robot.actuators]
        slices = []
        for indices in (model.jnt_qposadr[joints], model.jnt_dofadr[joints], actuators):
            if not np.all(np.diff(indices) == 1):
                raise RuntimeError("the arm's joints and actuators must be contiguous")
            slices.append(slice(int(indices[0]), int(indices[0]) + 6))
        servos = slices[2]
        feed_forward = -model.actuator_biasprm[servos, 2] / model.actuator_gainprm[servos, 0]
        return cls(*slices, feed_forward=feed_forward, range=model.jnt_range[joints].copy())


#: What an action of each size is, for the messages of :func:`check_action`.
ACTION_MEANING = {
    7: "(7,) tool-tip pose: position x, y, z m (robot base frame) + quaternion x, y, z, w",
    6: "(6,) joint position targets, rad",
}
#: A pose action's quaternion norm must be at least this.
MIN_QUATERNION_NORM = 1e-6
#: A pose action's quaternion whose norm is 1 within this is used as given, bit for bit (a
#: float32 one included); another is normalised (the tracker's pose error assumes unit norm).
UNIT_NORM_TOLERANCE = 1e-6


def check_action(
    action, size: int, low: np.ndarray | None = None, high: np.ndarray | None = None
) -> np.ndarray:
    """The action as a float64 ``(size,)`` array, or ``ValueError`` naming the action.

    Refused: anything but a real numeric array (bool, complex, object, strings), another shape,
    NaN or inf, a value outside ``[low, high]`` (the action spec's bounds, when given), and for
    a pose action (``size == 7``) a quaternion of norm below :data:`MIN_QUATERNION_NORM`.  A pose
    action's quaternion is normalised when its norm is not 1 within :data:`UNIT_NORM_TOLERANCE`.
    """
    meaning = ACTION_MEANING.get(size, f"({size},) array")
    expected = f"expected a finite real array {meaning}"
    try:
        array = np.asarray(action)
    except Exception as exc:  # noqa: BLE001  (ragged sequences and the like)
        raise ValueError(f"action: {expected}; got {type(action).__name__} ({exc})") from None
    if array.dtype.kind not in "iuf":
        raise ValueError(f"action: {expected}; got dtype {array.dtype}")
    if array.shape != (size,):
        raise ValueError(f"action: {expected}; got shape {array.shape}")
    array = array.astype(np.float64, copy=True)
    if not np.isfinite(array).all():
        raise ValueError(f"action: {expected}; got non-finite values {array.tolist()}")
    if low is not None and high is not None:
        outside = (array < low) | (array > high)
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            raise ValueError(
                f"action: {expected}, within the action spec's bounds; value {i} is "
                f"{array[i]!r}, outside [{low[i]!r}, {high[i]!r}]"
            )
    if size == 7:
        norm = float(np.linalg.norm(array[3:]))
        if not norm >= MIN_QUATERNION_NORM:
            raise ValueError(
                f"action: {expected}; the quaternion {array[3:].tolist()} has norm {norm!r} "
                f"(at least {MIN_QUATERNION_NORM} needed)"
            )
        if abs(norm - 1.0) > UNIT_NORM_TOLERANCE:
            array[3:] /= norm
    return array


class Controller:
    """Base of the controllers (see the module docstring).

    Attributes:
        ik_failures, joint_limit_hits, ik_fallbacks: counts over the episode.
        failure: why the episode cannot go on ('' while it can).
        solved: the last :meth:`begin_period` produced a reference (False: stop before
            stepping the physics).
    """

    #: The action's length.
    action_size: int = 0

    def __init__(self, config: EpisodeConfig) -> None:
        self.config = config
        self.reset(np.zeros(6), EventLog())

    def reset(self, q: np.ndarray, log: EventLog) -> None:
        """Start an episode with the arm at ``q`` (6,) rad, logging to ``log``."""
        self.log = log
        self.q_from = np.array(q, dtype=float)
        self.v_ref = np.zeros(6)
        self.ik_failures = self.joint_limit_hits = 0
        self.failure = ""
        self.solved = True

    def bind(self, arm: ArmBinding) -> None:
        """The compiled scene's arm (its joint ranges), after :meth:`reset`."""

    @property
    def ik_fallbacks(self) -> int:
        return 0

    def begin_period(self, action: np.ndarray, steps: int, now: float) -> None:
        """Take ``action`` for the next ``steps`` physics steps; ``now``: the time of the
        period's first step, s (for the event log)."""
        raise NotImplementedError

    def reference(self, substep: int) -> tuple[np.ndarray, np.ndarray]:
        """``(q_ref, v_ref)`` (6,) rad, rad/s at the end of substep ``1..steps``."""
        return self.q_from + self.v_ref * (substep * self.config.dt), self.v_ref


class PoseController(Controller):
    """Tool-tip pose targets through the mink tracker (see the module docstring).

    Args:
        tool_kind: the tool on the flange (the IK model's tool).
        config: the episode's parameters (dt, tolerances, the tracker's costs).
    """

    action_size = 7

    def __init__(self, tool_kind: str, config: EpisodeConfig) -> None:
        self.tracker = Tracker(tool_kind, config.tracker)
        self._near_limit = np.zeros(6, dtype=bool)
        self._lower, self._upper = np.full(6, -np.inf), np.full(6, np.inf)
        super().__init__(config)

    def solve_start(self, position: np.ndarray, quat_xyzw: np.ndarray) -> StartResult:
        """The start IK to a first pose from the home posture (see :mod:`envs.tracker`); an
        episode's count of fallback solves starts here."""
        self.tracker.fallbacks = 0
        return self.tracker.solve_start(position, quat_xyzw)

    def reset(self, q, log) -> None:
        super().reset(q, log)
        if not np.array_equal(self.tracker.q, q):
            self.tracker.configuration.update(np.array(q, dtype=float))
        self.q_from = self.tracker.q.copy()
        self._near_limit = np.zeros(6, dtype=bool)

    def bind(self, arm: ArmBinding) -> None:
        self._lower = arm.range[:, 0] + self.config.joint_limit_margin
        self._upper = arm.range[:, 1] - self.config.joint_limit_margin

    @property
    def ik_fallbacks(self) -> int:
        return self.tracker.fallbacks

    def begin_period(self, action, steps, now) -> None:
        cfg, tracker = self.config, self.tracker
        position, quat = action[:3], action[3:7]
        self.q_from[:] = tracker.q
        try:
            self.v_ref = tracker.step(position, quat, dt=steps * cfg.dt)
        except mink.NoSolutionFound as exc:
            self.ik_failures += 1
            self.failure = f"ik: no QP solution ({exc})"
            self.solved = False
            return
        self._check_limits(now)
        ref_error = tracker.tip_position() - position
        ref_err2 = float(ref_error @ ref_error)
        if ref_err2 > cfg.ik_tolerance**2:
            self.ik_failures += 1
            if ref_err2 > cfg.follow_tolerance**2:
                self.failure = (
                    f"ik: cannot follow (reference tip {np.sqrt(ref_err2) * 1e3:.1f} mm "
                    f"from the target at t = {now + (steps - 1) * cfg.dt:.3f} s)"
                )
                self.log.add(now, IK_CANNOT_FOLLOW.kind, (), np.sqrt(ref_err2))

    def _check_limits(self, now: float) -> None:
        q = self.tracker.q
        near = (q < self._lower) | (q > self._upper)
        if near.any() or self._near_limit.any():
            for j in np.flatnonzero(near & ~self._near_limit):
                self.joint_limit_hits += 1
                self.log.add(now, JOINT_LIMIT.kind, (JOINT_NAMES[j],), float(q[j]))
            self._near_limit = near


class JointController(Controller):
    """Joint position targets (6,) rad, reached linearly over the period."""

    action_size = 6

    def begin_period(self, action, steps, now) -> None:
        target = np.asarray(action, dtype=float)[:6]
        self.q_from = self._target
        self.v_ref = (target - self.q_from) / (steps * self.config.dt)
        self._target = target.copy()

    def reset(self, q, log) -> None:
        super().reset(q, log)
        self._target = self.q_from.copy()


def make_controller(control: str, tool_kind: str, config: EpisodeConfig) -> Controller:
    """``"pose"`` (:class:`PoseController`) or ``"joint"`` (:class:`JointController`)."""
    if control == "pose":
        return PoseController(tool_kind, config)
    if control == "joint":
        return JointController(config)
    raise ValueError(f"control must be 'pose' or 'joint', got {control!r}")
