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
* **Malformed actions raise** ``ValueError`` at ``env.step`` (naming the action and what
  was expected; :func:`envs.control.check_action`), as dm_control does for a spec
  violation: not a real numeric array (bool, complex, object, strings), not the spec's shape,
  NaN or inf, outside the spec's bounds, or (pose) a quaternion of norm below 1e-6.  Nothing
  of the episode changes: it goes on with the next valid action.  A pose action's quaternion
  is normalised (one of unit norm within 1e-6 is used as given, bit for bit).
* **Episodes** start with the arm at rest at ``start_q`` (home by default, perturbed by up to
  ``joint_noise`` rad per joint from the seed's random state) after a 0.2 s settle, and end
  at ``time_limit`` s or when the episode cannot go on: a well-formed action the arm cannot
  reach (pose control: ``"ik: no QP solution ..."`` or ``"ik: cannot follow ..."``) or a
  simulation that became unstable (``"unstable: ..."``, also when MuJoCo warned during a step
  and dm_control ended the episode as divergent); ``env.task.failure`` says which ('' at
  the time limit), and so does ``info["failure"]`` in :mod:`envs.gym`.
* **Arguments** of :func:`make` are checked up front: ``TypeError`` for the wrong kind,
  ``ValueError`` for a wrong value, each naming the argument.  ``time_limit`` is at most
  :data:`MAX_TIME_LIMIT` s (the monitors keep one row per physics step).

The batch runner (:func:`envs.run_episode`) steps the same task's hooks with a
:class:`envs.PathFollower`, which is also a policy here.

Physics is stepped with ``mj_step`` (``legacy_step`` off), as the batch runner does.
"""

from __future__ import annotations

import numpy as np
from dm_control import composer

from envs.config import EpisodeConfig
from envs.props import check_pose
from envs.skills import get_skill

#: The longest episode :func:`make` builds, s of simulated time (10 min: 300 000 physics
#: steps of 2 ms, a few MB of monitor series; a longer one would allocate without bound).
MAX_TIME_LIMIT = 600.0
#: The control modes (see :mod:`envs.control`).
CONTROLS = ("pose", "joint")


def _is_integer(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _real_number(name: str, value) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                      np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    return float(value)


def _real_array(name: str, value, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        array = np.asarray(value)
    except Exception as exc:  # noqa: BLE001  (ragged sequences and the like)
        raise ValueError(f"{name} must be {what}, got {type(value).__name__} ({exc})") from None
    if array.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be {what} of real numbers, got dtype {array.dtype}")
    if array.shape != shape:
        raise ValueError(f"{name} must be {what}, got shape {array.shape}")
    array = array.astype(float)
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be {what}, finite, got {array.tolist()}")
    return array


def _check_arguments(found, placement, obj_pose, seed, control, config, time_limit,
                     joint_noise):  # fmt: skip
    if not _is_integer(placement):
        raise TypeError(f"placement must be an int, got {type(placement).__name__} {placement!r}")
    if obj_pose is None and not 0 <= placement < len(found.placements):
        last = len(found.placements) - 1
        raise ValueError(f"placement {placement!r}: {found.name} has placements 0..{last}")
    if not (seed is None or _is_integer(seed) or isinstance(seed, np.random.RandomState)):
        raise TypeError(f"seed must be None, an int or a RandomState, got {seed!r}")
    if _is_integer(seed) and not 0 <= seed < 2**32:
        raise ValueError(f"seed must be in [0, 2**32), got {seed}")
    if not isinstance(control, str) or control not in CONTROLS:
        raise ValueError(f"control must be one of {CONTROLS}, got {control!r}")
    if config is not None and not isinstance(config, EpisodeConfig):
        raise TypeError(f"config must be an EpisodeConfig or None, got {type(config).__name__}")
    time_limit = _real_number("time_limit", time_limit)
    if not (np.isfinite(time_limit) and 0 < time_limit <= MAX_TIME_LIMIT):
        raise ValueError(
            f"time_limit must be a finite number of seconds in (0, {MAX_TIME_LIMIT:g}] "
            f"(MAX_TIME_LIMIT), got {time_limit!r}"
        )
    joint_noise = _real_number("joint_noise", joint_noise)
    if not (np.isfinite(joint_noise) and joint_noise >= 0):
        raise ValueError(f"joint_noise must be a finite number of rad >= 0, got {joint_noise!r}")
    return time_limit, joint_noise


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
        placement: the index (an int, not a bool) of the skill's placement
            (``Skill.placements``) whose object pose builds the scene (0 or 1; write has only
            0).  Its range is not checked when ``obj_pose`` is given (it is ignored then).
        obj_pose: the object pose (7,) (or RAIL's (N, 7) form): position m, quaternion xyzw
            of unit norm (within 1e-2), finite.
        seed: the environment's random state (the start perturbation ``joint_noise``): None,
            an int in [0, 2**32) or a ``numpy.random.RandomState``.
        control: ``"pose"`` or ``"joint"`` actions (:data:`CONTROLS`).
        config: the clocks and tolerances (default :class:`envs.EpisodeConfig`).
        time_limit: the episode's length, s of simulated time (settle included): finite, in
            (0, :data:`MAX_TIME_LIMIT`].
        start_q: the arm's start configuration (6,) rad, finite (default: home).
        joint_noise: the half width of a uniform perturbation of ``start_q``, rad, finite
            and >= 0.

    Raises:
        TypeError: an argument of the wrong kind (placement not an int, seed, config,
            time_limit or joint_noise not a number, a non-real array).
        ValueError: an argument of the wrong value, naming it; ``envs.UnknownSkillError`` (a
            ValueError) for an unknown skill.
    """
    found = get_skill(skill)
    time_limit, joint_noise = _check_arguments(
        found, placement, obj_pose, seed, control, config, time_limit, joint_noise
    )
    if obj_pose is None:
        obj_pose = np.asarray(found.placements[placement], dtype=float)
    obj_pose = check_pose(obj_pose, name="obj_pose")
    if start_q is not None:
        start_q = _real_array("start_q", start_q, (6,), "a (6,) array of joint angles, rad")
    config = config or EpisodeConfig()
    task = found.task(obj_pose, config=config, control=control)
    if start_q is not None:
        task.start_q = start_q
    task.joint_noise = joint_noise
    # One monitor row per physics step after the settle: at most this many control steps of
    # ik_period physics steps fit in time_limit (the first one is taken whatever the limit).
    task.series_steps = config.ik_period * (int(np.ceil(time_limit / config.ik_dt)) + 1)
    env = composer.Environment(
        task,
        time_limit=time_limit,
        random_state=seed,
        raise_exception_on_physics_error=False,
        strip_singleton_obs_buffer_dim=True,
    )
    env.physics.legacy_step = False
    return env
