"""Episodes: tracking accuracy, the task events, determinism and failure reporting."""

import dataclasses

import mujoco
import numpy as np
import pytest

from envs import episode
from envs.episode import EpisodeConfig, EpisodeResult, run_episode, run_task, validity
from envs.props import ButtonParams
from envs.skills import make_task
from envs.skills.press import PressTask
from envs.trajectory import time_parametrize

#: The first configuration's button pose (PRESSING user 1, demonstration 0).
BUTTON_POSE = np.array([0.79, -0.28, 0.056, 0.018, -0.013, -0.663, 0.748])
BUTTON_POSE[3:] /= np.linalg.norm(BUTTON_POSE[3:])
BOARD_POSE = np.array([0.430, -0.555, -0.022, 0.0, 0.0, 0.0, 1.0])


def _vertical(top: np.ndarray, depth: float, start: float = 0.03, n: int = 20) -> np.ndarray:
    """A path (n, 3) from ``start`` m above ``top`` straight down to ``depth`` m below it."""
    return np.linspace(top + [0, 0, start], top - [0, 0, depth], n)


def _press(depth: float):
    """A dynamic episode pressing the second cap ``depth`` m below its rest top."""
    top = make_task("press", BUTTON_POSE).panel.cap_tops[1]
    path = _vertical(top, depth)
    return run_episode("press", path, BUTTON_POSE, demo_times=np.linspace(0, 1.5, 20))


def test_the_tool_5_mm_into_a_button_presses_it():
    result = _press(0.005)
    assert result.completed and result.unwanted_contacts == 0, result.reason
    first, second = result.summary.buttons
    assert second.n_presses == 1 and first.n_presses == 0
    assert 0.003 < second.peak_travel < 0.006
    assert 2.0 < second.peak_force < 5.0
    assert [e.kind for e in result.events if e.kind.startswith("press")] == ["press_onset"]
    travel = result.series.skill_series["button_travel"][:, 1]
    assert travel[-1] == pytest.approx(second.peak_travel, abs=5e-4)  # held at the end


def test_a_tool_hovering_1_cm_above_a_button_does_not_touch_it():
    result = _press(-0.010)
    assert result.completed and not result.success
    assert result.summary.n_presses == 0 and result.summary.peak_force == 0.0
    assert result.series.skill_series["button_travel"].max() <= 0.0  # never pushed in
    assert not [e for e in result.events if e.kind.startswith("contact")]


def test_same_inputs_same_episode_bit_for_bit():
    first, second = _press(0.005), _press(0.005)
    for field in dataclasses.fields(first.series):
        a, b = getattr(first.series, field.name), getattr(second.series, field.name)
        if isinstance(a, dict):
            assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
        else:
            assert np.array_equal(a, b), field.name
    assert first.events == second.events
    assert first.tracking_rms == second.tracking_rms


def test_kinematic_tracking_of_a_rail_demonstration_is_below_0_1_mm(demo):
    d = demo("REACHING", 1, 0)
    result = run_episode("reach", d.pos, d.obj, demo_times=d.time, mode="kinematic")
    assert result.completed, result.reason
    assert result.tracking_rms < 1e-4 and result.tracking_max < 1e-4
    assert result.ik_failures == 0 and result.joint_limit_hits == 0


def test_demonstrated_orientations_are_tracked(demo):
    from scipy.spatial.transform import Rotation

    from envs.trajectory import resample_quaternions

    d = demo("REACHING", 1, 0)
    quats = resample_quaternions(d.raw_quat, len(d.pos))
    result = run_episode(
        "reach", d.pos, d.obj, demo_times=d.time, orientations=quats, mode="kinematic"
    )
    assert result.completed and result.tracking_rms < 1e-4
    tool = result.series.body_names.index("ur5e/presser/presser")
    final = Rotation.from_quat(result.series.body_quat[-1, tool])
    assert (Rotation.from_quat(quats[-1]).inv() * final).magnitude() < 1e-3


