"""Run one episode: a path, a skill and an object pose in, an :class:`EpisodeResult` out.

The path is followed by an agent, :class:`PathFollower`, acting in the skill's task
(:class:`envs.task.RailTask`) through the task's own hooks, the same ones a
``composer.Environment`` (:func:`envs.make`) calls; this module steps them on its own time
grid so that the last control period can be shorter and nothing is computed that the
result does not use.  Steps of :func:`run_task`:

1. :func:`_start`: the start IK converges to the path's first pose from the home posture
   (:meth:`envs.control.PoseController.solve_start`); the task's ``initialize_episode``
   places the arm there and, in dynamic mode, holds it for ``settle`` s (not scored) so the
   servos and the pen spring settle.
2. :func:`_track`, one iteration per physics step of ``dt`` = 2 ms: every ``ik_period``
   steps (default 4: IK at 125 Hz) the follower's action, the path's pose at the end of the
   period, goes to the task's controller (one mink QP, :mod:`envs.control`); every step the
   task sets the servo targets (``before_substep``), the physics steps (``mode="dynamic"``:
   ``mj_step`` on position servos with velocity feed-forward; ``mode="kinematic"``: the arm
   placed on the reference, ``mj_forward``, nothing else moves: for tracking checks only)
   and the task scores it (``after_substep``: instability, contacts, the skill's monitor).
   Measured on RAIL demonstrations (``python -m experiments.bench sim``, figures in
   reports/bench/README.md): IK every 4th step runs a press episode about twice as fast as IK
   every step; the kinematic RMS tracking error grows from 0.2 um to 4 um, the dynamic one
   (0.2..0.6 mm, servo lag) does not change.
3. :class:`_Record`: the tool tip at every step, for the tracking error (actual tip vs
   the path's target, m, taken after the loop) and, with ``EpisodeConfig.record``, the
   :class:`TimeSeries`.
4. :func:`_result`: the :class:`EpisodeResult`, its validity and success.

An episode that fails ends with ``reason`` set, never with an exception:
``path: ...`` (the path is not a finite (M, 3) array of at least 2 nodes), ``start: ...``
(the start IK did not converge, or converged on the wrong branch), ``ik: no QP
solution``, ``ik: cannot follow`` (reference tip more than ``follow_tolerance`` from the
target), ``unstable: ...`` (MuJoCo flagged non-finite or huge positions, velocities or
accelerations, and reset its state), ``error: ...`` for anything unexpected.  Arguments that are
wrong whatever the path (skill, mode, object pose, demonstration times) raise
ValueError (a ``config`` that is no EpisodeConfig or a ``recorder`` that is not callable:
TypeError).
"""

from __future__ import annotations

import logging
import time as _time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from envs.config import MODES, EpisodeConfig
from envs.events import Event
from envs.geometry import XYZW, GeomDescription, scene_geometry
from envs.props import TABLE_TOP_Z, check_pose
from envs.skills import canonical_skill, make_task
from envs.task import RailTask
from envs.tracker import StartResult
from envs.trajectory import Trajectory, node_times, time_parametrize

logger = logging.getLogger(__name__)

#: Tool-down orientation of the tip frame (xyzw): flange z along world -z, x along world x.
TOOL_DOWN_XYZW = np.array([1.0, 0.0, 0.0, 0.0])

#: Called after every control step with (time s, model, data).
StepCallback = Callable[[float, mujoco.MjModel, mujoco.MjData], None]

__all__ = ["EpisodeConfig", "EpisodeResult", "PathFollower", "StepTiming", "TimeSeries",
           "run_episode", "run_task", "validity"]  # fmt: skip


