"""The RAIL scene as a composer task: what every skill's scene composes, steps and scores.

:class:`RailTask` composes the :class:`envs.props.Table` arena, the :class:`envs.robot.UR5e`
and an :class:`envs.tools.Tool` on its flange; a skill's subclass (:mod:`envs.skills`)
composes its props from the RAIL object pose and makes its :class:`TaskMonitor`.  The task
implements composer's hooks, so the same object is stepped by the episode runner
(:mod:`envs.episode`) and by a ``composer.Environment`` (:func:`envs.make`):

* ``initialize_episode``: the arm at :attr:`RailTask.start_q` (home by default, plus
  ``joint_noise`` drawn from the environment's random state), at rest, servos on it; the
  skill's :meth:`RailTask.prepare_start`; in dynamic mode a hold of ``settle`` s; then the
  controller, the contact monitor and the skill's monitor start.
* ``before_step``: the action checked (:func:`envs.control.check_action`: a malformed
  action raises ``ValueError`` and changes nothing) and handed to the controller
  (:mod:`envs.control`); ``before_substep``: the servo targets of the substep.
* ``after_substep``: the instability check, the contacts, the skill's monitor.
* ``after_step``: in an environment, MuJoCo warnings that made dm_control end the episode as
  divergent become :attr:`RailTask.failure` ("unstable: ...").
* ``get_reward``: the skill's score (:meth:`TaskMonitor.reward`, in [0, 1]);
  ``should_terminate_episode``: the episode cannot go on (:attr:`RailTask.failure`).

Observables (all enabled): ``joint_positions`` (6,) rad, ``joint_velocities`` (6,) rad/s,
``tool_tip_position`` (3,) m, ``tool_tip_quaternion`` (4,) xyzw, and the skill's object
state (:meth:`RailTask.object_observables`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import mujoco
import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable
from dm_env import specs

from envs.config import EpisodeConfig
from envs.control import CONTROL_EVENTS, ArmBinding, check_action, make_controller
from envs.events import (
    CONTACT_EVENTS,
    ROLE_ARM,
    ROLE_PROP,
    ROLE_SUPPORT,
    ROLE_TARGET,
    ROLE_TOOL,
    ROLE_WORKING,
    ContactMonitor,
    EventKind,
    EventLog,
)
from envs.props import Table
from envs.robot import HOME_Q, UR5e
from envs.tools import Tool

_INSTABILITY_WARNINGS = np.array(
    [
        int(mujoco.mjtWarning.mjWARN_BADQACC),
        int(mujoco.mjtWarning.mjWARN_BADQPOS),
        int(mujoco.mjtWarning.mjWARN_BADQVEL),
    ]
)
#: MuJoCo flagged an unstable state (no magnitude).
UNSTABLE = EventKind("unstable")
#: The events every task logs, whatever its skill (a skill's own: ``Skill.events``).
TASK_EVENTS = (*CONTACT_EVENTS, *CONTROL_EVENTS, UNSTABLE)
_UNSTABLE = "MuJoCo flagged non-finite or huge positions, velocities or accelerations"
_WARNING_NAMES = list(mujoco.mjtWarning.__members__)
#: The tool-tip positions a pose action may ask for, m (a box around the arm's reach).
POSE_ACTION_BOUNDS = (np.array([-1.0, -1.0, -0.1]), np.array([1.0, 1.0, 1.2]))


class TaskMonitor:
    """Per-step scorer of one task.

    :meth:`step` is called once per physics step ``k`` (from 0) after the
    :class:`envs.events.ContactMonitor`; it fills :attr:`series` (name -> array with
    ``n_steps`` rows, documented per task) and logs the task's events.  :meth:`reward` is the
    skill's score now; :meth:`summary` the task's summary dataclass.
    """

    series: dict[str, np.ndarray]

    def step(self, k: int, time: float, contacts: ContactMonitor) -> None:
        raise NotImplementedError

    def reward(self) -> float:
        """The skill's score at this step, in [0, 1]."""
        raise NotImplementedError

    def summary(self, motion_end: float):
        """The summary; ``motion_end`` (s) is when the path's motion ends and the hold begins."""
        raise NotImplementedError


