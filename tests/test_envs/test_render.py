"""envs.render: offscreen frames at a fixed rate of simulated time, and the scene camera."""

import mujoco
import numpy as np
import pytest

from envs import SCENE_CAMERA, FrameRenderer, camera_eye, compile_task, make_task

#: A RAIL-like button panel pose: position m + quaternion xyzw.
PANEL_POSE = np.array([0.8, -0.28, 0.056, 0.0, 0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def scene():
    model, data = compile_task(make_task("press", PANEL_POSE))
    mujoco.mj_forward(model, data)
    return model, data


def test_frames_every_thirtieth_of_a_second(scene):
    model, data = scene
    frames = []
    renderer = FrameRenderer(lambda time, pixels: frames.append((time, pixels)), width=320,
                             height=180)  # fmt: skip
    dt = 0.002
    times = 0.01 + dt * np.arange(1, 501)  # 1 s of control steps, not starting at 0
    try:
        for now in times:
            renderer(float(now), model, data)
    finally:
        renderer.close()
    # frame k at the first step at or after t0 + k / 30: 0 .. 29 in 0.998 s
    assert len(frames) == 30 == len(renderer.frame_times)
    expected = [times[np.searchsorted(times, times[0] + k / 30 - 1e-6)] for k in range(30)]
    np.testing.assert_allclose(renderer.frame_times, expected)
    pixels = frames[0][1]
    assert pixels.shape == (180, 320, 3) and pixels.dtype == np.uint8
    assert pixels.std() > 10  # not a blank image: the table and the robot are in view
    with pytest.raises(RuntimeError, match="closed"):
        renderer(2.0, model, data)


def test_a_long_step_hands_over_the_frame_once_per_frame_time(scene):
    model, data = scene
    times = []
    renderer = FrameRenderer(lambda time, pixels: times.append(time), width=64, height=64)
    try:
        renderer(0.0, model, data)
        renderer(0.1, model, data)  # three frame times passed: 1/30, 2/30, 3/30
    finally:
        renderer.close()
    assert times == [0.0, 0.1, 0.1, 0.1]


def test_bad_arguments():
    with pytest.raises(ValueError, match="fps"):
        FrameRenderer(lambda *_: None, fps=0)
    with pytest.raises(ValueError, match="even"):
        FrameRenderer(lambda *_: None, width=641)


def test_camera_eye_is_where_mujoco_puts_the_camera(scene):
    model, data = scene
    renderer = mujoco.Renderer(model, 64, 64)
    try:
        camera = mujoco.MjvCamera()
        SCENE_CAMERA.apply(camera)
        renderer.update_scene(data, camera=camera)
        mujoco_position = np.mean([eye.pos for eye in renderer.scene.camera], axis=0)
    finally:
        renderer.close()
    position, lookat = camera_eye(SCENE_CAMERA)
    np.testing.assert_allclose(position, mujoco_position, atol=1e-4)
    np.testing.assert_allclose(lookat, SCENE_CAMERA.lookat)
    assert np.linalg.norm(position - lookat) == pytest.approx(SCENE_CAMERA.distance)
