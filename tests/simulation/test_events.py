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
    EventLog,
    HysteresisDetector,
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
