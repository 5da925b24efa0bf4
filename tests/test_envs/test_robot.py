"""The MJCF of the UR5e: kinematics equal to the DH kinematics, dynamics as documented."""

import mujoco
import numpy as np
from dm_control import mjcf

from envs.robot import HOME_Q, LINK_NAMES, UR5e, dh_forward_kinematics
from envs.tools import TOOL_SPECS, Tool


def _compiled(robot):
    physics = mjcf.Physics.from_mjcf_model(robot.mjcf_model)
    return physics.model.ptr, physics.data.ptr


def test_mjcf_fk_equals_dh_fk_on_random_configurations():
    robot = UR5e()
    model, data = _compiled(robot)
    flange = model.body(robot.flange.full_identifier).id
    qadr = [model.joint(j.full_identifier).qposadr[0] for j in robot.joints]
    qs = np.random.default_rng(0).uniform(-2 * np.pi, 2 * np.pi, size=(500, 6))
    expected = dh_forward_kinematics(qs)
    for q, transform in zip(qs, expected, strict=True):
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.xpos[flange], transform[:3, 3], atol=1e-9, rtol=0)
        np.testing.assert_allclose(
            data.xmat[flange].reshape(3, 3), transform[:3, :3], atol=1e-9, rtol=0
        )


def test_dh_fk_batched_matches_single():
    qs = np.random.default_rng(1).uniform(-3, 3, size=(5, 6))
    batched = dh_forward_kinematics(qs)
    for q, transform in zip(qs, batched, strict=True):
        np.testing.assert_array_equal(dh_forward_kinematics(q), transform)


def test_home_posture_faces_plus_x_with_the_tool_down():
    transform = dh_forward_kinematics(HOME_Q)
    assert transform[0, 3] > 0.3
    np.testing.assert_allclose(transform[:3, 2], [0, 0, -1], atol=1e-12)


def test_limits_gains_masses_and_gravity_compensation_are_the_ur5e_ones():
    robot = UR5e()
    model, _ = _compiled(robot)
    np.testing.assert_allclose(model.actuator_forcerange[:, 1], [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(model.jnt_range[model.joint("elbow").id], [-np.pi, np.pi])
    masses = [model.body(n).mass[0] for n in LINK_NAMES]
    np.testing.assert_allclose(masses, [3.761, 8.058, 2.846, 1.37, 1.3, 0.365])
    assert all(model.body_gravcomp[model.body(n).id] == 1 for n in LINK_NAMES)
    # Every moving link has collision geometry.
    for name in LINK_NAMES:
        body = model.body(name).id
        assert any(model.geom_contype[g] for g in np.flatnonzero(model.geom_bodyid == body))


def test_tool_tips_are_at_their_documented_lengths():
    for kind, spec in TOOL_SPECS.items():
        robot = UR5e()
        tool = Tool(kind=kind)
        robot.attach(tool, robot.attachment_site)
        model, data = _compiled(robot)
        qadr = [model.joint(j.full_identifier).qposadr[0] for j in robot.joints]
        data.qpos[qadr] = HOME_Q
        mujoco.mj_kinematics(model, data)
        flange = dh_forward_kinematics(HOME_Q)
        tip = data.site_xpos[model.site(tool.tip_site.full_identifier).id]
        np.testing.assert_allclose(tip, flange[:3, 3] + spec.tip_length * flange[:3, 2], atol=1e-12)


def test_the_rigid_pen_has_no_joint_and_the_pen_has_its_spring():
    assert Tool(kind="pen", rigid=True).pen_joint is None
    joint = Tool(kind="pen").pen_joint
    assert joint.stiffness == 150 and tuple(joint.range) == (0, 0.020)