@dataclass
class EpisodeState:
    """What one episode of a task accumulates: the event log, the contact and task monitors,
    the physics steps scored, and why it stopped ('' while it runs)."""

    log: EventLog
    contacts: ContactMonitor
    monitor: TaskMonitor
    steps: int = 0
    failure: str = ""


class RailTask(composer.Task):
    """Base scene: table arena, UR5e on its mount at the origin, a tool on the flange.

    Args:
        obj: RAIL object pose (7,): position m + quaternion xyzw (or RAIL's (N, 7) form).
        config: the episode's clocks and tolerances (the physics timestep is ``config.dt``;
            an environment's control period is ``config.ik_dt``).
        control: ``"pose"`` (tool-tip pose actions, through the mink tracker) or ``"joint"``
            (joint position targets); see :mod:`envs.control`.

    Attributes set before an episode: ``start_q`` (6,) rad, ``joint_noise`` (rad, the half
    width of a uniform perturbation of ``start_q``), ``mode`` ("dynamic" or "kinematic":
    kinematic skips the settle hold), ``series_steps`` (rows of the monitors' series).
    """

    skill: ClassVar[str] = ""
    tool_kind: ClassVar[str] = "presser"

    def __init__(
        self, obj: np.ndarray, config: EpisodeConfig | None = None, control: str = "pose"
    ) -> None:
        self.config = cfg = config or EpisodeConfig()
        self._arena = Table(timestep=cfg.dt)
        self.robot = UR5e()
        self.tool = Tool(kind=self.tool_kind)
        self.robot.attach(self.tool, self.robot.attachment_site)
        self._arena.attach(self.robot)
        self._compose(np.asarray(obj, dtype=float))
        self.set_timesteps(control_timestep=cfg.ik_dt, physics_timestep=cfg.dt)
        self.controller = make_controller(control, self.tool.kind, cfg)
        self.start_q = HOME_Q.copy()
        self.joint_noise = 0.0
        self.mode = "dynamic"
        self.series_steps = 0
        self.state: EpisodeState | None = None
        self._physics: mjcf.Physics | None = None
        self._observables = self._make_observables()

    # ------------------------------------------------------------------ composition
    def _compose(self, obj: np.ndarray) -> None:
        """Build the skill's props from the object pose and attach them to the arena."""
        raise NotImplementedError

    @property
    def root_entity(self) -> Table:
        return self._arena

    @property
    def physics(self) -> mjcf.Physics:
        """The scene compiled, once (the runner's; an environment compiles its own)."""
        if self._physics is None:
            self._physics = mjcf.Physics.from_mjcf_model(self._arena.mjcf_model)
        return self._physics

    def target_geoms(self) -> list:
        """Geoms the tool is meant to touch (none by default)."""
        return []

    def prop_geoms(self) -> list:
        """Geoms of the props that the tool must not touch (none by default)."""
        return []

    def geom_roles(self, model: mujoco.MjModel) -> np.ndarray:
        """Role (``envs.events.ROLE_*``) of every geom of the compiled scene, (ngeom,)."""
        roles = np.zeros(model.ngeom, dtype=np.int8)

        def ids(elements) -> list[int]:
            return [model.geom(g.full_identifier).id for g in elements]

        roles[ids(self.robot.collision_geoms)] = ROLE_ARM
        roles[ids(self.tool.collision_geoms)] = ROLE_TOOL
        roles[ids([self.tool.working_geom])] = ROLE_WORKING
        roles[ids(self._arena.support_geoms)] = ROLE_SUPPORT
        roles[ids(self.prop_geoms())] = ROLE_PROP
        roles[ids(self.target_geoms())] = ROLE_TARGET
        return roles

    def prepare_start(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Called with the arm just placed at its start pose (placing moves nothing
        else): resolve what the placement left inconsistent.  Nothing by default."""

    def make_monitor(
        self, model: mujoco.MjModel, data: mujoco.MjData, log: EventLog, n_steps: int
    ) -> TaskMonitor:
        raise NotImplementedError

    # ------------------------------------------------------------------ observables, spec
    def object_observables(self) -> dict[str, observable.Observable]:
        """The skill's object state (none by default)."""
        return {}

    def _make_observables(self) -> dict[str, observable.Observable]:
        tip = self.tool.tip_site

        def tip_quaternion(physics) -> np.ndarray:
            wxyz = np.empty(4)
            mujoco.mju_mat2Quat(wxyz, physics.bind(tip).xmat)
            return wxyz[[1, 2, 3, 0]]

        found = {
            "joint_positions": observable.MJCFFeature("qpos", self.robot.joints),
            "joint_velocities": observable.MJCFFeature("qvel", self.robot.joints),
            "tool_tip_position": observable.MJCFFeature("xpos", tip),
            "tool_tip_quaternion": observable.Generic(tip_quaternion),
            **self.object_observables(),
        }
        for item in found.values():
            item.enabled = True
        return found

    @property
    def task_observables(self) -> dict[str, observable.Observable]:
        return self._observables

    def action_spec(self, physics) -> specs.BoundedArray:
        """Pose control: (7,) tool-tip position m (within :data:`POSE_ACTION_BOUNDS`) and
        orientation quaternion xyzw (each component in [-1, 1], norm >= 1e-6; normalised),
        reached at the end of the control period.  Joint control: (6,) joint position
        targets within the joint ranges, rad.  An action that is not a finite real array of
        this shape within these bounds raises ``ValueError`` at ``env.step``
        (:func:`envs.control.check_action`)."""
        if self.controller.action_size == 7:
            low, high = POSE_ACTION_BOUNDS
            return specs.BoundedArray((7,), np.float64, np.r_[low, -np.ones(4)],
                                      np.r_[high, np.ones(4)], name="tip_pose")  # fmt: skip
        ranges = physics.bind(self.robot.joints).range
        return specs.BoundedArray((6,), np.float64, ranges[:, 0].copy(), ranges[:, 1].copy(),
                                  name="joint_targets")  # fmt: skip

    # ------------------------------------------------------------------ the episode's hooks
    def initialize_episode(self, physics, random_state) -> None:
        """Arm at home, then at :attr:`start_q`, settled; the monitors start."""
        model, data = physics.model.ptr, physics.data.ptr
        self.arm = arm = self.place_home(model, data)
        # MuJoCo's warning counters (mjNWARNING,): a view of the data, current at every step.
        self._warnings = warning = data.warning.number
        self._instability_before = warning[_INSTABILITY_WARNINGS].copy()
        q = np.array(self.start_q, dtype=float)
        if self.joint_noise:
            q = q + random_state.uniform(-self.joint_noise, self.joint_noise, 6)
        data.qpos[arm.qpos] = q
        data.qvel[arm.qvel] = 0.0
        data.ctrl[arm.ctrl] = q
        mujoco.mj_forward(model, data)
        self.prepare_start(model, data)
        if self.mode == "dynamic":
            for _ in range(self.config.settle_steps):
                mujoco.mj_step(model, data)
        log = EventLog()
        self.controller.reset(q, log)
        self.controller.bind(arm)
        failure = ""
        if self._unstable():
            failure = f"unstable: {_UNSTABLE} while settling at the start pose"
        self._warnings_seen = warning.tobytes()
        self._warnings_at_step = warning.copy()
        contacts = ContactMonitor(model, data, self.geom_roles(model), log)
        monitor = self.make_monitor(model, data, log, self.series_steps)
        self.state = EpisodeState(log, contacts, monitor, failure=failure)
        self._data, self._substep = data, 0

    def place_home(self, model: mujoco.MjModel, data: mujoco.MjData) -> ArmBinding:
        """Reset the scene: arm at HOME_Q at rest, servos on it; the arm's binding."""
        arm = ArmBinding.of(self.robot, model)
        mujoco.mj_resetData(model, data)
        data.qpos[arm.qpos] = HOME_Q
        data.ctrl[arm.ctrl] = HOME_Q
        mujoco.mj_forward(model, data)
        return arm

    def _unstable(self) -> bool:
        return bool((self._warnings[_INSTABILITY_WARNINGS] > self._instability_before).any())

    def begin_period(self, action: np.ndarray, steps: int) -> None:
        """Hand ``action`` to the controller for the next ``steps`` physics steps."""
        self.controller.begin_period(action, steps, (self.state.steps + 1) * self.config.dt)
        self._substep = 0

    def next_reference(self) -> tuple[np.ndarray, np.ndarray]:
        """The next substep's ``(q_ref, v_ref)`` (6,) rad, rad/s."""
        self._substep += 1
        self.q_ref, v_ref = self.controller.reference(self._substep)
        return self.q_ref, v_ref

    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The action spec's ``(low, high)``, as :meth:`action_spec` gives them."""
        if self.controller.action_size == 7:
            low, high = POSE_ACTION_BOUNDS
            return np.r_[low, -np.ones(4)], np.r_[high, np.ones(4)]
        return self.arm.range[:, 0], self.arm.range[:, 1]

    def before_step(self, physics, action, random_state) -> None:
        """The environment's action, checked (``ValueError`` for a malformed one, before
        anything changes), to the controller."""
        action = check_action(action, self.controller.action_size, *self.action_bounds())
        self._warnings_at_step = self._warnings.copy()
        self.begin_period(action, self.physics_steps_per_control_step)

    def after_step(self, physics, random_state) -> None:
        """In an environment: a MuJoCo warning during the step made dm_control end the
        episode as divergent (its physics errors are not raised); say so in :attr:`failure`."""
        state = self.state
        if state is None or state.failure or self.controller.failure:
            return
        new = self._warnings > self._warnings_at_step
        if new.any():
            names = ", ".join(np.compress(new, _WARNING_NAMES))
            now = state.steps * self.config.dt
            state.failure = f"unstable: MuJoCo warned {names} near t = {now:.3f} s"
            state.log.add(now, UNSTABLE.kind)

    def before_substep(self, physics, action, random_state) -> None:
        """Servo targets with velocity feed-forward: ``ctrl = q_ref + (kv / kp) v_ref``."""
        if not self.controller.solved:
            return  # no reference this period: the servos hold the last one
        q_ref, v_ref = self.next_reference()
        self._data.ctrl[self.arm.ctrl] = q_ref + self.arm.feed_forward * v_ref

    def after_substep(self, physics, random_state) -> None:
        """Score the physics step just taken (nothing once the episode has failed)."""
        state = self.state
        if state.failure:
            return
        now = (state.steps + 1) * self.config.dt
        # The counters' bytes: cheaper than their sum, and they change whenever a counter
        # does (also when MuJoCo's reset after a bad state leaves the sum unchanged).
        warnings_now = self._warnings.tobytes()
        if warnings_now != self._warnings_seen:
            self._warnings_seen = warnings_now
            if self._unstable():
                state.failure = f"unstable: {_UNSTABLE} at t = {now:.3f} s"
                state.log.add(now, UNSTABLE.kind)
                return
        k = state.steps
        state.steps += 1
        state.contacts.step(now)
        state.monitor.step(k, now, state.contacts)

    @property
    def failure(self) -> str:
        """Why the episode cannot go on: the physics or the controller ('' while it can)."""
        return (self.state.failure if self.state else "") or self.controller.failure

    def get_reward(self, physics) -> float:
        """The skill's score now (:meth:`TaskMonitor.reward`)."""
        return self.state.monitor.reward() if self.state else 0.0

    def should_terminate_episode(self, physics) -> bool:
        return bool(self.failure)

    def finish(self, motion_end: float):
        """End the open contact intervals and return the task's summary."""
        self.state.contacts.close()
        return self.state.monitor.summary(motion_end=motion_end)


def compile_task(task: RailTask) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Compile a task's scene with the arm at home, at rest: (MjModel, MjData)."""
    physics = mjcf.Physics.from_mjcf_model(task.root_entity.mjcf_model)
    model, data = physics.model.ptr, physics.data.ptr
    task.place_home(model, data)
    return model, data
