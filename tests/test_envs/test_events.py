"""Event log, hysteresis detector and contact classification."""

import mujoco
import numpy as np
import pytest

from envs.events import (
    CONTACT_PROP,
    CONTACT_SELF,
    CONTACT_TABLE,
    CONTACT_TASK,
    ROLE_ARM,
    ROLE_PROP,
    ROLE_SUPPORT,
    ROLE_TARGET,
    ROLE_TOOL,
    ROLE_WORKING,
    ContactMonitor,
    Event,
    EventKind,
    EventLog,
    HysteresisDetector,
    describe,
)

BALL_ON_FLOOR = """
<mujoco><option timestep="0.002" cone="elliptic"/><worldbody>
  <geom name="floor" type="plane" size="1 1 0.1"/>
  <body name="ball" pos="0 0 0.2"><freejoint/>
    <geom name="ball" type="sphere" size="0.05" mass="1"/></body>
</worldbody></mujoco>"""


def test_hysteresis_detector_counts_a_wobbling_press_once():
    detector = HysteresisDetector(on=0.004, off=0.002)
    signal = [0, 0.003, 0.005, 0.0035, 0.006, 0.001, 0.0, 0.0045, 0.0]
    assert [detector.update(x) for x in signal] == [0, 0, 1, 0, 0, -1, 0, 1, -1]
    with pytest.raises(ValueError, match="must not exceed"):
        HysteresisDetector(on=0.001, off=0.002)


def test_event_log_filters_by_kind():
    log = EventLog()
    log.add(0.1, "press_onset", ("cap",), 0.004)
    log.add(0.2, "contact_start:task", ("a", "b"), 1.0)
    assert len(log) == 2 and [e.time for e in log.of_kind("press")] == [0.1]


@pytest.mark.parametrize(
    ("floor", "ball", "expected"),
    [
        (ROLE_TARGET, ROLE_WORKING, CONTACT_TASK),
        (ROLE_TARGET, ROLE_TOOL, CONTACT_PROP),
        (ROLE_PROP, ROLE_WORKING, CONTACT_PROP),
        (ROLE_SUPPORT, ROLE_WORKING, CONTACT_TABLE),
        (ROLE_SUPPORT, ROLE_ARM, CONTACT_TABLE),
        (ROLE_TOOL, ROLE_ARM, CONTACT_SELF),
    ],
)
def test_contact_monitor_classifies_debounces_and_measures_force(floor, ball, expected):
    model = mujoco.MjModel.from_xml_string(BALL_ON_FLOOR)
    data = mujoco.MjData(model)
    log = EventLog()
    monitor = ContactMonitor(model, data, np.array([floor, ball]), log)
    for _ in range(1000):
        mujoco.mj_step(model, data)
        monitor.step(data.time)
    monitor.close()
    assert monitor.counts[expected] == sum(monitor.counts) >= 1
    assert monitor.counts[expected] <= 3  # the bounces are debounced into few intervals
    kind = ("ignored", "task", "table", "prop", "self")[expected]
    assert len(log.of_kind(f"contact_start:{kind}")) == len(log.of_kind(f"contact_end:{kind}"))
    assert monitor.unwanted_count == (0 if expected == CONTACT_TASK else monitor.counts[expected])
    if expected == CONTACT_TASK:
        # At rest, the normal force on the target (the floor, world body 0) is the weight.
        assert monitor.task_force_by_body[0] == pytest.approx(9.81, rel=0.02)
        assert monitor.task_force == pytest.approx(9.81, rel=0.02)
        assert monitor.task_contacts[0].position[2] == pytest.approx(0.0, abs=1e-3)


def test_contact_monitor_rejects_a_wrong_role_array():
    model = mujoco.MjModel.from_xml_string(BALL_ON_FLOOR)
    with pytest.raises(ValueError, match="geom_roles must have shape"):
        ContactMonitor(model, mujoco.MjData(model), np.zeros(3), EventLog())


BALLS_ON_FLOOR = """
<mujoco><option timestep="0.002" cone="{cone}"/>
<default><geom condim="{condim}" margin="0.01" gap="0.01"/></default><worldbody>
  <geom name="floor" type="plane" size="2 2 0.1"/>
  <body pos="0 0 0.049"><freejoint/><geom type="sphere" size="0.05" mass="1"/></body>
  <body pos="0.3 0 0.1"><freejoint/><geom type="sphere" size="0.05" mass="1"/></body>
  <body pos="0.6 0 0.3"><freejoint/><geom type="box" size="0.05 0.05 0.05" mass="1"/></body>
</worldbody></mujoco>"""


