"""The scenes as ``dm_control.composer`` environments that any agent can drive.

``envs.make("press", placement=0)`` builds the skill's scene (its task, :mod:`envs.skills`)
and wraps it in a ``composer.Environment``:

* **Actions** (``env.action_spec()``), one per control period of ``config.ik_dt`` (8 ms:
  ``ik_period`` = 4 physics steps of 2 ms): with ``control="pose"`` (default) a (7,) array,
  the tool-tip position (m, robot base frame) and orientation quaternion (x, y, z, w) to be
  at by the period's end, reached through the mink differential-IK tracker; with
  ``control="joint"`` a (6,) array of joint position targets (rad), reached linearly over
  the period.  Either way the position servos get velocity feed-forward
  (:mod:`envs.control`).
* **Observations**: ``joint_positions`` (6,) rad, ``joint_velocities`` (6,) rad/s,
  ``tool_tip_position`` (3,) m, ``tool_tip_quaternion`` (4,) xyzw, and the skill's object
  state (press ``button_travel`` (2,) m; push ``block_position`` (3,) m,
  ``block_quaternion`` (4,), ``goal_position`` (3,) m; reach ``target_position`` (3,) m;
  write ``pen_compression`` (1,) m).
* **Reward**: the skill's score in [0, 1] (press: caps pressed in order, as a fraction;
  push: 1 while the block is in its goal, upright and moved only by the tool; reach: 1
  while the tip is in the target; write: 1 while the nib is on the board).
* **Episodes** start with the arm at rest at ``start_q`` (home by default, perturbed by up to
  ``joint_noise`` rad per joint from the seed's random state) after a 0.2 s settle, and end
  at ``time_limit`` s or when the episode cannot go on (the simulation became unstable, or
  with pose control the IK has no solution or cannot follow); ``env.task.failure`` says
  which.  The batch runner (:func:`envs.run_episode`) steps the same task's hooks with a
  :class:`envs.PathFollower`, which is also a policy here.

Physics is stepped with ``mj_step`` (``legacy_step`` off), as the batch runner does.
"""

from __future__ import annotations

import numpy as np
from dm_control import composer

from envs.config import EpisodeConfig
from envs.props import check_pose
from envs.skills import get_skill


def make(
    skill: str,
    placement: int = 0,
    obj_pose: np.ndarray | None = None,
    seed: int | None = None,
    *,
    control: str = "pose",
    config: EpisodeConfig | None = None,
    time_limit: float = 20.0,
    start_q: np.ndarray | None = None,
    joint_noise: float = 0.0,
) -> composer.Environment:
    """A ``composer.Environment`` of ``skill``'s scene (see the module docstring).

    Args:
        skill: a registered skill (``"press"``, ``"push"``, ``"reach"``, ``"write"``, a RAIL
            name, or ``package.module:NAME``).
        placement: the index of the skill's placement (``Skill.placements``) whose object
            pose builds the scene (0 or 1; write has only 0).  Ignored when ``obj_pose`` is given.
        obj_pose: the object pose (7,): position m, quaternion xyzw.
        seed: the environment's random state (the start perturbation ``joint_noise``).
        control: ``"pose"`` or ``"joint"`` actions.
        config: the clocks and tolerances (default :class:`envs.EpisodeConfig`).
        time_limit: the episode's length, s of simulated time (settle included).
        start_q: the arm's start configuration (6,) rad (default: home).
        joint_noise: the half width of a uniform perturbation of ``start_q``, rad.
    """
    found = get_skill(skill)
    if obj_pose is None:
        if not 0 <= placement < len(found.placements):
            last = len(found.placements) - 1
            raise ValueError(f"placement {placement!r}: {found.name} has placements 0..{last}")
        obj_pose = np.asarray(found.placements[placement], dtype=float)
    if not (np.isfinite(time_limit) and time_limit > 0):
        raise ValueError(f"time_limit must be a finite number of seconds > 0, got {time_limit}")
    config = config or EpisodeConfig()
    task = found.task(check_pose(obj_pose), config=config, control=control)
    if start_q is not None:
        task.start_q = np.asarray(start_q, dtype=float).reshape(6)
    task.joint_noise = float(joint_noise)
    task.series_steps = int(np.ceil(time_limit / config.dt)) + 1
    env = composer.Environment(
        task,
        time_limit=time_limit,
        random_state=seed,
        raise_exception_on_physics_error=False,
        strip_singleton_obs_buffer_dim=True,
    )
    env.physics.legacy_step = False
    return env
