"""The scenes build from RAIL object poses in both task configurations, where the data says."""

import mujoco
import numpy as np
import pytest

from envs.events import ROLE_ARM, ROLE_SUPPORT, ROLE_TARGET, ROLE_TOOL, ROLE_WORKING
from envs.geometry import scene_geometry
from envs.props import TABLE_TOP_Z, ButtonParams, local_to_world, yaw_of
from envs.skills import canonical_skill, make_task
from envs.task import compile_task

SKILLS = ["PRESSING", "PUSHING", "REACHING", "WRITING"]


@pytest.mark.parametrize("skill", SKILLS)
@pytest.mark.parametrize("index", [0, 1])
def test_scene_builds_at_rest_without_contacts(demo, skill, index):
    d = demo(skill, 1, index)
    task = make_task(skill, d.obj)
    model, data = compile_task(task)
    mujoco.mj_step(model, data)
    roles = task.geom_roles(model)
    assert {ROLE_ARM, ROLE_TOOL, ROLE_WORKING, ROLE_SUPPORT} <= set(roles.tolist())
    touching = {tuple(sorted((roles[a], roles[b]))) for a, b in data.contact.geom[: data.ncon]}
    # At rest only the block stands on the table.
    assert touching <= {(ROLE_TARGET, ROLE_SUPPORT)}, touching


def test_button_caps_sit_where_both_configurations_press(demo):
    for index in (0, 1):
        d = demo("PRESSING", 1, index)
        task = make_task("press", d.obj)
        tops = task.panel.cap_tops
        # The demonstration ends on the second cap, below its rest top.
        assert np.linalg.norm(d.pos[-1, :2] - tops[1, :2]) < task.panel.params.cap_radius
        assert d.pos[-1, 2] < tops[1, 2] - task.panel.params.press_threshold
        # Before that it presses the first cap: its lowest point while over it.
        over_first = np.linalg.norm(d.pos[:, :2] - tops[0, :2], axis=1) < 0.02
        assert d.pos[over_first, 2].min() < tops[0, 2] - task.panel.params.press_threshold
        np.testing.assert_allclose(tops[:, 2], d.obj[2] + 0.014)


def test_button_parameters_are_checked():
    p = ButtonParams()
    assert 2.0 < p.preload + p.stiffness * 0.005 < 5.0  # a 5 mm press takes a push-button force
    with pytest.raises(ValueError, match="release_threshold"):
        ButtonParams(press_threshold=0.001, release_threshold=0.002)
    with pytest.raises(ValueError, match="housing_clearance"):
        ButtonParams(housing_clearance=0.02)


def test_block_stands_where_the_push_engages_it(demo):
    for index in (0, 1):
        d = demo("PUSHING", 1, index)
        block = make_task("push", d.obj).block
        assert block.start[2] == pytest.approx(TABLE_TOP_Z + block.params.size / 2)
        np.testing.assert_allclose(
            np.linalg.norm(block.goal[:2] - block.start[:2]), block.params.engage
        )
        # The demonstration ends pushing along the push direction.
        tail = d.pos[-1, :2] - d.pos[-100, :2]
        assert tail @ block.push_dir > 0.8 * np.linalg.norm(tail)
        # Its end is inside the block's footprint had the block not moved: it pushes.
        local = d.pos[-1, :2] - block.start[:2]
        assert abs(local @ block.push_dir) < block.params.size / 2


def test_whiteboard_corner_and_height(demo):
    d = demo("WRITING", 1, 0)
    task = make_task("write", d.obj)
    model, data = compile_task(task)
    g = model.geom(task.board.geom.full_identifier).id
    assert data.geom_xpos[g][2] + model.geom_size[g][2] == pytest.approx(d.obj[2])
    low = data.geom_xpos[g][:2] - model.geom_size[g][:2]
    high = data.geom_xpos[g][:2] + model.geom_size[g][:2]
    np.testing.assert_allclose(low, d.obj[:2], atol=1e-12)
    assert np.all(d.pos[:, :2] > low) and np.all(d.pos[:, :2] < high)


def test_scene_geometry_describes_every_geom(demo):
    task = make_task("press", demo("PRESSING", 1, 0).obj)
    model, data = compile_task(task)
    geoms = scene_geometry(model)
    assert len(geoms) == model.ngeom
    caps = [g for g in geoms if g.name.startswith("buttons/cap_")]
    assert len(caps) == 2 and all(g.type == "cylinder" and g.collides for g in caps)
    # Body pose composed with the local pose gives the geom's world position.
    for g in geoms:
        rotation = data.xmat[g.body_id].reshape(3, 3)
        np.testing.assert_allclose(
            data.xpos[g.body_id] + rotation @ g.pos,
            data.geom_xpos[model.geom(g.name).id],
            atol=1e-12,
        )


def test_pose_helpers_and_validation():
    q = np.array([0, 0, np.sin(0.25), np.cos(0.25)])
    assert yaw_of(q) == pytest.approx(0.5)
    obj = np.r_[1.0, 2.0, 0.0, q]
    np.testing.assert_allclose(
        local_to_world(obj, np.array([1.0, 0.0])), [1 + np.cos(0.5), 2 + np.sin(0.5)]
    )
    with pytest.raises(ValueError, match="shape"):
        make_task("press", np.zeros(5))
    with pytest.raises(ValueError, match="unit norm"):
        make_task("press", np.zeros(7))
    with pytest.raises(ValueError, match="no room for the housing"):
        make_task("press", np.r_[0.7, 0.0, -0.03, 0, 0, 0, 1])
    with pytest.raises(ValueError, match="unknown skill"):
        canonical_skill("juggling")
    assert canonical_skill("PRESSING") == "press"