@dataclass
class TimeSeries:
    """Per-step record of an episode, S control steps (row i: the state at ``time[i]``).

    Attributes:
        time: (S,) s from the start of tracking.
        q: actual joint angles (S, 6), rad; q_ref: IK reference (S, 6), rad.
        target: tip target (S, 3), m; tip: actual tool tip (S, 3), m.
        contact_force: total normal force of the tool's working geom on the task
            targets (S,), N.
        skill_series: the skill's series, e.g. ``button_travel`` (S, n_caps) m, ``block_pos``
            (S, 3) m, ``pen_force`` (S,) N (documented on each task class of
            :mod:`envs.skills`).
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
    skill_series: dict[str, np.ndarray]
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
            skill_series={k: v[:steps] for k, v in self.skill_series.items()},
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
        summary: the skill's summary (:class:`envs.skills.press.PressSummary`, ``PushSummary``,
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
    summary: object = None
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


class PathFollower:
    """The agent that follows a time-parametrised tool-tip path with pose actions.

    Its action for the control period starting at step ``k`` (1-based) is the path's pose
    (7,) (position m, quaternion xyzw) at the period's last step.  :meth:`start` solves the
    start IK and makes it the task's start configuration.  Called with a ``dm_env.TimeStep``
    it is a policy for an :func:`envs.make` environment with pose control, whose control
    period is ``ik_period`` steps.

    Args:
        trajectory: the path, sampled every ``dt`` (:func:`envs.trajectory.time_parametrize`).
        ik_period: physics steps per action (``EpisodeConfig.ik_period``).
    """

    def __init__(self, trajectory: Trajectory, ik_period: int) -> None:
        self.trajectory = trajectory
        self.ik_period = ik_period
        self.n = n = len(trajectory.t)
        quats = trajectory.quat
        self.quats = quats if quats is not None else np.broadcast_to(TOOL_DOWN_XYZW, (n, 4))
        self._next_step = 1

    def start(self, task: RailTask) -> StartResult:
        """Solve the start IK to the path's first pose; on success the task starts there."""
        start = task.controller.solve_start(self.trajectory.pos[0], self.quats[0])
        if start.converged:
            task.start_q = start.q
        return start

    def period(self, k: int) -> tuple[int, np.ndarray]:
        """``(k_end, action)`` of the period starting at step ``k``: its last step and the
        path's pose there."""
        k_end = min(k - 1 + self.ik_period, self.n - 1)
        return k_end, np.concatenate([self.trajectory.pos[k_end], self.quats[k_end]])

    def __call__(self, timestep) -> np.ndarray:
        if timestep.first():
            self._next_step = 1
        _, action = self.period(self._next_step)
        self._next_step += self.ik_period
        return action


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
        skill: a registered skill ("press", "push", "reach", "write", the RAIL names, or
            ``package.module:NAME``; see :func:`envs.skills.get_skill`).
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
    obj_pose = check_pose(obj_pose, name="obj_pose")
    _check_demo_times(demo_times)
    if config is not None and not isinstance(config, EpisodeConfig):
        raise TypeError(f"config must be an EpisodeConfig or None, got {type(config).__name__}")
    if recorder is not None and not callable(recorder):
        raise TypeError(f"recorder must be callable(time, model, data) or None, got {recorder!r}")
    cfg = config or EpisodeConfig()
    try:
        kind = np.asarray(path).dtype
    except ValueError as exc:  # a ragged sequence
        return EpisodeResult(skill=skill, mode=mode, reason=f"path: not an (M, 3) array ({exc})")
    if kind.kind not in "iuf":
        return EpisodeResult(
            skill=skill, mode=mode, reason=f"path: must be a real (M, 3) array, got dtype {kind}"
        )
    if np.ndim(path) != 2 or np.shape(path)[1] != 3:
        return EpisodeResult(
            skill=skill,
            mode=mode,
            reason=f"path: must be an (M, 3) array of tip positions, got shape {np.shape(path)}",
        )
    try:
        trajectory = time_parametrize(path, demo_times, cfg, quats=orientations)
    except ValueError as exc:
        return EpisodeResult(skill=skill, mode=mode, reason=f"path: {exc}")
    return run_task(_scene(skill, obj_pose, cfg), trajectory, mode=mode, recorder=recorder)


#: The scenes :func:`run_episode` built, newest last, by (skill, object pose bytes, config).
#: Composing a scene and compiling it and its tracker's IK model costs about 0.1 s, a
#: quarter of a press episode; a scene is reused whole, as the task's ``initialize_episode``
#: and the start IK reset every state an episode has (checked bit for bit against fresh
#: scenes by tests/test_envs/test_episode.py).
_SCENES: OrderedDict[tuple, RailTask] = OrderedDict()
#: How many scenes are kept (a RAIL run uses one per skill and placement).
SCENE_CACHE_SIZE = 8


def _scene(skill: str, obj_pose: np.ndarray, config: EpisodeConfig) -> RailTask:
    key = (skill, np.asarray(obj_pose, dtype=float).tobytes(), config)
    task = _SCENES.pop(key, None) or make_task(skill, obj_pose, config=config)
    _SCENES[key] = task
    while len(_SCENES) > SCENE_CACHE_SIZE:
        _SCENES.popitem(last=False)
    return task


#: How far above the table top a start must be (m): a tip below it is inside the table.
START_CLEARANCE = 0.01


