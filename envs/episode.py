"""Run one episode: a path, a skill and an object pose in, an :class:`EpisodeResult` out.

Loop, one iteration per control step of ``dt`` = 2 ms (physics at the same 2 ms):

1. the trajectory (:mod:`envs.trajectory`) gives the target tip pose of the step's end;
2. every ``ik_period`` control steps (default 4: IK at 125 Hz) the tracker
   (:mod:`envs.tracker`) solves one mink QP for the target at the end of the period,
   with joint velocity v_ref; in between, the reference q_ref follows v_ref (linear in
   joint space, exact at the solves).  Measured on RAIL demonstrations: IK every step
   runs a press episode at about 10x real time on one core, every 4th step at about 20x
   (``python -m experiments.bench sim``); the kinematic RMS tracking error grows from
   0.2 um to 4 um, the dynamic one (0.2..0.6 mm, servo lag) does not change;
3. ``mode="dynamic"`` (the default): the position servos get
   ``ctrl = q_ref + (kv / kp) v_ref``, i.e. a PD on position and velocity error
   (velocity feed-forward), then one ``mj_step``.  ``mode="kinematic"``:
   ``qpos = q_ref``, ``qvel = v_ref``, ``mj_forward``: the arm is placed exactly and
   contacts are detected, but nothing moves the props (no button travels, no block
   slides, the pen keeps its start compression): for fast tracking tests;
4. monitors: contacts (:mod:`envs.events`), the task's scores (:mod:`envs.tasks`), the
   tool-tip tracking error (actual tip vs target, m), IK failures, joint-limit hits and
   the stability of the simulation.

Before tracking, the start IK converges to the path's first pose from the home posture
and the simulated arm is placed there; in dynamic mode it then holds for ``settle`` s
(not scored) so the servos and the pen spring settle.

An episode that fails ends with ``reason`` set, never with an exception:
``path: ...`` (the path is not a finite (M, 3) array of at least 2 nodes), ``start: ...``
(the start IK did not converge, or converged on the wrong branch), ``ik: no QP
solution``, ``ik: cannot follow`` (reference tip more than ``follow_tolerance`` from the
target), ``unstable: ...`` (MuJoCo flagged non-finite or huge positions, velocities or
accelerations, and reset its state), ``error: ...`` for anything unexpected.  Arguments that are
wrong whatever the path (skill, mode, object pose, demonstration times) raise
ValueError.
"""

from __future__ import annotations

import logging
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import mink
import mujoco
import numpy as np

from envs.events import ContactMonitor, Event, EventLog
from envs.geometry import GeomDescription, scene_geometry
from envs.props import check_pose
from envs.robot import JOINT_NAMES
from envs.tasks import SKILL_TOOLS, RailTask, canonical_skill, compile_task, make_task
from envs.tracker import StartResult, Tracker, TrackerConfig
from envs.trajectory import Trajectory, node_times, time_parametrize

logger = logging.getLogger(__name__)

#: Tool-down orientation of the tip frame (xyzw): flange z along world -z, x along world x.
TOOL_DOWN_XYZW = np.array([1.0, 0.0, 0.0, 0.0])
MODES = ("dynamic", "kinematic")
_INSTABILITY_WARNINGS = np.array(
    [
        int(mujoco.mjtWarning.mjWARN_BADQACC),
        int(mujoco.mjtWarning.mjWARN_BADQPOS),
        int(mujoco.mjtWarning.mjWARN_BADQVEL),
    ]
)

_UNSTABLE = "MuJoCo flagged non-finite or huge positions, velocities or accelerations"

#: Called after every control step with (time s, model, data).
StepCallback = Callable[[float, mujoco.MjModel, mujoco.MjData], None]


