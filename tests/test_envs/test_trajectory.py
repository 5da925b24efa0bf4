"""Time parametrisation of paths."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from envs.config import EpisodeConfig
from envs.trajectory import node_times, resample_quaternions, slerp_quaternions, time_parametrize


def _line(m=50):
    return np.c_[np.linspace(0, 0.3, m), np.zeros(m), np.full(m, 0.1)]


def test_duration_ramps_and_hold():
    traj = time_parametrize(
        _line(), np.linspace(0, 4, 1000), EpisodeConfig(ramp_in=0.5, ramp_out=0.3, hold=0.5)
    )
    assert traj.motion_end == pytest.approx(4 + 0.4)
    assert traj.duration == pytest.approx(4.9, abs=traj.dt)
    np.testing.assert_allclose(traj.pos[0], _line()[0], atol=1e-12)
    np.testing.assert_allclose(traj.pos[-1], _line()[-1], atol=1e-9)
    assert np.all(traj.vel[0] == 0) and np.all(traj.vel[-1] == 0)
    hold = traj.t >= traj.motion_end
    assert np.ptp(traj.pos[hold], axis=0).max() < 1e-12
    # Gentle start: speed grows smoothly from 0 over the ramp.
    speed = np.linalg.norm(traj.vel, axis=1)
    assert speed[int(0.05 / traj.dt)] < 0.01 * speed.max()
    # The velocity is the derivative of the positions.
    fd = np.gradient(traj.pos[:, 0], traj.dt)
    assert np.abs(fd - traj.vel[:, 0]).max() < 2e-3 * speed.max() + 1e-6


def test_speed_profile_comes_from_demo_times():
    # Demo times that dwell: first half of the samples take 3 s, second half 1 s.
    times = np.r_[np.linspace(0, 3, 500, endpoint=False), np.linspace(3, 4, 500)]
    traj = time_parametrize(_line(1000), times, EpisodeConfig(ramp_in=0.0, ramp_out=0.0, hold=0.0))
    half = np.argmin(np.abs(traj.t - 3.0))
    assert traj.pos[half, 0] == pytest.approx(0.15, abs=2e-3)


def test_node_times_average_several_demos():
    t = node_times(3, [np.linspace(0, 2, 10), np.linspace(1, 5, 20)])
    np.testing.assert_allclose(t, [0, 1.5, 3.0])


def test_bad_inputs_are_rejected_with_reasons():
    with pytest.raises(ValueError, match="path must be"):
        time_parametrize(np.zeros(5), np.linspace(0, 1, 5), EpisodeConfig())
    with pytest.raises(ValueError, match="strictly increasing"):
        time_parametrize(_line(), np.zeros(10), EpisodeConfig())
    with pytest.raises(ValueError, match="quats must be"):
        time_parametrize(_line(), np.linspace(0, 1, 5), EpisodeConfig(), quats=np.zeros((3, 4)))
    with pytest.raises(ValueError, match="must be >= 0 and fit"):
        time_parametrize(_line(), np.linspace(0, 0.5, 5), EpisodeConfig(ramp_in=0.5, ramp_out=0.3))


def test_slerp_and_quaternions_follow_nodes():
    q0 = Rotation.identity().as_quat()
    q1 = Rotation.from_euler("z", 90, degrees=True).as_quat()
    q = slerp_quaternions(np.array([0.0, 1.0]), np.array([q0, q1]), np.array([0.5, 2.0]))
    np.testing.assert_allclose(Rotation.from_quat(q[0]).as_euler("xyz", degrees=True)[2], 45)
    np.testing.assert_allclose(Rotation.from_quat(q[1]).as_euler("xyz", degrees=True)[2], 90)
    quats = Rotation.from_euler("z", np.linspace(0, 60, 50)[:, None], degrees=True).as_quat()
    traj = time_parametrize(_line(), np.linspace(0, 2, 100), EpisodeConfig(), quats=quats)
    ang = Rotation.from_quat(traj.quat[[0, -1]]).as_euler("xyz", degrees=True)[:, 2]
    np.testing.assert_allclose(ang, [0, 60], atol=1e-6)


def test_resample_quaternions_aligns_a_recording_with_the_nodes():
    recorded = Rotation.from_euler("z", np.linspace(0, 90, 301)[:, None], degrees=True).as_quat()
    nodes = resample_quaternions(recorded, 4)
    angles = Rotation.from_quat(nodes).as_euler("xyz", degrees=True)[:, 2]
    np.testing.assert_allclose(angles, [0, 30, 60, 90], atol=1e-9)
    with pytest.raises(ValueError, match="quats must be"):
        resample_quaternions(np.zeros((5, 3)), 4)
