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


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"placement": 1.5}, TypeError, "placement must be an int"),
        ({"placement": True}, TypeError, "placement must be an int"),
        ({"placement": 2}, ValueError, "placement 2: press has placements 0..1"),
        ({"placement": -1}, ValueError, "placement -1"),
        ({"obj_pose": np.zeros(7)}, ValueError, "obj_pose quaternion must be unit norm"),
        ({"obj_pose": np.zeros(6)}, ValueError, r"obj_pose must have shape \(7,\)"),
        ({"obj_pose": np.r_[0.6, 0, 0.1, 0, 0, 0, 1] + 0j}, ValueError, "obj_pose must be a real"),
        ({"obj_pose": np.r_[np.nan, 0, 0.1, 0, 0, 0, 1]}, ValueError, "obj_pose must be finite"),
        ({"seed": 1.5}, TypeError, "seed must be None, an int"),
        ({"seed": -1}, ValueError, "seed must be in"),
        ({"control": "torque"}, ValueError, "control must be one of"),
        ({"config": {"dt": 0.002}}, TypeError, "config must be an EpisodeConfig"),
        ({"time_limit": 1e7}, ValueError, r"time_limit .* \(0, 600\]"),
        ({"time_limit": 0.0}, ValueError, "time_limit"),
        ({"time_limit": np.inf}, ValueError, "time_limit"),
        ({"time_limit": "20"}, TypeError, "time_limit must be a real number"),
        ({"start_q": [1.0, 2.0]}, ValueError, r"start_q must be a \(6,\) array"),
        ({"start_q": np.full(6, np.nan)}, ValueError, "start_q .* finite"),
        ({"start_q": np.zeros(6, complex)}, TypeError, "start_q .* real numbers"),
        ({"joint_noise": -0.1}, ValueError, "joint_noise must be a finite number of rad >= 0"),
        ({"joint_noise": np.nan}, ValueError, "joint_noise"),
    ],
)
def test_make_checks_its_arguments_up_front(kwargs, error, match):
    with pytest.raises(error, match=match):
        envs.make("press", **kwargs)


def test_the_shortest_and_the_longest_time_limits():
    env = envs.make("reach", time_limit=1e-6)  # one control step, whatever the limit
    timestep = env.reset()
    action = np.r_[timestep.observation["tool_tip_position"],
                   timestep.observation["tool_tip_quaternion"]]  # fmt: skip
    assert env.step(action).last() and env.task.failure == ""
    assert envs.make("reach", time_limit=envs.environment.MAX_TIME_LIMIT).task.series_steps == (
        4 * (75_000 + 1)
    )


@pytest.mark.parametrize(
    ("control", "action", "match"),
    [
        ("pose", np.full(7, np.nan), r"\(7,\) tool-tip pose.*non-finite"),
        ("pose", np.r_[0.4, 0.1, 0.3, 0.0, 0.0, 0.0, 0.0], "quaternion .* norm 0.0"),
        ("pose", np.zeros(6), r"got shape \(6,\)"),
        ("pose", np.zeros(8), r"got shape \(8,\)"),
        ("pose", np.r_[0.4, 0.1, 0.3, 1, 0, 0, 0] + 0j, "got dtype complex128"),
        ("pose", np.r_[5.0, 0.1, 0.3, 1, 0, 0, 0], "outside the action spec's bounds|outside"),
        ("joint", np.full(6, np.inf), r"\(6,\) joint position targets, rad.*non-finite"),
        ("joint", np.ones(6, dtype=bool), "got dtype bool"),
        ("joint", np.array(["0"] * 6), "got dtype <U1"),
        ("joint", [0.0, None, 0, 0, 0, 0], "got dtype object"),
        ("joint", np.full(6, 100.0), "outside"),
    ],
)
def test_malformed_actions_raise_and_change_nothing(control, action, match):
    env = envs.make("press", control=control, time_limit=1.0)
    timestep = env.reset()
    qpos, time = env.physics.data.qpos.copy(), env.physics.time()
    with pytest.raises(ValueError, match=f"^action: expected a finite real array .*{match}"):
        env.step(action)
    assert env.physics.time() == time and np.array_equal(env.physics.data.qpos, qpos)
    hold = (np.r_[timestep.observation["tool_tip_position"],
                  timestep.observation["tool_tip_quaternion"]]
            if control == "pose" else timestep.observation["joint_positions"])  # fmt: skip
    assert not env.step(hold).last() and env.task.failure == ""  # the episode goes on


