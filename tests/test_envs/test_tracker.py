"""The mink tracker (:mod:`envs.tracker`): start IK and per-step tracking (kinematic, fast),
and its QP assembled in place (:class:`envs.tracker.TrackerQP`) against mink's."""

import daqp
import mink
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


# ------------------------------------------------------------------ TrackerQP against mink
# The tracker's QP assembled in place (:class:`envs.tracker.TrackerQP`) against mink's.
#
# mink itself is the reference: ``mink.build_ik`` on the tracker's tasks and limits, and a
# tracker whose QP mink builds (``qp = None``).  The assembly repeats mink's floating-point
# operations, so the arrays (mink's without its rows bounded by +inf), daqp's solutions and
# tracked joint trajectories must agree to the last bit: an ulp in G can change which
# constraints daqp takes as active where they hold within its primal tolerance, and then the
# solution by as much.  The configurations, across the joint space, put clearance spheres
# under the table, inside the minimum clearance, inside the detection distance and beyond it,
# and joints next to their limits; the targets are near (down to the current pose) and far
# (in any orientation).

#: Rows of the configuration and velocity limits, before the clearance rows.
LIMIT_ROWS = 24


@pytest.fixture(scope="module", params=["presser", "pen"])
def tool(request):
    return request.param


@pytest.fixture(scope="module")
def tracker(tool):
    return Tracker(tool)


def random_state(tracker: Tracker, rng: np.random.Generator, i: int) -> float:
    """Put ``tracker`` in the ``i``-th random state: configuration, target, posture; the
    step length (s) to assemble the QP with."""
    q = HOME_Q + rng.uniform(-1.5, 1.5, 6)
    if i % 4 == 0:  # a joint within 1 mrad of a limit (inside it)
        j = rng.integers(6)
        limit = tracker.ik.model.jnt_range[j, rng.integers(2)]
        q[j] = limit - np.sign(limit) * rng.uniform(0, 1e-3)
    tracker.configuration.update(q)
    tip = tracker.tip_position().copy()
    pose = tracker.configuration.get_transform_frame_to_world(tracker.ik.tip_site, "site")
    quat_xyzw = pose.wxyz_xyz[[1, 2, 3, 0]]
    if i % 7 == 0:  # the target at the tip: a zero error
        tracker.set_target(tip, quat_xyzw)
    elif i % 2:  # anywhere nearby, in any orientation
        quat = rng.normal(size=4)
        tracker.set_target(tip + rng.normal(scale=0.1, size=3), quat / np.linalg.norm(quat))
    else:  # a small step: the small-angle branches of the log and its Jacobian
        quat = quat_xyzw + rng.normal(scale=1e-6, size=4)
        tracker.set_target(tip + rng.normal(scale=1e-3, size=3), quat / np.linalg.norm(quat))
    if i % 3 == 0:
        tracker.posture_task.set_target(HOME_Q + rng.uniform(-0.5, 0.5, 6))
    return (0.002, 0.008, 0.05)[i % 3]


def lowest_clearance(tracker: Tracker) -> float:
    """The clearance spheres' least distance to the table top, m."""
    model, data = tracker.ik.model, tracker.configuration.data
    ids = [model.geom(name).id for name in tracker.ik.clearance_geoms]
    return float(np.min(data.geom_xpos[ids, 2] - model.geom_size[ids, 0]) - TABLE_TOP_Z)


def test_the_qp_is_minks_across_the_joint_space(tracker):
    rng = np.random.default_rng(7)
    seen = {"clearance": 0, "clearance at d_min": 0, "joint limit": 0, "velocity limit": 0}
    for i in range(400):
        dt = random_state(tracker, rng, i)
        target = tracker.frame_task.transform_target_to_world.wxyz_xyz
        fast = [a.copy() for a in tracker.qp.assemble(target, tracker.posture_task.target_q, dt)]
        ref = mink.build_ik(tracker.configuration, tracker.tasks, dt, limits=tracker.limits)
        bounded = np.isfinite(ref.h)
        expected = [ref.P, ref.q, ref.G[bounded], ref.h[bounded]]
        for name, a, b in zip("PqGh", fast, expected, strict=True):
            assert a.shape == b.shape, name
            np.testing.assert_array_equal(a, b, err_msg=name)
        x, _, flag, _ = daqp.solve(*fast)
        x_ref, _, flag_ref, _ = daqp.solve(ref.P, ref.q, ref.G, ref.h)  # all of mink's rows
        assert flag == flag_ref == 1
        np.testing.assert_array_equal(x, x_ref)
        # What the samples exercised: clearance rows, and limits the solution lies on.
        clearance = ref.h[LIMIT_ROWS:]
        seen["clearance"] += np.isfinite(clearance).sum() > 1
        seen["clearance at d_min"] += (clearance == 0.0).any()
        on = np.abs(ref.G @ x_ref - ref.h) < 1e-12
        seen["joint limit"] += on[:12].any()
        seen["velocity limit"] += on[12:LIMIT_ROWS].any()
    assert min(seen.values()) >= 10, seen


def test_a_tracked_path_is_minks(tool):
    """The same start and path, tracked with the QP assembled in place and with mink's,
    through a dive 20 cm under the table (the clearance rows active, the arm held on them)
    and a turn of the tool: the same joint trajectory."""
    tracker, reference = Tracker(tool), Tracker(tool)
    reference.qp = None
    start = np.array([0.5, -0.2, 0.06])
    for t in (tracker, reference):
        assert t.solve_start(start, TOOL_DOWN_XYZW).converged
    np.testing.assert_array_equal(tracker.q, reference.q)
    held = 0
    for k in range(600):
        s = k / 600
        position = start + [0.1 * s, 0.1 * np.sin(3 * s), -0.2 * np.sin(np.pi * s)]
        angle = 0.6 * s  # about x, off the tool's axis
        quat = np.array([np.sin(angle / 2), 0.0, 0.0, np.cos(angle / 2)])
        for t in (tracker, reference):
            t.step(position, quat, dt=0.008)
        np.testing.assert_array_equal(tracker.q, reference.q, err_msg=f"step {k}")
        held += lowest_clearance(tracker) < tracker.settings.clearance + 2e-3
    assert held > 100
