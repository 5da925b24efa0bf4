"""Start IK and per-step tracking of the mink tracker (kinematic, fast)."""

import numpy as np
import pytest

from envs.episode import TOOL_DOWN_XYZW
from envs.props import TABLE_TOP_Z
from envs.robot import HOME_Q
from envs.tracker import Tracker, home_branch_violation, start_posture

WORKSPACE_CORNERS = [
    [0.39, -0.56, -0.01],
    [0.85, 0.06, 0.03],
    [0.55, -0.33, 0.49],
    [0.40, 0.47, 0.0],
    [0.80, -0.30, 0.06],
]


@pytest.fixture(scope="module")
def presser():
    return Tracker("presser")


def test_start_converges_on_the_home_branch_across_the_workspace(presser):
    for point in WORKSPACE_CORNERS:
        result = presser.solve_start(np.array(point), TOOL_DOWN_XYZW)
        assert result.converged, (point, result.reason)
        assert result.position_error < 1e-5 and result.rotation_error < 1e-4
        assert result.q[2] > 0.15 and np.sin(result.q[4]) < -0.1  # elbow up, wrist as home
        np.testing.assert_allclose(presser.tip_position(), point, atol=1e-5)


def test_start_posture_faces_the_point():
    q = start_posture(np.array([0.6, 0.3, 0.1]))
    assert q[0] == pytest.approx(
        np.pi + np.arctan2(0.3, 0.6) - np.arcsin(0.1333 / np.hypot(0.6, 0.3))
    )


def test_unreachable_starts_are_reported_not_raised(presser):
    far = presser.solve_start(np.array([1.2, 0.0, 0.1]), TOOL_DOWN_XYZW)
    assert not far.converged and "did not converge" in far.reason
    # Right above the base the arm cannot reach with the tool down: it stalls.
    above = presser.solve_start(np.array([0.05, 0.05, 0.3]), TOOL_DOWN_XYZW)
    assert not above.converged and "did not converge" in above.reason


def test_configurations_off_the_home_branch_are_named():
    assert home_branch_violation(HOME_Q) == ""
    elbow_down = np.array([np.pi, -0.3, -0.6, -np.pi / 2, -np.pi / 2, 0.0])  # wrist in front
    assert "elbow-up" in home_branch_violation(elbow_down)
    near_singular = HOME_Q.copy()
    near_singular[2] = 0.05
    assert "elbow-up" in home_branch_violation(near_singular)
    assert "wrist branch" in home_branch_violation(HOME_Q + [0, 0, 0, 0, np.pi, 0])
    # Facing -x (base 0) but with the upper arm leaning back: the wrist is behind the base.
    over = np.array([0.0, -2.6, 1.0, -np.pi / 2, -np.pi / 2, 0.0])
    assert "shoulder" in home_branch_violation(over)


def test_tracking_a_moving_target_has_micrometre_error():
    tracker = Tracker("pen")
    start = np.array([0.6, -0.3, 0.05])
    assert tracker.solve_start(start, TOOL_DOWN_XYZW).converged
    errors = []
    for k in range(1, 501):  # 0.1 m/s along y for 1 s
        target = start + np.array([0.0, 0.1 * k * 0.002, 0.0])
        tracker.step(target, TOOL_DOWN_XYZW, dt=0.002)
        errors.append(np.linalg.norm(tracker.tip_position() - target))
    assert max(errors) < 1e-5


@pytest.mark.parametrize("tool", ["presser", "pen"])
def test_table_clearance_keeps_the_arm_and_tool_off_the_table(tool):
    tracker = Tracker(tool)
    assert tracker.solve_start(np.array([0.45, 0.0, 0.05]), TOOL_DOWN_XYZW).converged
    for _ in range(600):  # a target 30 cm under the table top
        tracker.step(np.array([0.45, 0.0, -0.3]), TOOL_DOWN_XYZW, dt=0.002)
    model, data = tracker.ik.model, tracker.configuration.data
    ids = [model.geom(name).id for name in tracker.ik.clearance_geoms]
    lowest = data.geom_xpos[ids, 2] - model.geom_size[ids, 0] - TABLE_TOP_Z
    assert lowest.min() == pytest.approx(tracker.settings.clearance, abs=5e-4)
    assert tracker.errors()[0] > 0.2  # the IK gave up the target, not the clearance


def test_the_qp_falls_back_to_another_solver_when_daqp_fails(monkeypatch):
    import mink

    import envs.tracker

    tracker = Tracker("presser")
    start = np.array([0.6, -0.2, 0.1])
    assert tracker.solve_start(start, TOOL_DOWN_XYZW).converged
    monkeypatch.setattr(envs.tracker.daqp, "solve", lambda *args: (None, None, -1, {}))
    target = start + [0.002, 0.0, 0.0]
    tracker.step(target, TOOL_DOWN_XYZW, dt=0.002)
    assert tracker.fallbacks == 1
    np.testing.assert_allclose(tracker.tip_position(), target, atol=1e-5)
    tracker.fallback_solvers = []
    with pytest.raises(mink.NoSolutionFound):
        tracker.step(target, TOOL_DOWN_XYZW, dt=0.002)
