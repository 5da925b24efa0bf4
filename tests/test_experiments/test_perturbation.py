"""The perturbation sampler: sizes, determinism, common random numbers, reachability, the
moved scene (against scipy's rotations), the drawn training subsets, and the planned suite."""

from __future__ import annotations

import math

import numpy as np
import pytest
from data_dirs import RAIL_DIR, needs_rail_data
from scipy.spatial.transform import Rotation

from envs.props import yaw_of
from experiments.cli import parse_method_specs
from experiments.protocols import perturbation as pt
from experiments.protocols.generalise import GeneraliseProtocol, ProtocolError, plan

KEY = ("press", "start", 0, "1", 0)
START = np.array([0.55, -0.34, 0.45])


def _reachable(_position) -> str:
    return ""


@pytest.mark.parametrize("axis", ["start", "shift", "yaw"])
def test_a_draw_is_a_pure_function_of_its_key(axis):
    def draws(key, first=0):  # 16 draws: a yaw's one random number is its sense
        return [pt.perturb(axis, 10.0, d, key, START, _reachable)[0].cells()
                for d in range(first, first + 16)]  # fmt: skip

    assert draws(KEY) == draws(KEY)
    assert [c["draw"] for c in draws(KEY)] == list(range(16))
    strip = [{k: v for k, v in c.items() if k != "draw"} for c in draws(KEY)]
    assert strip != [{k: v for k, v in c.items() if k != "draw"} for c in draws(KEY, 16)]
    assert draws(KEY) != draws(("press", "start", 1, "1", 0))


def test_sizes_are_the_levels_and_directions_are_shared_across_levels():
    small, _ = pt.perturb("start", 5.0, 0, KEY, START, _reachable)
    large, _ = pt.perturb("start", 20.0, 0, KEY, START, _reachable)
    assert np.linalg.norm(small.offset) == pytest.approx(0.05)
    assert np.linalg.norm(large.offset) == pytest.approx(0.20)
    assert large.offset == pytest.approx(4 * small.offset)  # common random numbers
    shift, _ = pt.perturb("shift", 5.0, 0, KEY, START, _reachable)
    assert shift.shift[2] == 0 and np.linalg.norm(shift.shift) == pytest.approx(0.05)
    turn, _ = pt.perturb("yaw", 15.0, 0, KEY, START, _reachable)
    assert abs(turn.yaw) == pytest.approx(math.radians(15))
    assert not turn.shift.any() and not turn.offset.any()


def test_starts_are_uniform_on_the_sphere():
    directions = np.array([pt.perturb("start", 1.0, d, KEY, START, _reachable)[0].offset / 0.01
                           for d in range(2000)])  # fmt: skip
    assert np.abs(directions.mean(axis=0)).max() < 0.06
    # uniform on the sphere: each coordinate uniform on [-1, 1], so its variance is 1/3
    assert directions.var(axis=0) == pytest.approx([1 / 3] * 3, abs=0.03)


def test_an_unreachable_start_is_redrawn_and_counted():
    refused = []

    def problem(position):
        if len(refused) < 3:
            refused.append(position)
            return "the start IK did not converge"
        return ""

    p, reasons = pt.perturb("start", 10.0, 0, KEY, START, problem)
    assert p.redraws == 3 and reasons == ["the start IK did not converge"] * 3
    assert not any(np.allclose(START + p.offset, r) for r in refused)
    with pytest.raises(RuntimeError, match="unreachable"):
        pt.perturb("start", 10.0, 0, KEY, START, lambda _: "never")


def test_the_real_arm_refuses_a_start_out_of_reach_or_in_the_table():
    import envs

    obj = np.array([0.799, -0.282, 0.056, 0.0, 0.0, -0.66, 0.75])
    obj[3:] /= np.linalg.norm(obj[3:])
    assert envs.start_problem("press", obj, START) == ""
    assert "did not converge" in envs.start_problem("press", obj, START + [0.6, 0, 0])
    assert "table top" in envs.start_problem("press", obj, START - [0, 0, 0.5])


