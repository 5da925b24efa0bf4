"""Simulated UR5e and the RAIL scenes (MuJoCo 4.0, dm_control composer, mink 1.3).

Independent of ``mcelmap`` and ``experiments``: any method that produces a Cartesian
tool-tip path can drive it.  ``MUJOCO_GL`` defaults to ``egl`` so that importing
dm_control does not look for a display, and offscreen rendering (:mod:`envs.render`, for
videos; never needed to run or score an episode) works headless.  Units: m, s, rad, N;
quaternions are (x, y, z, w) everywhere in this API (RAIL's order); positions are in
the robot base frame, which is the world frame.

Public API
----------
``run_episode(skill, path, obj_pose, *, demo_times, orientations=None, mode="dynamic",
config=None, recorder=None) -> EpisodeResult``
    Track ``path`` (M, 3) m with the tool tip in the scene of ``skill`` ("press",
    "push", "reach", "write" or the RAIL names) built from the RAIL object pose
    ``obj_pose`` (7,) (or RAIL's (N, 7) form), and score it.  ``demo_times``: the
    sample times (T,) s of the demonstration the path came from, or a list of them;
    they set the duration and the speed profile (node i of M is timed like the samples
    at the fraction i/(M-1) of the recordings), with a 0.5 s ramp-in, a 0.3 s ramp-out
    and a 0.5 s hold (:mod:`envs.trajectory`).  ``orientations``: (M, 4) tip
    orientations aligned with the nodes (RAIL ``datasetRaw`` quaternions through
    ``resample_quaternions(raw_quat, M)``), default tool down.  ``mode``: "dynamic"
    (position servos with velocity feed-forward, physics at 2 ms) or "kinematic" (the
    arm placed on the IK solution, nothing else moves: for tracking checks only).
    ``config``: :class:`EpisodeConfig`.  ``recorder(time, model, data)``: called after
    every control step (live logging).  The simulation is deterministic: the same
    inputs give the same result, bit for bit; there is no seed.  A failed episode is
    reported in the result (``reason``), never raised; only arguments that are wrong
    whatever the path (skill, mode, object pose, demonstration times) raise ValueError (a
    ``config`` that is no EpisodeConfig or a ``recorder`` that is not callable: TypeError).
``run_task(task, trajectory, *, mode, recorder) -> EpisodeResult``
    The same for any composed scene (a :class:`envs.task.RailTask`, whose ``config`` gives
    the clocks) and an :class:`envs.trajectory.Trajectory`
    (:func:`envs.trajectory.time_parametrize`), followed by a :class:`PathFollower`.
``make(skill, placement=0, obj_pose=None, seed=None, *, control="pose", ...)``
    The scene as a ``dm_control.composer.Environment`` any agent can drive: pose or joint
    actions, observations, the skill's reward (:mod:`envs.environment`); ``envs.gym.make``
    gives a Gymnasium ``Env`` of it.  Its arguments are checked up front (TypeError /
    ValueError naming the argument; ``time_limit`` at most ``MAX_TIME_LIMIT`` = 600 s); a
    malformed action (wrong shape or dtype, NaN, inf, outside the spec's bounds, a zero
    quaternion) raises ValueError at ``step`` and changes nothing; an episode that cannot go
    on ends with ``env.task.failure`` (and gym's ``info["failure"]``) saying why.
``get_skill(name) -> Skill``, ``skill_names()``, ``register(skill)``, ``UnknownSkillError``
    The skills (the registry: :mod:`envs.skills`; the built-in ones in its modules, one each;
    the :class:`Skill` type: :mod:`envs.skills.base`; both re-exported by :mod:`envs.skill`).
``EpisodeResult``
    ``success`` (completed, task success, no unwanted contact), ``reason`` ('' or
    "path: ...", "start: ...", "ik: ...", "unstable: ...", "error: ..."),
    ``completed``, ``task`` (the summary below), ``events`` (list of
    ``Event(time, kind, bodies, magnitude)``, kinds in :class:`envs.events.EventLog`),
    ``tracking_rms`` / ``tracking_max`` (actual tip vs target, m),
    ``unwanted_contacts`` (intervals of arm or tool with the table, with a prop it should
    not touch, or self-contact), ``ik_failures``, ``ik_fallbacks``,
    ``joint_limit_hits``, ``physics_warnings``, ``start`` (the start IK:
    ``converged``, ``q``, errors, ``reason``), ``steps``, ``sim_time``, ``wall_time``,
    ``timing`` (per-step IK, physics, monitors s), ``series`` and ``geometry``.
Task summaries (:mod:`envs.skills`), each with ``success``:
    press ``PressSummary``: ``buttons`` (per cap: ``onset_times``, ``release_times``,
    ``n_presses``, ``peak_travel`` m, ``peak_force`` N), ``n_presses``,
    ``peak_travel``, ``peak_force``, ``in_order``; every RAIL pressing demonstration
    presses two buttons, first ``cap_0`` then ``cap_1``, so the panel has both and
    success is both pressed in that order.  push ``PushSummary``: ``displacement``,
    ``final_goal_distance``, ``moved_only_by_tool``, ``moved_without_tool`` m,
    ``peak_force``, ``tilt``.  reach ``ReachSummary``: ``closest_approach``,
    ``time_within`` s (within the 3 cm tolerance), ``final_distance``.  write
    ``WriteSummary``: ``pen_on_fraction``, ``trace`` (K, 3) ink points on the board,
    ``trace_times`` (K,), ``peak_force``.
``describe_event(event) -> str``
    An event's text with its magnitude's unit, ``"<bodies>: <what> <value> <unit>"`` (lengths
    in mm, forces in N, angles in rad), from the :class:`EventKind` its module declares (a
    skill's own kinds: ``Skill.events``).
``MODES``, ``JOINT_NAMES``, ``GEOM_KINDS``
    The simulation modes (``"dynamic"``, ``"kinematic"``), the arm's joint names (the order of
    ``q``) and the geom types a recording draws (``GeomDescription.type`` but ``"mesh"``).
``TimeSeries`` (``result.series``, S control steps; None with ``record=False``)
    ``time`` (S,), ``q`` / ``q_ref`` (S, 6) rad, ``target`` / ``tip`` (S, 3) m,
    ``contact_force`` (S,) N (tool on the task targets), ``task`` (dict: press
    ``button_travel`` / ``button_force`` (S, 2); push ``block_pos`` (S, 3),
    ``block_quat`` (S, 4), ``block_force`` (S,); reach ``target_distance`` (S,);
    write ``pen_force``, ``pen_compression`` (S,)), ``body_names`` (nbody,),
    ``body_pos`` (S, nbody, 3) and ``body_quat`` (S, nbody, 4): the world pose of every
    body, for ``send_columns``-style logging.
``scene_geometry(model) -> list[GeomDescription]`` (also ``result.geometry``)
    Every geom: ``name``, ``body`` / ``body_id`` (index into the body poses), ``type``,
    ``size``, ``rgba``, ``pos`` / ``quat`` in its body, ``collides``.  A geom's world pose
    is its body's pose composed with its local pose.
``FrameRenderer(on_frame, fps=30, width=640, height=360, camera=SCENE_CAMERA)``
    A ``recorder`` for ``run_episode`` that renders the scene offscreen every ``1/fps`` s of
    simulated time and hands each frame (height, width, 3) uint8 to ``on_frame(time,
    pixels)``; ``camera_eye(SCENE_CAMERA)`` is its camera's position and look-at point
    (:mod:`envs.render`).
``make_task(skill, obj_pose, config=None, control="pose") / compile_task(task) -> (MjModel,
MjData)``
    The scenes themselves (``make_task``: :mod:`envs.skills`, the skill's task; the base task
    :mod:`envs.task`, entities in :mod:`envs.props`, :mod:`envs.robot`, :mod:`envs.tools`),
    compiled with the arm at home.

Modules: :mod:`envs.robot` (UR5e entity, DH kinematics), :mod:`envs.tools` (presser,
pen), :mod:`envs.props` (table, button panel, block, target, whiteboard; the design log
of every placement and parameter, measured on the data), :mod:`envs.task` (the scene's
composition and hooks), :mod:`envs.skills` (the registry; one module per skill: scene,
monitor, summary; :mod:`envs.skills.base`: what a skill is), :mod:`envs.config` (the
episode's clocks and tolerances), :mod:`envs.control` (pose and joint controllers),
:mod:`envs.tracker` (mink IK and the start), :mod:`envs.trajectory` (time
parametrisation), :mod:`envs.events` (event log, contact classes), :mod:`envs.episode`
(the runner), :mod:`envs.environment` (composer environments), :mod:`envs.gym`
(Gymnasium), :mod:`envs.geometry` (scene description), :mod:`envs.render` (offscreen
frames).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from envs.config import MODES, EpisodeConfig  # noqa: E402
from envs.environment import make  # noqa: E402
from envs.episode import (  # noqa: E402
    TOOL_DOWN_XYZW,
    EpisodeResult,
    PathFollower,
    StepTiming,
    TimeSeries,
    run_episode,
    run_task,
    start_problem,
)
from envs.events import Event, EventKind  # noqa: E402
from envs.geometry import GEOM_KINDS, GeomDescription, scene_geometry  # noqa: E402
from envs.render import SCENE_CAMERA, FrameRenderer, camera_eye  # noqa: E402
from envs.robot import JOINT_NAMES  # noqa: E402
from envs.skills import (  # noqa: E402
    UnknownSkillError,
    describe_event,
    get_skill,
    make_task,
    register,
    skill_names,
)
from envs.skills.base import Skill  # noqa: E402
from envs.skills.press import ButtonScore, PressSummary  # noqa: E402
from envs.skills.push import PushSummary  # noqa: E402
from envs.skills.reach import ReachSummary  # noqa: E402
from envs.skills.write import WriteSummary  # noqa: E402
from envs.task import compile_task  # noqa: E402
from envs.tracker import StartResult, TrackerConfig  # noqa: E402
from envs.trajectory import Trajectory, resample_quaternions, time_parametrize  # noqa: E402

__all__ = [
    "GEOM_KINDS",
    "JOINT_NAMES",
    "MODES",
    "SCENE_CAMERA",
    "TOOL_DOWN_XYZW",
    "ButtonScore",
    "EpisodeConfig",
    "EpisodeResult",
    "Event",
    "EventKind",
    "FrameRenderer",
    "GeomDescription",
    "PathFollower",
    "PressSummary",
    "PushSummary",
    "ReachSummary",
    "Skill",
    "StartResult",
    "StepTiming",
    "TimeSeries",
    "TrackerConfig",
    "Trajectory",
    "UnknownSkillError",
    "WriteSummary",
    "camera_eye",
    "compile_task",
    "describe_event",
    "get_skill",
    "make",
    "make_task",
    "register",
    "resample_quaternions",
    "run_episode",
    "run_task",
    "scene_geometry",
    "start_problem",
    "skill_names",
    "time_parametrize",
]