@pytest.mark.parametrize("cone", ["elliptic", "pyramidal"])
@pytest.mark.parametrize("condim", [1, 3, 6])
def test_contact_monitor_forces_are_the_normal_forces_of_mj_contact_force(cone, condim):
    # Bodies resting and bouncing on the floor (the target); a contact within the margin
    # but outside the gap has no constraint rows: zero force.
    model = mujoco.MjModel.from_xml_string(BALLS_ON_FLOOR.format(cone=cone, condim=condim))
    data = mujoco.MjData(model)
    monitor = ContactMonitor(model, data, np.array([ROLE_TARGET] + [ROLE_WORKING] * 3), EventLog())
    result, rowless = np.zeros(6), 0
    for _ in range(400):
        mujoco.mj_step(model, data)
        monitor.step(data.time)
        forces = []
        for i in range(data.ncon):
            mujoco.mj_contactForce(model, data, i, result)
            forces.append(float(result[0]))
        rowless += int(np.count_nonzero(data.contact.efc_address < 0))
        total = 0.0
        for force in forces:
            total += force
        # Exactly mj_contactForce's normals, summed in contact order.
        assert [c.force for c in monitor.task_contacts] == forces
        assert monitor.task_force == total == sum(monitor.task_force_by_geom.values())
        if forces:
            assert monitor.task_force_by_body[0] == total
            assert np.array_equal(monitor.task_position(0), data.contact.pos[0])
        else:
            assert monitor.task_position(0) is None
    assert rowless > 0


#: The text of every event kind of the built-in scenes, as recordings show it (byte for byte
#: the texts of experiments.episodes.event_text before the units moved into envs).
EVENT_TEXTS = [
    (Event(1.0, "contact_end:task", ("ur5e/presser/presser", "buttons/cap_0"), 50.512),
     "ur5e/presser/presser / buttons/cap_0: peak force 50.51 N"),
    (Event(1.0, "contact_start:table", ("ur5e/wrist_3_link", "table"), 3.0),
     "ur5e/wrist_3_link / table: force 3 N"),
    (Event(1.0, "press_onset", ("buttons/cap_1",), 0.00412), "buttons/cap_1: travel 4.12 mm"),
    (Event(1.0, "press_release", ("buttons/cap_0",), 0.0014819), "buttons/cap_0: travel 1.482 mm"),
    (Event(1.0, "target_enter", ("target",), 0.0298), "target: distance 29.8 mm"),
    (Event(1.0, "target_exit", ("target",), 0.030001), "target: distance 30 mm"),
    (Event(1.0, "pen_down", ("pen", "board"), 1.25), "pen / board: force 1.25 N"),
    (Event(1.0, "pen_up", ("pen", "board"), 0.0), "pen / board: force 0 N"),
    (Event(1.0, "joint_limit", ("elbow",), 3.1), "elbow: angle 3.1 rad"),
    (Event(1.0, "ik_cannot_follow", (), 0.0213), "reference tip error 21.3 mm"),
    (Event(1.0, "unstable"), ""),
    (Event(1.0, "no_such_kind", ("a", "b"), 2.0), "a / b"),
]  # fmt: skip


@pytest.mark.parametrize(("event", "text"), EVENT_TEXTS)
def test_an_event_text_says_what_the_number_is_with_its_unit(event, text):
    from envs import describe_event

    assert describe_event(event) == text


def test_every_kind_the_scenes_log_declares_its_unit():
    from envs.skills import event_kinds

    kinds = event_kinds()
    assert {e.kind.split(":")[0] for e, _ in EVENT_TEXTS[:-1]} <= set(kinds)
    assert kinds["press_onset"] == EventKind("press_onset", "travel", "m")
    assert describe(Event(0.0, "x", ("b",), 0.5), {"x": EventKind("x", "angle", "rad")}) == (
        "b: angle 0.5 rad"
    )


@pytest.mark.parametrize(
    ("magnitude", "unit"), [("force", ""), ("", "N"), ("length", "cm")]
)
def test_an_event_kind_with_a_magnitude_has_an_si_unit(magnitude, unit):
    with pytest.raises(ValueError, match="needs a unit"):
        EventKind("x", magnitude, unit)
    with pytest.raises(ValueError, match="without ':'"):
        EventKind("x:y")
