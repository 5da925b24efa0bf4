"""experiments.running.episodes: what an episode's recording says (event texts with units, recorded
steps on the video's frame grid)."""

import numpy as np
import pytest

from envs import Event
from experiments.running.episodes import EVENT_MAGNITUDES, event_text, record_steps


@pytest.mark.parametrize(
    ("event", "text"),
    [
        (Event(1.0, "contact_end:task", ("ur5e/presser/presser", "buttons/cap_0"), 50.512),
         "ur5e/presser/presser / buttons/cap_0: peak force 50.51 N"),
        (Event(1.0, "contact_start:table", ("ur5e/wrist_3_link", "table"), 3.0),
         "ur5e/wrist_3_link / table: force 3 N"),
        (Event(1.0, "press_onset", ("buttons/cap_1",), 0.00412), "buttons/cap_1: travel 4.12 mm"),
        (Event(1.0, "target_enter", ("target",), 0.0298), "target: distance 29.8 mm"),
        (Event(1.0, "pen_down", ("pen", "board"), 1.25), "pen / board: force 1.25 N"),
        (Event(1.0, "joint_limit", ("elbow",), 3.1), "elbow: angle 3.1 rad"),
        (Event(1.0, "ik_cannot_follow", (), 0.0213), "reference tip error 21.3 mm"),
        (Event(1.0, "unstable"), ""),
    ],
)  # fmt: skip
def test_event_text_says_what_the_number_is_with_its_unit(event, text):
    assert event_text(event) == text


def test_every_event_kind_of_the_envs_has_a_unit():
    import envs.events

    documented = envs.events.EventLog.__doc__
    for kind in EVENT_MAGNITUDES:
        assert kind in documented


@pytest.mark.parametrize("kind", sorted(EVENT_MAGNITUDES))
def test_envs_describes_every_event_as_event_text_does(kind):
    """The units moved into envs (envs.describe_event): the same text, byte for byte."""
    from envs import describe_event

    bodies = (("buttons/cap_0",), ("ur5e/presser/presser", "buttons/cap_0"), ())
    for k, magnitude in enumerate([0.0, 1e-9, 0.00412, 0.0298, 0.5, 1.25, 3.1, 50.512, 1234.5]):
        event = Event(0.1 * k, f"{kind}:task" if kind.startswith("contact") else kind,
                      bodies[k % 3], magnitude)  # fmt: skip
        assert describe_event(event) == event_text(event)


def test_recorded_steps_are_the_first_at_or_after_each_frame_time():
    times = 0.002 * np.arange(1, 1001)  # 2 s of control steps at 500 Hz
    steps = record_steps(times, 30.0)
    frames = np.floor((times[steps] - times[0] + 1e-6) * 30).astype(int)
    np.testing.assert_array_equal(frames[:-1], np.arange(len(steps) - 1))
    assert steps[-1] == len(times) - 1  # the last step is recorded too
    for k, step in enumerate(steps[:-1]):
        assert times[step] >= times[0] + k / 30 - 1e-6
        assert step == 0 or times[step - 1] < times[0] + k / 30 - 1e-6
    assert len(record_steps(times[:1], 30.0)) == 1
    assert len(record_steps(times[:0], 30.0)) == 0