def start_problem(
    skill: str,
    obj_pose: np.ndarray,
    position: np.ndarray,
    quat_xyzw: np.ndarray = TOOL_DOWN_XYZW,
    config: EpisodeConfig | None = None,
) -> str:
    """Why an episode of ``skill`` could not start with the tool tip at ``position`` (3,) m and
    orientation ``quat_xyzw`` (4,) in the scene of ``obj_pose`` (7,): "" if it can, else the
    reason (the tip is in the table, or the start IK of :meth:`PathFollower.start` does not
    converge, with its reason). For samplers of start poses: an unreachable start measures the
    sampler, not the method."""
    position = np.asarray(position, dtype=float)
    if position.shape != (3,) or not np.all(np.isfinite(position)):
        raise ValueError(f"position must be a finite (3,) array, got {position!r}")
    if position[2] < TABLE_TOP_Z + START_CLEARANCE:
        return (f"the tip at z = {position[2]:.3f} m is less than {START_CLEARANCE} m above the "
                f"table top (z = {TABLE_TOP_Z} m)")  # fmt: skip
    task = _scene(canonical_skill(skill), check_pose(obj_pose, name="obj_pose"),
                  config or EpisodeConfig())  # fmt: skip
    start = task.controller.solve_start(position, np.asarray(quat_xyzw, dtype=float))
    return "" if start.converged else start.reason


def run_task(
    task: RailTask,
    trajectory: Trajectory,
    *,
    mode: str = "dynamic",
    recorder: StepCallback | None = None,
) -> EpisodeResult:
    """Follow a :class:`envs.trajectory.Trajectory` in a task's scene (any composition; its
    ``config`` gives the clocks and tolerances).

    :func:`run_episode` is this with the skill's default scene and the path's trajectory.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if abs(trajectory.dt - task.config.dt) > 1e-12:
        raise ValueError(
            f"trajectory dt {trajectory.dt} s differs from the episode dt {task.config.dt} s"
        )
    result = EpisodeResult(skill=task.skill, mode=mode)
    try:
        _run(task, trajectory, mode, recorder, result)
    except Exception as exc:  # noqa: BLE001  (a sweep must never stop on one episode)
        logger.exception("episode failed")
        result.reason = f"error: {type(exc).__name__}: {exc}"
        result.completed = result.success = False
    return result


def _run(
    task: RailTask,
    traj: Trajectory,
    mode: str,
    recorder: StepCallback | None,
    result: EpisodeResult,
) -> None:
    physics = task.physics
    if abs(physics.model.opt.timestep - task.config.dt) > 1e-12:
        raise ValueError(
            f"scene timestep {physics.model.opt.timestep} s differs from dt {task.config.dt} s"
        )
    follower = PathFollower(traj, task.config.ik_period)
    if not _start(task, physics, follower, mode, result):
        return
    record = _Record(task, physics, traj)
    timing = _track(task, physics, follower, mode, record, recorder)
    _result(task, physics, traj, record, timing, result)


def _start(
    task: RailTask, physics, follower: PathFollower, mode: str, result: EpisodeResult
) -> bool:
    """The start IK and the task's initial state; False (``result.reason`` set) if the
    episode cannot start."""
    result.start = start = follower.start(task)
    if not start.converged:
        result.reason = f"start: {start.reason}"
        return False
    task.mode = mode
    task.series_steps = follower.n - 1
    task.initialize_episode(physics, np.random.RandomState(0))
    if task.state.failure:
        result.reason = task.state.failure
        result.physics_warnings = int(physics.data.ptr.warning.number.sum())
        return False
    return True


def _track(
    task: RailTask,
    physics,
    follower: PathFollower,
    mode: str,
    record: _Record,
    recorder: StepCallback | None,
) -> StepTiming:
    """Step the episode to the path's end or the first failure; the mean time per step."""
    model, data = physics.model.ptr, physics.data.ptr
    ik_period, arm, state = task.config.ik_period, task.arm, task.state
    dynamic = mode == "dynamic"
    perf = _time.perf_counter
    t_ik = t_physics = t_monitors = 0.0
    wall_start = perf()
    for k in range(1, follower.n):
        tic = perf()
        if (k - 1) % ik_period == 0:  # the IK to the end of the next period
            k_end, action = follower.period(k)
            task.begin_period(action, k_end - k + 1)
            if not task.controller.solved:
                break
        if dynamic:
            task.before_substep(physics, None, None)
            toc = perf()
            mujoco.mj_step(model, data)
        else:
            q_ref, v_ref = task.next_reference()
            toc = perf()
            data.qpos[arm.qpos] = q_ref
            data.qvel[arm.qvel] = v_ref
            mujoco.mj_forward(model, data)
        tic, t_ik = perf(), t_ik + toc - tic
        t_physics += tic - toc
        task.after_substep(physics, None)
        if state.failure:  # unstable: the step is not scored
            break
        record.step(k)
        if recorder is not None:
            recorder(float(follower.trajectory.t[k]), model, data)
        t_monitors += perf() - tic
        if task.failure:
            break
    record.wall_time = perf() - wall_start
    per_step = max(state.steps, 1)
    return StepTiming(t_ik / per_step, t_physics / per_step, t_monitors / per_step)