def test_the_moved_scene_is_a_rigid_motion_about_the_object():
    obj = np.array([0.8, -0.28, 0.056, *Rotation.from_euler("z", 40, degrees=True).as_quat()])
    p = pt.Perturbation("yaw", 30.0, 0, np.zeros(3), np.array([0.03, -0.02, 0.0]),
                        math.radians(30))  # fmt: skip
    moved = p.move_object(obj)
    assert math.degrees(yaw_of(moved[3:])) == pytest.approx(70)
    expected = Rotation.from_euler("z", 30, degrees=True) * Rotation.from_quat(obj[3:])
    assert abs(np.dot(moved[3:], expected.as_quat())) == pytest.approx(1)
    point = np.array([0.7, -0.2, 0.1])
    turned = Rotation.from_euler("z", 30, degrees=True).apply(point - obj[:3])
    assert p.move_with_object(point, obj) == pytest.approx(obj[:3] + p.shift + turned)


def test_training_subsets_are_nested_and_leave_the_tested_one_out():
    subsets = {k: pt.training_subset(8, k, KEY, 2) for k in (1, 2, 4, 7)}
    tested = {t for _, t in subsets.values()}
    assert tested == {pt.tested_index(8, KEY, 2)}
    for k, (learned, left_out) in subsets.items():
        assert len(learned) == k and left_out not in learned
    assert set(subsets[1][0]) <= set(subsets[2][0]) <= set(subsets[4][0]) <= set(subsets[7][0])
    with pytest.raises(ValueError, match="between 1 and 7"):
        pt.training_subset(8, 8, KEY, 0)


def test_protocol_values_are_checked():
    methods = parse_method_specs("cartesian")
    with pytest.raises(ProtocolError, match="distinct axes"):
        GeneraliseProtocol("press", methods, (("start", (5.0,)), ("start", (10.0,))))
    with pytest.raises(ProtocolError, match="number > 0"):
        GeneraliseProtocol("press", methods, (("shift", (0.0,)),))
    with pytest.raises(ProtocolError, match="counts of demonstrations"):
        GeneraliseProtocol("press", methods, (("demos", (2.5,)),))


@needs_rail_data
def test_the_plan_is_the_same_twice_and_keys_every_episode_once():
    from experiments.data import rail as rail_data

    demos = rail_data.load_skill(RAIL_DIR, "PRESSING")
    protocol = GeneraliseProtocol("press", parse_method_specs("cartesian,dmp"),
                                  (("start", (10.0,)), ("shift", (5.0,)), ("yaw", (15.0,)),
                                   ("demos", (2.0,))), episodes=3, smoke=True)  # fmt: skip
    specs, cells, fits, sampler = plan(protocol, demos)
    again, again_cells, _, _ = plan(protocol, demos)
    # 2 episodes per level (smoke), the unperturbed and 4 axes' levels, 2 methods
    assert len(specs) == 2 * 5 * 2
    keys = [tuple(c.values())[:3] + (s.method, s.test_user, s.demo)
            for s, c in zip(specs, cells, strict=True)]
    assert len(set(keys)) == len(keys)
    assert cells == again_cells
    assert len({s.entity_path for s in specs}) == len(specs)  # a recording keeps them apart
    assert all(np.array_equal(a.path, b.path) for a, b in zip(specs, again, strict=True))
    # every method runs the same perturbed episodes
    by_method = {m: [(c["axis"], c["draw"], c["offset_x"], s.test_user) for s, c in
                     zip(specs, cells, strict=True) if s.method == m] for m in ("cartesian", "dmp")}
    assert by_method["cartesian"] == by_method["dmp"]
    moved = [s for s, c in zip(specs, cells, strict=True) if c["axis"] == "start"]
    assert all(not s.fault for s in moved)
    demos_fits = [f for f, _ in fits if len(f.train) == 2]
    assert len(demos_fits) == 2 * 2  # one per draw and method