def test_series_and_recorder_cover_every_step():
    calls = []
    top = make_task("press", BUTTON_POSE).panel.cap_tops[1]
    result = run_episode(
        "press",
        _vertical(top, -0.01),
        BUTTON_POSE,
        demo_times=np.linspace(0, 1.0, 20),
        mode="kinematic",
        recorder=lambda t, model, data: calls.append(t),
    )
    s = result.series
    steps = result.steps
    assert len(calls) == steps == len(s.time) and np.array_equal(calls, s.time)
    assert s.q.shape == (steps, 6) and s.tip.shape == s.target.shape == (steps, 3)
    assert s.body_pos.shape == (steps, len(s.body_names), 3)
    assert s.body_quat.shape == (steps, len(s.body_names), 4)
    np.testing.assert_allclose(np.linalg.norm(s.body_quat, axis=2), 1.0)
    assert s.skill_series["button_travel"].shape == (steps, 2)
    assert {g.body for g in result.geometry} <= set(s.body_names)
    assert np.all(np.diff(s.time) > 0)


def test_a_start_that_does_not_converge_is_reported():
    path = np.linspace([1.2, 0.0, 0.1], [1.1, 0.0, 0.1], 10)
    result = run_episode("reach", path, BUTTON_POSE, demo_times=np.linspace(0, 2, 10))
    assert not result.completed and not result.success
    assert result.reason.startswith("start: the start IK did not converge")
    assert result.start.position_error > 0.1 and result.steps == 0


def test_a_path_that_leaves_the_workspace_ends_the_episode_with_a_reason():
    path = np.linspace([0.6, -0.2, 0.2], [1.4, -0.2, 0.2], 10)
    result = run_episode(
        "reach", path, BUTTON_POSE, demo_times=np.linspace(0, 2, 10), mode="kinematic"
    )
    assert result.reason.startswith("ik: cannot follow")
    assert 0 < result.steps < 1000 and result.ik_failures > 0
    assert any(e.kind == "ik_cannot_follow" for e in result.events)


def test_invalid_paths_are_reported_and_invalid_arguments_raise():
    times = np.linspace(0, 2, 10)
    bad = np.full((10, 3), np.nan)
    assert run_episode("press", bad, BUTTON_POSE, demo_times=times).reason.startswith("path:")
    flat = run_episode("press", np.zeros((10, 2)), BUTTON_POSE, demo_times=times)
    assert flat.reason.startswith("path:")
    with pytest.raises(ValueError, match="mode"):
        run_episode("press", np.zeros((10, 3)), BUTTON_POSE, demo_times=times, mode="fast")
    with pytest.raises(ValueError, match="strictly increasing"):
        run_episode("press", np.zeros((10, 3)), BUTTON_POSE, demo_times=np.zeros(10))


def test_an_unstable_simulation_ends_the_episode_with_a_reason():
    # A cap spring far too stiff for the 2 ms step blows up while the arm settles.
    stiff = PressTask(BUTTON_POSE, params=ButtonParams(stiffness=1e8, damping=0.0))
    path = _vertical(stiff.panel.cap_tops[1], 0.005)
    trajectory = time_parametrize(path, np.linspace(0, 1.5, 20), EpisodeConfig())
    result = run_task(stiff, trajectory)
    assert result.reason.startswith("unstable:") and result.physics_warnings >= 1

    # A state that blows up while tracking (here forced from the per-step callback).
    def blow_up(time, model, data):
        if time >= 0.5:
            data.qvel[:] = np.inf

    result = run_task(PressTask(BUTTON_POSE), trajectory, recorder=blow_up)
    assert result.reason.startswith("unstable:") and result.steps == 250
    assert [e.kind for e in result.events][-1] == "unstable"


