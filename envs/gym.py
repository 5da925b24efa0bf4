"""A Gymnasium (1.x) view of an :func:`envs.make` environment.

``envs.gym.GymnasiumEnv(envs.make("press"))`` (or ``envs.gym.make("press", ...)`` with
:func:`envs.make`'s arguments) is a ``gymnasium.Env``: ``observation_space`` a ``Dict`` of
``Box`` es named like the composer observations, ``action_space`` the ``Box`` of the action
spec; ``reset(seed=...)`` -> ``(observation, info)``; ``step(action)`` -> ``(observation,
reward, terminated, truncated, info)``, ``terminated`` when the episode cannot go on
(``info["failure"]`` says why: ``"ik: ..."`` for a pose the arm cannot reach or follow,
``"unstable: ..."`` when the simulation diverged), ``truncated`` at the time limit
(``info["failure"] == ""``).  A malformed action (not a finite real array of the action
space's shape within its bounds; see :func:`envs.control.check_action`) raises
``ValueError`` from ``step``, as :func:`envs.make`'s environment does, and the episode goes
on with the next valid action: it is passed on as given, never cast (a complex, bool or
string array is refused, not converted).  ``step`` before ``reset`` or after the episode
ended raises ``gymnasium.error.ResetNeeded``.  Gymnasium is an optional dependency:
``pip install ".[gym]"``.
"""

from __future__ import annotations

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
    from gymnasium.error import ResetNeeded
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "envs.gym needs gymnasium 1.x: pip install \".[gym]\" (or pip install 'gymnasium>=1,<2')"
    ) from exc

from envs.environment import make as make_environment


def _box(spec) -> spaces.Box:
    low = getattr(spec, "minimum", -np.inf)
    high = getattr(spec, "maximum", np.inf)
    shape = spec.shape
    low = np.broadcast_to(low, shape).astype(np.float64)
    return spaces.Box(low, np.broadcast_to(high, shape).astype(np.float64), shape, np.float64)


class GymnasiumEnv(gymnasium.Env):
    """A ``gymnasium.Env`` of a ``composer.Environment`` made by :func:`envs.make`."""

    metadata = {"render_modes": []}

    def __init__(self, environment) -> None:
        self.environment = environment
        self.observation_space = spaces.Dict(
            {name: _box(spec) for name, spec in environment.observation_spec().items()}
        )
        self.action_space = _box(environment.action_spec())
        self._needs_reset = True

    def _observation(self, timestep) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=np.float64) for k, v in timestep.observation.items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.environment.random_state.seed(seed)
        observation = self._observation(self.environment.reset())
        self._needs_reset = False
        return observation, {}

    def step(self, action):
        if self._needs_reset:
            raise ResetNeeded("step() before reset() or after the episode ended: call reset()")
        timestep = self.environment.step(action)  # checked by the task: ValueError
        self._needs_reset = timestep.last()
        failure = self.environment.task.failure
        terminated = bool(timestep.last() and failure)
        truncated = bool(timestep.last() and not failure)
        info = {"failure": failure}
        return self._observation(timestep), float(timestep.reward), terminated, truncated, info


def make(skill: str, **kwargs) -> GymnasiumEnv:
    """``GymnasiumEnv(envs.make(skill, **kwargs))``."""
    return GymnasiumEnv(make_environment(skill, **kwargs))
