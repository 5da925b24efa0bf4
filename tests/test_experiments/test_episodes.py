"""experiments.running.episodes: the steps an episode's recording keeps (on the video's frame
grid); the event texts are envs' (tests/test_envs/test_events.py)."""

import numpy as np

from experiments.running.episodes import record_steps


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