def test_an_instability_after_another_warning_ends_the_episode():
    # MuJoCo's reset after a bad state zeroes every warning counter, then counts the one bad
    # state: with one warning before, the counters' sum does not change, the counters do.
    task = PressTask(BUTTON_POSE)
    path = _vertical(task.panel.cap_tops[1], 0.005)
    trajectory = time_parametrize(path, np.linspace(0, 1.5, 20), EpisodeConfig())

    def warn_then_blow_up(time, model, data):
        if abs(time - 0.2) < 1e-9:
            data.warning.number[int(mujoco.mjtWarning.mjWARN_CONTACTFULL)] += 1
        if time >= 0.5:
            data.qvel[:] = np.inf

    result = run_task(task, trajectory, recorder=warn_then_blow_up)
    assert result.reason.startswith("unstable:") and result.steps == 250


def test_an_unexpected_error_is_reported_not_raised():
    def broken(time, model, data):
        raise RuntimeError("recorder failed")

    top = make_task("press", BUTTON_POSE).panel.cap_tops[1]
    result = run_episode(
        "press",
        _vertical(top, 0.0),
        BUTTON_POSE,
        demo_times=np.linspace(0, 1, 20),
        recorder=broken,
    )
    assert result.reason == "error: RuntimeError: recorder failed" and not result.success


def test_ik_period_interpolates_between_solves(demo):
    d = demo("REACHING", 1, 0)
    config = EpisodeConfig(ik_period=4, record=False)
    result = run_episode("reach", d.pos, d.obj, demo_times=d.time, mode="kinematic", config=config)
    assert result.completed and result.tracking_rms < 1e-4 and result.series is None
    with pytest.raises(ValueError, match="ik_period"):
        EpisodeConfig(ik_period=0)


# ----------------------------------------------------------------------------- slow
@pytest.mark.slow
@pytest.mark.parametrize("index", [0, 1, 2, 3])
def test_a_tracked_pressing_demonstration_presses_both_buttons_in_order(demo, index):
    d = demo("PRESSING", 1, index)  # indices 0, 2: first configuration; 1, 3: second
    result = run_episode("press", d.pos, d.obj, demo_times=d.time)
    assert result.success, (result.reason, result.summary)
    assert [b.n_presses for b in result.summary.buttons] == [1, 1]
    onsets = [e for e in result.events if e.kind == "press_onset"]
    assert [e.bodies[0] for e in onsets] == ["buttons/cap_0", "buttons/cap_1"]


@pytest.mark.slow
@pytest.mark.parametrize("index", [0, 1])
def test_a_pushing_demonstration_pushes_the_block_into_its_goal(demo, index):
    d = demo("PUSHING", 1, index)
    result = run_episode("push", d.pos, d.obj, demo_times=d.time)
    assert result.success, (result.reason, result.summary)
    assert result.summary.displacement > 0.02 and result.summary.moved_only_by_tool
    assert result.summary.peak_force > 0.5
    block = result.series.skill_series["block_pos"]
    assert np.linalg.norm(block[-1, :2] - block[0, :2]) == pytest.approx(
        result.summary.displacement, abs=1e-3
    )


@pytest.mark.slow
def test_the_pen_along_a_line_on_the_board_leaves_a_trace_of_that_line():
    start, end = np.array([0.55, -0.35]), np.array([0.72, -0.10])
    height = BOARD_POSE[2] + 0.008  # the tracked point 8 mm above the board: pen compressed
    path = np.c_[np.linspace(start, end, 30), np.full(30, height)]
    result = run_episode("write", path, BOARD_POSE, demo_times=np.linspace(0, 3, 30))
    assert result.success, (result.reason, result.summary.pen_on_fraction)
    trace = result.summary.trace
    direction = (end - start) / np.linalg.norm(end - start)
    offsets = trace[:, :2] - start
    along = offsets @ direction
    across = offsets @ np.array([-direction[1], direction[0]])
    assert np.abs(across).max() < 1e-3  # on the line
    assert np.abs(trace[:, 2] - BOARD_POSE[2]).max() < 1e-3  # on the board plane
    assert along.min() < 2e-3 and along.max() > np.linalg.norm(end - start) - 2e-3  # all of it
    assert 0.5 < result.summary.peak_force < 3.5