def test_a_divergent_step_says_so_in_the_failure_and_in_gymnasium():
    from envs import gym

    env = gym.make("press", time_limit=1.0)
    observation, _ = env.reset(seed=0)
    action = np.r_[observation["tool_tip_position"], observation["tool_tip_quaternion"]]
    env.environment.physics.data.qvel[0] = 1e12  # MuJoCo's BADQVEL in the next step
    _, reward, terminated, truncated, info = env.step(action)
    assert terminated and not truncated and reward == 0.0
    assert info["failure"].startswith("unstable: MuJoCo warned mjWARN_BADQVEL")
    with pytest.raises(gym.ResetNeeded):
        env.step(action)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^action: .*got shape \(3,\)"):
        env.step(action[:3])


def test_run_episode_reports_a_complex_or_ragged_path_and_bad_orientations():
    obj = envs.get_skill("reach").placements[0]
    times = np.linspace(0.0, 2.0, 50)
    path = np.linspace([0.4, 0.1, 0.3], [0.45, 0.1, 0.3], 20)
    result = envs.run_episode("reach", path + 0j, obj, demo_times=times)
    assert result.reason == "path: must be a real (M, 3) array, got dtype complex128"
    assert envs.run_episode("reach", [[0, 0, 0], [1]], obj, demo_times=times).reason.startswith(
        "path: not an (M, 3) array"
    )
    quats = np.zeros((20, 4))
    result = envs.run_episode("reach", path, obj, demo_times=times, orientations=quats)
    assert result.reason == "path: quats must be finite quaternions xyzw of non-zero norm"
    result = envs.run_episode("reach", path, obj, demo_times=times, orientations=quats + 1j)
    assert result.reason.startswith("path: quats must be real")


@pytest.mark.parametrize(
    ("demo_times", "match"),
    [
        (np.array([0.0, np.nan, 2.0]), "strictly increasing"),
        (np.array([0.0, 1.0, np.inf]), "finite and span at most 600 s"),
        (np.array([0.0, 1e7]), "span at most 600 s"),  # 5e9 samples of 2 ms
        (np.array([0.0, 1.0 + 1j]), "real numbers"),
        (np.array(["0", "1"]), "real numbers"),
        ([], "demo_times is empty"),
        ("0 1 2", "demo_times must be"),
    ],
)
def test_run_episode_refuses_unusable_demonstration_times(demo_times, match):
    path = np.linspace([0.4, 0.1, 0.3], [0.45, 0.1, 0.3], 20)
    with pytest.raises(ValueError, match=match):
        envs.run_episode("reach", path, envs.get_skill("reach").placements[0],
                         demo_times=demo_times)  # fmt: skip


def test_run_episode_refuses_a_config_or_recorder_of_the_wrong_kind():
    path = np.linspace([0.4, 0.1, 0.3], [0.45, 0.1, 0.3], 20)
    obj, times = envs.get_skill("reach").placements[0], np.linspace(0.0, 2.0, 50)
    with pytest.raises(TypeError, match="config must be an EpisodeConfig"):
        envs.run_episode("reach", path, obj, demo_times=times, config={"dt": 0.002})
    with pytest.raises(TypeError, match="recorder must be callable"):
        envs.run_episode("reach", path, obj, demo_times=times, recorder="log.txt")
    with pytest.raises(ValueError, match="obj_pose must be a real"):
        envs.run_episode("reach", path, np.asarray(obj) + 0j, demo_times=times)