class _Record:
    """The runner's own record of an episode: the tool tip at every scored step, ``tips``
    (S, 3) m (row ``k - 1`` holds trajectory step ``k``: the loop scores the steps from 1
    on until it stops), whose distance to the path's target :meth:`tracking_error` takes
    after the loop, and, with ``EpisodeConfig.record``, the :class:`TimeSeries`."""

    def __init__(self, task: RailTask, physics, traj: Trajectory) -> None:
        model, data = physics.model.ptr, physics.data.ptr
        self.task, self.traj = task, traj
        self.data = data
        self.tip = data.site_xpos[model.site(task.tool.tip_site.full_identifier).id]
        self.wall_time = 0.0
        self.series = None
        if task.config.record:
            self.series = _allocate_series(model, task.series_steps, task.state.monitor.series)
            self.tips = self.series.tip
        else:
            self.tips = np.zeros((task.series_steps, 3))

    def step(self, k: int) -> None:
        """Record step ``k`` of the trajectory, just scored by the task."""
        i = k - 1
        self.tips[i] = self.tip
        series = self.series
        if series is None:
            return
        arm, data = self.task.arm, self.data
        series.q[i] = data.qpos[arm.qpos]
        series.q_ref[i] = self.task.q_ref
        series.contact_force[i] = self.task.state.contacts.task_force
        series.body_pos[i] = data.xpos
        data.xquat.take(XYZW, axis=1, out=series.body_quat[i], mode="clip")  # unbuffered

    def tracking_error(self, steps: int) -> tuple[float, float]:
        """RMS and maximum (m) of the tool tip's distance to the target over the first
        ``steps`` scored steps (NaN without steps)."""
        if not steps:
            return np.nan, np.nan
        error = self.tips[:steps] - self.traj.pos[1 : steps + 1]
        # The figures a per-step "err2 = error @ error; sum += err2; if err2 > max: max =
        # err2" gives, bit for bit: a (1, 3) by (3, 1) matmul is the same BLAS dot as a (3,)
        # error @ error (einsum would round otherwise), cumsum adds in step order (np.sum
        # pairs), fmax from 0 skips NaN as "err2 > max" does.
        err2 = np.matmul(error[:, None, :], error[:, :, None])[:, 0, 0]
        rms = np.sqrt(np.cumsum(err2)[-1] / steps)
        return float(rms), float(np.sqrt(np.fmax.reduce(err2, initial=0.0)))

    def time_series(self, steps: int) -> TimeSeries:
        """The first ``steps`` rows of the series, time and target from the trajectory."""
        series = self.series.truncated(steps)
        series.time[:] = self.traj.t[1 : steps + 1]
        series.target[:] = self.traj.pos[1 : steps + 1]
        return series


def _result(
    task: RailTask,
    physics,
    traj: Trajectory,
    record: _Record,
    timing: StepTiming,
    result: EpisodeResult,
) -> None:
    """Fill ``result`` from the finished episode."""
    state, controller, cfg = task.state, task.controller, task.config
    steps = state.steps
    result.summary = task.finish(motion_end=traj.motion_end)
    result.wall_time = record.wall_time
    result.steps = steps
    result.sim_time = steps * cfg.dt
    result.reason = task.failure
    result.completed = not result.reason
    result.tracking_rms, result.tracking_max = record.tracking_error(steps)
    result.ik_failures = controller.ik_failures
    result.ik_fallbacks = controller.ik_fallbacks
    result.joint_limit_hits = controller.joint_limit_hits
    result.unwanted_contacts = state.contacts.unwanted_count
    result.physics_warnings = int(physics.data.ptr.warning.number.sum())
    result.events = sorted(state.log.events, key=lambda e: e.time)
    result.invalid_reason = validity(result, cfg)
    result.valid = not result.invalid_reason
    result.success = bool(
        result.completed
        and result.valid
        and result.summary.success
        and not result.unwanted_contacts
    )
    result.timing = timing
    if record.series is not None:
        result.series = record.time_series(steps)
        result.geometry = scene_geometry(physics.model.ptr)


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
        skill_series=task_series,
        body_names=tuple(model.body(b).name for b in range(model.nbody)),
        body_pos=np.zeros((steps, model.nbody, 3)),
        body_quat=np.zeros((steps, model.nbody, 4)),
    )