@pytest.mark.slow
def test_a_writing_demonstration_draws_its_stroke(demo):
    d = demo("WRITING", 1, 1)  # user 1 writes low: 1..8 mm above the board
    result = run_episode("write", d.pos, d.obj, demo_times=d.time)
    assert result.success and result.summary.pen_on_fraction > 0.99
    assert np.abs(result.summary.trace[:, 2] - d.obj[2]).max() < 1e-3
    nearest = np.min(
        np.linalg.norm(result.summary.trace[::50, None, :2] - d.pos[None, :, :2], axis=2), axis=1
    )
    assert nearest.max() < 2e-3  # the ink follows the demonstrated stroke


#: Pressing demonstrations whose second press stops 12-13 mm above the marker, i.e. barely
#: touches the second cap (see envs.props.ButtonParams): they press only the first button.
SHALLOW_SECOND_PRESSES = {(2, 0), (6, 2)}


@pytest.mark.slow
@pytest.mark.parametrize("skill", ["PRESSING", "PUSHING", "REACHING", "WRITING"])
def test_every_rail_demonstration_is_tracked_within_2_mm_and_succeeds(user_demos, skill):
    """Dynamic tracking of users 1..8 (RMS under 2 mm), in both task configurations."""
    config = EpisodeConfig(record=False)
    failed = set()
    for user in range(1, 9):
        for index, d in enumerate(user_demos(skill, user)):
            result = run_episode(skill, d.pos, d.obj, demo_times=d.time, config=config)
            assert result.completed, (user, index, result.reason)
            assert result.tracking_rms < 2e-3 and result.ik_failures == 0
            assert result.physics_warnings == 0 and result.unwanted_contacts == 0
            if not result.success:
                failed.add((user, index))
                assert [b.n_presses for b in result.summary.buttons] == [1, 0]
    assert failed == (SHALLOW_SECOND_PRESSES if skill == "PRESSING" else set())


def _fingerprint(result) -> tuple:
    series = result.series
    return (result.success, result.reason, result.tracking_rms, result.tracking_max,
            result.steps, result.ik_fallbacks, result.unwanted_contacts,
            [(e.time, e.kind, e.bodies, e.magnitude) for e in result.events],
            series.q.tobytes(), series.tip.tobytes(), series.body_pos.tobytes(),
            {k: v.tobytes() for k, v in series.skill_series.items()})  # fmt: skip


def test_a_reused_scene_gives_a_fresh_scenes_result_bit_for_bit(demo):
    """run_episode keeps the scenes it built (episode._SCENES): an episode after others in
    the same scene, a failed one among them, equals the episode in a fresh scene."""
    press = demo("PRESSING", 1, 0)
    other = demo("PRESSING", 1, 2)  # the same placement, another start pose

    def run(d, **kwargs):
        return run_episode("press", d.pos[::10], press.obj, demo_times=d.time, **kwargs)

    episode._SCENES.clear()
    fresh = _fingerprint(run(press))
    run(other)
    run(other, mode="kinematic")
    unreachable = run_episode("press", press.pos[::10] + [0.8, 0, 0], press.obj,
                              demo_times=press.time)  # fmt: skip
    assert unreachable.reason.startswith(("start:", "ik:"))
    assert len(episode._SCENES) == 1  # all of them in the one scene
    assert _fingerprint(run(press)) == fresh


def test_validity_names_every_reason():
    ok = EpisodeResult(skill="reach", mode="dynamic", tracking_max=0.002)
    assert validity(ok, EpisodeConfig()) == ""
    bad = EpisodeResult(skill="reach", mode="dynamic", ik_failures=3, joint_limit_hits=1,
                        physics_warnings=2, tracking_max=0.04)  # fmt: skip
    reason = validity(bad, EpisodeConfig())
    for words in ("3 IK failures", "1 joint-limit hits", "2 MuJoCo warnings", "40.0 mm > 30 mm"):
        assert words in reason