@dataclass(frozen=True)
class EpisodeConfig:
    """Episode parameters.

    Attributes:
        dt: control and physics period, s.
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
            :func:`validity`).
        record: keep the per-step :class:`TimeSeries` and the scene geometry in the
            result (off for benchmarks).
        tracker: tracker parameters (its ``dt`` is overridden by ``dt``).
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


@dataclass
class TimeSeries:
    """Per-step record of an episode, S control steps (row i: the state at ``time[i]``).

    Attributes:
        time: (S,) s from the start of tracking.
        q: actual joint angles (S, 6), rad; q_ref: IK reference (S, 6), rad.
        target: tip target (S, 3), m; tip: actual tool tip (S, 3), m.
        contact_force: total normal force of the tool's working geom on the task
            targets (S,), N.
        task: the task's series, e.g. ``button_travel`` (S, n_caps) m, ``block_pos``
            (S, 3) m, ``pen_force`` (S,) N (documented on each task class of
            :mod:`envs.tasks`).
        body_names: MuJoCo body names (nbody,), the index of ``body_pos``/``body_quat``.
        body_pos: world positions of all bodies (S, nbody, 3), m.
        body_quat: world orientations of all bodies (S, nbody, 4), xyzw.
    """

    time: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    target: np.ndarray
    tip: np.ndarray
    contact_force: np.ndarray
    task: dict[str, np.ndarray]
    body_names: tuple[str, ...]
    body_pos: np.ndarray
    body_quat: np.ndarray

    def truncated(self, steps: int) -> TimeSeries:
        """The first ``steps`` rows."""
        return TimeSeries(
            time=self.time[:steps],
            q=self.q[:steps],
            q_ref=self.q_ref[:steps],
            target=self.target[:steps],
            tip=self.tip[:steps],
            contact_force=self.contact_force[:steps],
            task={k: v[:steps] for k, v in self.task.items()},
            body_names=self.body_names,
            body_pos=self.body_pos[:steps],
            body_quat=self.body_quat[:steps],
        )


@dataclass(frozen=True)
class StepTiming:
    """Mean wall time per control step, s: IK (the QP), physics (mj_step or mj_forward),
    monitors (contacts, task scores, checks and recording)."""

    ik: float = 0.0
    physics: float = 0.0
    monitors: float = 0.0


@dataclass
class EpisodeResult:
    """Outcome of one episode.

    Attributes:
        skill: "press" | "push" | "reach" | "write"; mode: "dynamic" | "kinematic".
        success: completed, valid, the task's success flag, and no unwanted contact.
        reason: why the episode stopped early ('' if it completed).
        valid: the arm did what was asked of it (see :func:`validity`); False also for an
            episode that never started (``reason`` says why). invalid_reason: why an episode
            that ran is not valid ('' otherwise).
        completed: the trajectory ran to its end.
        task: the task summary (:class:`envs.tasks.PressSummary`, ``PushSummary``,
            ``ReachSummary`` or ``WriteSummary``), None if the episode never started.
        events: the event log, in time order (:class:`envs.events.Event`).
        tracking_rms, tracking_max: actual tool tip vs target over the tracked steps, m.
        unwanted_contacts: unwanted contact intervals (arm or tool with the table, with
            a prop they should not touch, self-contact); see the ``contact_start``
            events for which.
        ik_failures: IK solves whose reference tip ended more than ``ik_tolerance`` from
            the target, plus QP failures (the episode ends at the first).
        ik_fallbacks: QP solves that needed a fallback solver.
        joint_limit_hits: times the IK reference of a joint came within the margin of its
            range limit (the servos follow the reference within milliradians).
        physics_warnings: MuJoCo warnings raised during the episode.
        start: the start IK result (None if the path was rejected).
        steps: control steps run; sim_time: simulated tracking time, s; wall_time:
            wall-clock time of the tracking loop, s.
        timing: per-step wall time of IK, physics and monitors.
        series: the per-step record (None unless ``EpisodeConfig.record``).
        geometry: the scene's geoms, for drawing (empty unless ``record``).
    """

    skill: str
    mode: str
    success: bool = False
    reason: str = ""
    completed: bool = False
    valid: bool = False
    invalid_reason: str = ""
    task: object = None
    events: list[Event] = field(default_factory=list)
    tracking_rms: float = np.nan
    tracking_max: float = np.nan
    unwanted_contacts: int = 0
    ik_failures: int = 0
    ik_fallbacks: int = 0
    joint_limit_hits: int = 0
    physics_warnings: int = 0
    start: StartResult | None = None
    steps: int = 0
    sim_time: float = 0.0
    wall_time: float = 0.0
    timing: StepTiming = field(default_factory=StepTiming)
    series: TimeSeries | None = None
    geometry: list[GeomDescription] = field(default_factory=list)


def validity(result: EpisodeResult, cfg: EpisodeConfig) -> str:
    """Why an episode that ran does not count as the method's work ('' if it does).

    A valid episode's arm followed the planned path: every IK solve's reference tip came
    within ``cfg.ik_tolerance`` (1 mm) of its target (an IK failure means the path left the
    arm's reach: the task was done, if at all, by another path than the method's), no joint
    came within ``cfg.joint_limit_margin`` of its range limit, MuJoCo raised no warning, and
    the tool tip stayed within ``cfg.max_tracking_error`` (30 mm) of the target. That bound is
    above the deflection contact causes on a path the arm can follow (up to 25 mm while
    pushing the block, 11 mm pressing, in 3398 successful episodes of every method before the
    bound existed) and below what an arm that lost the path shows.
    """
    problems = []
    if result.ik_failures:
        problems.append(f"{result.ik_failures} IK failures (reference tip more than "
                        f"{cfg.ik_tolerance * 1e3:g} mm from the target)")  # fmt: skip
    if result.joint_limit_hits:
        problems.append(f"{result.joint_limit_hits} joint-limit hits")
    if result.physics_warnings:
        problems.append(f"{result.physics_warnings} MuJoCo warnings")
    if result.tracking_max > cfg.max_tracking_error:
        problems.append(f"tracking error {result.tracking_max * 1e3:.1f} mm > "
                        f"{cfg.max_tracking_error * 1e3:g} mm")  # fmt: skip
    return "; ".join(problems)


def _check_demo_times(demo_times) -> None:
    """Raise ValueError if the demonstration times are unusable (see node_times)."""
    node_times(2, demo_times)


def run_episode(
    skill: str,
    path: np.ndarray,
    obj_pose: np.ndarray,
    *,
    demo_times: np.ndarray | Sequence[np.ndarray],
    orientations: np.ndarray | None = None,
    mode: str = "dynamic",
    config: EpisodeConfig | None = None,
    recorder: StepCallback | None = None,
) -> EpisodeResult:
    """Track a tool-tip path in the scene of ``skill`` and score it.

    Args:
        skill: "press", "push", "reach", "write" (or the RAIL names).
        path: tool-tip path (M, 3), m, robot base frame (= world frame).
        obj_pose: the object pose (7,): position m + quaternion xyzw (RAIL ``obj``;
            its (N, 7) form is accepted).
        demo_times: sample times (T,) s of the demonstration the path came from, or a
            list of them: they set the duration and speed profile (node i of M is timed
            like the samples at the fraction i/(M-1) of the recordings).
        orientations: tip orientations (M, 4) xyzw aligned with the path nodes (e.g.
            RAIL ``datasetRaw`` end-effector quaternions through
            :func:`envs.trajectory.resample_quaternions`); default: tool down.
        mode: "dynamic" (servos and physics) or "kinematic" (see the module docstring).
        config: episode parameters.
        recorder: called after every control step with (time s, model, data), e.g. to
            log live; the returned ``series`` holds the same states.

    Returns:
        The :class:`EpisodeResult`; failures are reported in it, not raised.
    """
    skill = canonical_skill(skill)
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    obj_pose = check_pose(obj_pose)
    _check_demo_times(demo_times)
    cfg = config or EpisodeConfig()
    if np.ndim(path) != 2 or np.shape(path)[1] != 3:
        return EpisodeResult(
            skill=skill,
            mode=mode,
            reason=f"path: must be an (M, 3) array of tip positions, got shape {np.shape(path)}",
        )
    try:
        trajectory = time_parametrize(
            path,
            demo_times,
            quats=orientations,
            dt=cfg.dt,
            ramp_in=cfg.ramp_in,
            ramp_out=cfg.ramp_out,
            hold=cfg.hold,
        )
    except ValueError as exc:
        return EpisodeResult(skill=skill, mode=mode, reason=f"path: {exc}")
    task = make_task(skill, obj_pose, timestep=cfg.dt)
    return run_task(task, trajectory, mode=mode, config=cfg, recorder=recorder)


def run_task(
    task: RailTask,
    trajectory: Trajectory,
    *,
    mode: str = "dynamic",
    config: EpisodeConfig | None = None,
    recorder: StepCallback | None = None,
) -> EpisodeResult:
    """Track a :class:`envs.trajectory.Trajectory` in a task's scene (any composition).

    :func:`run_episode` is this with the skill's default scene and the path's trajectory.
    """
    cfg = config or EpisodeConfig()
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if abs(trajectory.dt - cfg.dt) > 1e-12:
        raise ValueError(f"trajectory dt {trajectory.dt} s differs from the episode dt {cfg.dt} s")
    result = EpisodeResult(skill=task.skill, mode=mode)
    try:
        _run(task, trajectory, mode, cfg, recorder, result)
    except Exception as exc:  # noqa: BLE001  (a sweep must never stop on one episode)
        logger.exception("episode failed")
        result.reason = f"error: {type(exc).__name__}: {exc}"
        result.completed = result.success = False
    return result


def _run(
    task: RailTask,
    traj: Trajectory,
    mode: str,
    cfg: EpisodeConfig,
    recorder: StepCallback | None,
    result: EpisodeResult,
) -> None:
    model, data = compile_task(task)
    if abs(model.opt.timestep - cfg.dt) > 1e-12:
        raise ValueError(f"scene timestep {model.opt.timestep} s differs from dt {cfg.dt} s")
    tracker = Tracker(SKILL_TOOLS[task.skill], replace(cfg.tracker, dt=cfg.dt))
    n = len(traj.t)
    quats = traj.quat if traj.quat is not None else np.broadcast_to(TOOL_DOWN_XYZW, (n, 4))
    start = tracker.solve_start(traj.pos[0], quats[0])
    result.start = start
    if not start.converged:
        result.reason = f"start: {start.reason}"
        return

    arm = _ArmBinding.of(task, model)
    arm_q, arm_v, arm_u, feed_forward = arm.qpos, arm.qvel, arm.ctrl, arm.feed_forward
    lower = arm.range[:, 0] + cfg.joint_limit_margin
    upper = arm.range[:, 1] - cfg.joint_limit_margin
    tip_site = model.site(task.tool.tip_site.full_identifier).id
    dynamic = mode == "dynamic"
    # Views into MjData, valid for the data's lifetime.
    qpos, qvel, ctrl = data.qpos, data.qvel, data.ctrl
    tip, xpos, xquat, warning = data.site_xpos[tip_site], data.xpos, data.xquat, data.warning
    ref_tip = tracker.tip_position()

    instability_before = warning.number[_INSTABILITY_WARNINGS].copy()
    qpos[arm_q] = start.q
    qvel[arm_v] = 0.0
    ctrl[arm_u] = start.q
    mujoco.mj_forward(model, data)
    task.prepare_start(model, data)
    if dynamic:
        for _ in range(int(round(cfg.settle / cfg.dt))):
            mujoco.mj_step(model, data)
    if (warning.number[_INSTABILITY_WARNINGS] > instability_before).any():
        result.reason = f"unstable: {_UNSTABLE} while settling at the start pose"
        result.physics_warnings = int(warning.number.sum())
        return
    warnings_seen = int(warning.number.sum())

    log = EventLog()
    steps_total = n - 1
    contacts = ContactMonitor(model, data, task.geom_roles(model), log)
    monitor = task.make_monitor(model, data, log, steps_total)
    series = _allocate_series(model, steps_total, monitor.series) if cfg.record else None

    err2_sum = err2_max = 0.0
    ik_failures = limit_hits = 0
    near_limit = np.zeros(6, dtype=bool)
    t_ik = t_physics = t_monitors = 0.0
    perf = _time.perf_counter
    reason = ""
    steps = 0
    wall_start = perf()
    q_from = tracker.q.copy()
    v_ref = np.zeros(6)
    for k in range(1, n):
        now = float(traj.t[k])
        target = traj.pos[k]
        tic = perf()
        substep = (k - 1) % cfg.ik_period + 1
        if substep == 1:  # solve the IK to the end of the next IK period
            k_end = min(k - 1 + cfg.ik_period, n - 1)
            q_from[:] = tracker.q
            try:
                v_ref = tracker.step(traj.pos[k_end], quats[k_end], dt=(k_end - k + 1) * cfg.dt)
            except mink.NoSolutionFound as exc:
                ik_failures += 1
                reason = f"ik: no QP solution ({exc})"
                break
            near = (tracker.q < lower) | (tracker.q > upper)
            if near.any() or near_limit.any():
                for j in np.flatnonzero(near & ~near_limit):
                    limit_hits += 1
                    log.add(now, "joint_limit", (JOINT_NAMES[j],), float(tracker.q[j]))
                near_limit = near
            ref_error = ref_tip - traj.pos[k_end]
            ref_err2 = float(ref_error @ ref_error)
            if ref_err2 > cfg.ik_tolerance**2:
                ik_failures += 1
                if ref_err2 > cfg.follow_tolerance**2:
                    reason = (
                        f"ik: cannot follow (reference tip {np.sqrt(ref_err2) * 1e3:.1f} mm "
                        f"from the target at t = {float(traj.t[k_end]):.3f} s)"
                    )
                    log.add(now, "ik_cannot_follow", (), np.sqrt(ref_err2))
        q_ref = q_from + v_ref * (substep * cfg.dt)
        toc = perf()
        t_ik += toc - tic
        if dynamic:
            ctrl[arm_u] = q_ref + feed_forward * v_ref
            mujoco.mj_step(model, data)
        else:
            qpos[arm_q] = q_ref
            qvel[arm_v] = v_ref
            mujoco.mj_forward(model, data)
        tic = perf()
        t_physics += tic - toc
        warnings_now = int(warning.number.sum())
        if warnings_now != warnings_seen:
            warnings_seen = warnings_now
            if (warning.number[_INSTABILITY_WARNINGS] > instability_before).any():
                reason = f"unstable: {_UNSTABLE} at t = {now:.3f} s"
                log.add(now, "unstable")
                break
        i = steps
        steps += 1
        error = tip - target
        err2 = float(error @ error)
        err2_sum += err2
        if err2 > err2_max:
            err2_max = err2
        contacts.step(now)
        monitor.step(i, now, contacts)
        if series is not None:
            series.time[i] = now
            series.q[i] = qpos[arm_q]
            series.q_ref[i] = q_ref
            series.target[i] = target
            series.tip[i] = tip
            series.contact_force[i] = contacts.task_force
            series.body_pos[i] = xpos
            series.body_quat[i] = xquat[:, [1, 2, 3, 0]]
        if recorder is not None:
            recorder(now, model, data)
        t_monitors += perf() - tic
        if reason:
            break
    result.wall_time = perf() - wall_start
    contacts.close()
    result.steps = steps
    result.sim_time = steps * cfg.dt
    result.completed = not reason
    result.reason = reason
    result.tracking_rms = float(np.sqrt(err2_sum / steps)) if steps else np.nan
    result.tracking_max = float(np.sqrt(err2_max)) if steps else np.nan
    result.ik_failures = ik_failures
    result.ik_fallbacks = tracker.fallbacks
    result.joint_limit_hits = limit_hits
    result.unwanted_contacts = contacts.unwanted_count
    result.physics_warnings = int(warning.number.sum())
    result.task = monitor.summary(motion_end=traj.motion_end)
    result.events = sorted(log.events, key=lambda e: e.time)
    result.invalid_reason = validity(result, cfg)
    result.valid = not result.invalid_reason
    result.success = bool(
        result.completed
        and result.valid
        and result.task.success
        and not contacts.unwanted_count
    )
    per_step = max(steps, 1)
    result.timing = StepTiming(t_ik / per_step, t_physics / per_step, t_monitors / per_step)
    if series is not None:
        result.series = series.truncated(steps)
        result.geometry = scene_geometry(model)


@dataclass(frozen=True)
class _ArmBinding:
    """Where the arm lives in a compiled scene: slices of qpos, qvel and ctrl, the servos'
    velocity feed-forward gains kv / kp (6,) s, and the joint ranges (6, 2) rad."""

    qpos: slice
    qvel: slice
    ctrl: slice
    feed_forward: np.ndarray
    range: np.ndarray

    @classmethod
    def of(cls, task: RailTask, model: mujoco.MjModel) -> _ArmBinding:
        joints = [model.joint(j.full_identifier).id for j in task.robot.joints]
        actuators = [model.actuator(a.full_identifier).id for a in task.robot.actuators]
        slices = []
        for indices in (model.jnt_qposadr[joints], model.jnt_dofadr[joints], actuators):
            if not np.all(np.diff(indices) == 1):
                raise RuntimeError("the arm's joints and actuators must be contiguous")
            slices.append(slice(int(indices[0]), int(indices[0]) + 6))
        servos = slices[2]
        feed_forward = -model.actuator_biasprm[servos, 2] / model.actuator_gainprm[servos, 0]
        return cls(*slices, feed_forward=feed_forward, range=model.jnt_range[joints].copy())


def _allocate_series(
    model: mujoco.MjModel, steps: int, task_series: dict[str, np.ndarray]
) -> TimeSeries:
    return TimeSeries(
        time=np.zeros(steps),
        q=np.zeros((steps, 6)),
        q_ref=np.zeros((steps, 6)),
        target=np.zeros((steps, 3)),
        tip=np.zeros((steps, 3)),
        contact_force=np.zeros(steps),
        task=task_series,
        body_names=tuple(model.body(b).name for b in range(model.nbody)),
        body_pos=np.zeros((steps, model.nbody, 3)),
        body_quat=np.zeros((steps, model.nbody, 4)),
    )
