"""The scenes as composer environments (:func:`envs.make`): specs, observations, the two action
kinds, seeds, the skill's reward, the path follower as one agent among others, Gymnasium."""

import numpy as np
import pytest

import envs
from envs.episode import PathFollower
from envs.trajectory import time_parametrize

OBSERVED = {
    "press": {"button_travel": (2,)},
    "push": {"block_position": (3,), "block_quaternion": (4,), "goal_position": (3,)},
    "reach": {"target_position": (3,)},
    "write": {"pen_compression": (1,)},
}


@pytest.mark.parametrize("skill", sorted(OBSERVED))
def test_observations_and_the_pose_action_spec(skill):
    env = envs.make(skill, time_limit=0.5)
    timestep = env.reset()
    shapes = {k: np.shape(v) for k, v in timestep.observation.items()}
    assert shapes == {"joint_positions": (6,), "joint_velocities": (6,),
                      "tool_tip_position": (3,), "tool_tip_quaternion": (4,),
                      **OBSERVED[skill]}  # fmt: skip
    spec = env.action_spec()
    assert spec.shape == (7,) and spec.name == "tip_pose"
    assert np.allclose(timestep.observation["joint_positions"], envs.robot.HOME_Q, atol=0.01)
    assert env.control_timestep() == pytest.approx(0.008)


def test_pose_actions_move_the_tip_and_the_episode_ends_at_the_time_limit():
    env = envs.make("reach", time_limit=1.0)
    timestep = env.reset()
    start = timestep.observation["tool_tip_position"].copy()
    target = np.r_[start, timestep.observation["tool_tip_quaternion"]]
    steps = 0
    while not timestep.last():
        target[2] -= 0.0005  # 62.5 mm/s down
        timestep = env.step(target)
        steps += 1
    assert steps == round((1.0 - 0.2) / 0.008)  # the settle hold counts toward the limit
    moved = start - timestep.observation["tool_tip_position"]
    assert moved[2] == pytest.approx(0.0005 * steps, abs=0.003)
    assert np.abs(moved[:2]).max() < 0.002 and env.task.failure == ""


def test_joint_actions_reach_their_targets():
    env = envs.make("press", control="joint", time_limit=1.0)
    timestep = env.reset()
    assert env.action_spec().shape == (6,)
    goal = timestep.observation["joint_positions"] + np.array([0.1, -0.05, 0.05, 0, 0, 0.2])
    while not timestep.last():
        timestep = env.step(goal)
    assert np.abs(timestep.observation["joint_positions"] - goal).max() < 2e-3


def test_the_seed_sets_the_start_perturbation():
    def start(seed):
        env = envs.make("reach", seed=seed, joint_noise=0.05, time_limit=0.1)
        return env.reset().observation["joint_positions"]

    assert np.array_equal(start(3), start(3))
    assert not np.allclose(start(3), start(4))
    assert np.abs(start(3) - envs.robot.HOME_Q).max() <= 0.05 + 1e-3


def test_an_unreachable_pose_ends_the_episode_with_the_reason():
    env = envs.make("reach", time_limit=2.0)
    timestep = env.reset()
    far = np.r_[timestep.observation["tool_tip_position"] + [0.0, 0.0, -0.3],
                timestep.observation["tool_tip_quaternion"]]  # fmt: skip
    timestep = env.step(far)
    assert timestep.last() and env.task.failure.startswith("ik: cannot follow")


@pytest.mark.slow
def test_the_path_follower_presses_both_buttons_as_an_agent_in_the_environment(demo):
    demo = demo("PRESSING", 1, 0)
    config = envs.EpisodeConfig()
    trajectory = time_parametrize(demo.pos[::10], demo.time, config)
    env = envs.make("press", obj_pose=demo.obj, time_limit=trajectory.t[-1] + config.settle)
    follower = PathFollower(trajectory, config.ik_period)
    assert follower.start(env.task).converged  # the task now starts at the path's start
    timestep, rewards = env.reset(), []
    while not timestep.last():
        timestep = env.step(follower(timestep))
        rewards.append(timestep.reward)
    assert env.task.failure == ""
    assert rewards[0] == 0.0 and rewards[-1] == 1.0 and 0.5 in rewards  # cap 0, then cap 1
    batch = envs.run_episode("press", demo.pos[::10], demo.obj, demo_times=demo.time)
    assert batch.success and batch.summary.in_order


def test_gymnasium_wrapper():
    from envs import gym  # gymnasium is a dev dependency: this test does not skip
    env = gym.make("push", time_limit=0.1)
    observation, info = env.reset(seed=0)
    assert env.observation_space.contains(observation) and info == {}
    assert env.action_space.shape == (7,)
    action = np.r_[observation["tool_tip_position"], observation["tool_tip_quaternion"]]
    done = False
    while not done:
        observation, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    assert truncated and not terminated and info["failure"] == "" and reward == 0.0
