"""Property-based checks of the environments' actions (Hypothesis): whatever an agent sends,
``env.step`` either accepts it and returns finite observations, or raises a ``ValueError``
that names the action and changes nothing of the episode."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import envs
from envs.control import check_action

SIZES = {"pose": 7, "joint": 6}
_ENVS: dict = {}


def environment(control: str, gym: bool = False):
    """One environment per control mode (and wrapper), built once: a refused action changes
    nothing, and an ended episode is reset before the next example."""
    key = (control, gym)
    if key not in _ENVS:
        if gym:
            from envs import gym as envs_gym

            _ENVS[key] = envs_gym.make("reach", control=control, time_limit=60.0)
        else:
            _ENVS[key] = envs.make("reach", control=control, time_limit=60.0)
    return _ENVS[key]


WEIRD_DTYPES = st.sampled_from(
    [np.float64, np.float32, np.int64, np.int8, np.uint8, np.bool_, np.complex128, "U3", object]
)
SHAPES = hnp.array_shapes(min_dims=0, max_dims=2, min_side=0, max_side=9)
FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)


@st.composite
def arrays_of_any_kind(draw):
    """Arrays of any shape and dtype with any values (NaN, inf, huge)."""
    dtype = draw(WEIRD_DTYPES)
    shape = draw(SHAPES)
    if dtype is object:
        return np.array(draw(st.lists(st.one_of(FLOATS, st.text(max_size=2), st.none()),
                                      max_size=8)), dtype=object)  # fmt: skip
    if dtype == "U3":
        return draw(hnp.arrays("U3", shape))
    elements = None
    if np.dtype(dtype).kind == "f":
        width = np.dtype(dtype).itemsize * 8
        elements = st.floats(allow_nan=True, allow_infinity=True, width=width)
    if np.dtype(dtype).kind == "c":
        elements = st.complex_numbers(allow_nan=True, allow_infinity=True)
    return draw(hnp.arrays(dtype, shape, elements=elements))


@st.composite
def near_valid(draw, control: str, reference: np.ndarray):
    """The right shape near the arm's current state, with some entries replaced by anything
    (NaN, inf, huge, zero quaternion)."""
    size = SIZES[control]
    noise = np.array(draw(st.lists(st.floats(-0.02, 0.02), min_size=size, max_size=size)))
    action = reference + noise
    if control == "pose" and draw(st.booleans()):
        action[3:] = draw(st.sampled_from([np.zeros(4), np.full(4, 1e-9), action[3:] * 0.5]))
    for i in draw(st.lists(st.integers(0, size - 1), max_size=2)):
        action[i] = draw(FLOATS)
    return action if draw(st.booleans()) else action.tolist()


def reference_action(env, timestep, control: str) -> np.ndarray:
    obs = timestep.observation
    if control == "pose":
        return np.r_[obs["tool_tip_position"], obs["tool_tip_quaternion"]]
    return np.array(obs["joint_positions"], dtype=float)


def check_step(env, timestep, action, control):
    """One step: accepted with finite observations, or refused naming the action (and the
    episode untouched: same time, same state)."""
    before = env.physics.time(), env.physics.data.qpos.copy()
    try:
        timestep = env.step(action)
    except ValueError as exc:
        assert str(exc).startswith("action: expected a finite real array"), exc
        assert f"({SIZES[control]},)" in str(exc)
        assert env.physics.time() == before[0]
        assert np.array_equal(env.physics.data.qpos, before[1])
        return timestep
    for name, value in timestep.observation.items():
        assert np.isfinite(value).all(), name
    assert timestep.reward is None or np.isfinite(timestep.reward)
    if timestep.last():
        # the time limit (60 s) is far: an ended episode says why
        assert env.task.failure, "an episode ended with no failure"
    return env.reset() if timestep.last() else timestep


@pytest.mark.parametrize("control", sorted(SIZES))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(action=arrays_of_any_kind())
def test_any_array_is_refused_or_steps_finitely(control, action):
    env = environment(control)
    timestep = env.reset()
    check_step(env, timestep, action, control)


@pytest.mark.slow
@pytest.mark.parametrize("control", sorted(SIZES))
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_near_valid_actions_are_refused_or_step_finitely(control, data):
    env = environment(control)
    timestep = env.reset()
    for _ in range(3):
        action = data.draw(near_valid(control, reference_action(env, timestep, control)))
        timestep = check_step(env, timestep, action, control)


@pytest.mark.slow
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_the_gymnasium_step_refuses_the_same_actions(data):
    env = environment("pose", gym=True)
    observation, _ = env.reset(seed=0)
    reference = np.r_[observation["tool_tip_position"], observation["tool_tip_quaternion"]]
    action = data.draw(st.one_of(arrays_of_any_kind(), near_valid("pose", reference)))
    try:
        observation, reward, terminated, truncated, info = env.step(action)
    except ValueError as exc:
        assert str(exc).startswith("action: "), exc
        return
    assert all(np.isfinite(v).all() for v in observation.values()) and np.isfinite(reward)
    assert not truncated  # 60 s are far
    assert terminated == bool(info["failure"])


@settings(max_examples=60, deadline=None)
@given(action=arrays_of_any_kind(), size=st.sampled_from([6, 7]))
def test_check_action_returns_a_finite_array_of_the_size_or_raises(action, size):
    low, high = np.full(size, -5.0), np.full(size, 5.0)
    try:
        checked = check_action(action, size, low, high)
    except ValueError as exc:
        assert str(exc).startswith("action: expected a finite real array"), exc
        return
    assert checked.dtype == np.float64 and checked.shape == (size,)
    assert np.isfinite(checked).all() and (checked >= low).all() and (checked <= high).all()
    if size == 7:
        assert np.linalg.norm(checked[3:]) == pytest.approx(1.0)


def test_a_unit_quaternion_is_used_as_given_and_another_is_normalised():
    action = np.r_[0.4, 0.1, 0.3, np.float32([0.0, 1.0, 0.0, 0.0]) * np.float32(1 - 3e-8)]
    assert np.array_equal(check_action(action, 7), action)  # bit for bit
    half = np.r_[0.4, 0.1, 0.3, 0.0, 0.5, 0.0, 0.0]
    np.testing.assert_array_equal(check_action(half, 7), [0.4, 0.1, 0.3, 0.0, 1.0, 0.0, 0.0])
