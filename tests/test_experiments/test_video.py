"""experiments.recording.video: MP4s of episodes (PyAV), rendered in the worker, embedded."""

import dataclasses
from pathlib import Path

import av
import mujoco
import numpy as np
import pytest
from data_dirs import RAIL_DIR, needs_rail_data
from rerun.chunk import RrdReader

from envs import compile_task, make_task
from experiments.data import rail as rail_data
from experiments.recording.recorder import FRAME_TIMELINE, TIMELINE, RunRecorder, VideoFile
from experiments.recording.video import FPS, HEIGHT, WIDTH, Mp4Writer, VideoRecorder

DATA = RAIL_DIR or Path("no RAIL data")
needs_data = needs_rail_data


def decode(path) -> tuple[list[np.ndarray], list[float], float]:
    """(frames, presentation times s, average rate) of an MP4."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        frames, times = [], []
        for frame in container.decode(stream):
            frames.append(frame.to_ndarray(format="rgb24"))
            times.append(float(frame.pts * frame.time_base))
        return frames, times, float(stream.average_rate)


def _gradient(k: int, width: int = 64, height: int = 48) -> np.ndarray:
    x = np.linspace(0, 255, width, dtype=np.float32)
    image = np.broadcast_to(x[None, :, None], (height, width, 3)).copy()
    image[..., 1] = 8 * k % 256
    return image.astype(np.uint8)


def test_mp4_writer_frames_round_trip(tmp_path):
    writer = Mp4Writer(tmp_path / "clip.mp4", width=64, height=48)
    for k in range(20):
        writer.write(_gradient(k))
    assert writer.part_path.exists() and not (tmp_path / "clip.mp4").exists()
    path = writer.close()
    assert path == tmp_path / "clip.mp4" and not writer.part_path.exists()
    frames, times, rate = decode(path)
    assert len(frames) == 20 and frames[0].shape == (48, 64, 3)
    assert rate == FPS
    np.testing.assert_allclose(times, np.arange(20) / FPS, atol=1e-3)
    # lossy, but close: the green ramp of frame 10 survives
    assert abs(float(frames[10][..., 1].mean()) - 80) < 4
    with pytest.raises(ValueError, match="shape"):
        Mp4Writer(tmp_path / "bad.mp4", width=64, height=48).write(np.zeros((4, 4, 3), np.uint8))


def test_aborted_writer_leaves_nothing(tmp_path):
    writer = Mp4Writer(tmp_path / "clip.mp4", width=64, height=48)
    writer.write(_gradient(0))
    writer.abort()
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def scene():
    model, data = compile_task(make_task("press", np.array([0.8, -0.28, 0.056, 0, 0, 0, 1.0])))
    mujoco.mj_forward(model, data)
    return model, data


def test_video_recorder_renders_thirty_frames_a_second(scene, tmp_path):
    model, data = scene
    video = VideoRecorder(tmp_path / "episode.mp4", width=160, height=90)
    for k in range(1, 251):  # 0.5 s of control steps
        video(0.002 * k, model, data)
    path, frame_times = video.finish()
    frames, times, _ = decode(path)
    assert len(frames) == len(frame_times) == 15 and frames[0].shape == (90, 160, 3)
    np.testing.assert_allclose(np.diff(frame_times), 1 / FPS, atol=0.002)
    assert video.seconds > 0 and not video.error


def test_a_failing_video_never_stops_the_episode(scene, tmp_path):
    model, data = scene
    blocker = tmp_path / "file"
    blocker.write_text("")
    video = VideoRecorder(blocker / "episode.mp4", width=64, height=48)  # cannot be written
    for k in range(1, 30):
        video(0.002 * k, model, data)  # no exception
    assert video.finish() is None and video.error


def test_a_video_embedded_in_a_recording(tmp_path):
    from test_recorder import make_episode

    writer = Mp4Writer(tmp_path / "clip.mp4", width=64, height=48)
    for k in range(12):
        writer.write(_gradient(k))
    writer.close()
    episode = make_episode("press/placement_0/m/user_1/demo_0", steps=12)
    episode = dataclasses.replace(episode, video=VideoFile(tmp_path / "clip.mp4", episode.times))
    with RunRecorder(tmp_path / "run.rrd") as recorder:
        recorder.log_episode(episode)
    chunks = RrdReader(tmp_path / "run.rrd").store().stream().to_chunks()
    entity = f"/{episode.path}/video"
    static = [c for c in chunks if c.entity_path == entity and c.is_static]
    assert static and "AssetVideo:blob" in static[0].to_record_batch().schema.names
    (refs,) = [c.to_record_batch() for c in chunks if c.entity_path == entity and not c.is_static]
    assert len(refs) == 12
    assert refs.column(FRAME_TIMELINE).to_pylist() == list(range(12))
    np.testing.assert_array_equal(
        refs.column(TIMELINE).cast("int64").to_numpy(), np.round(episode.times * 1e9)
    )
    reader = RrdReader(tmp_path / "run.rrd")
    (entry,) = reader.blueprints()
    origins = [
        origin
        for chunk in reader.store(store=entry).stream().to_chunks()
        if "ViewBlueprint:space_origin" in chunk.to_record_batch().schema.names
        for origin in chunk.to_record_batch().column("ViewBlueprint:space_origin").to_pylist()
    ]
    assert any(str(origin).strip("/[]'\"").endswith("/video") for origin in origins)


@needs_data
@pytest.mark.slow
def test_a_press_episode_renders_to_thirty_frames_a_second_and_the_same_result(tmp_path):
    """A RAIL press episode with --video: the MP4 has a frame every 1/30 s of the episode,
    640x360, and the episode's results are those of the run without video."""
    from experiments import rail
    from experiments.protocols import rail as protocol_rail
    from experiments.recording import selection
    from experiments.running.episodes import run_spec

    argv = ["--skill", "press", "--users", "1", "--placement", "0", "--out", str(tmp_path / "out"),
            "--record", str(tmp_path / "r.rrd"), "--video", str(tmp_path / "v"),
            "--record-episodes", "0"]  # fmt: skip
    protocol, options = rail.parse_options(argv)
    demos = rail_data.load_skill(DATA, "PRESSING", users=[1])
    specs = selection.select(options, protocol_rail.plan(protocol, demos)[0])
    spec = specs[0]
    assert spec.record and spec.video and not any(s.record or s.video for s in specs[1:])
    with_video = run_spec(spec)
    plain = run_spec(dataclasses.replace(spec, video="", record=False))
    frames, times, rate = decode(with_video.video)
    sim_time = float(with_video.row["sim_time"])
    assert (
        len(frames) == int(np.floor(sim_time * FPS + 1e-6))
        or abs(len(frames) - sim_time * FPS) <= 1
    )
    assert frames[0].shape == (HEIGHT, WIDTH, 3) and rate == FPS
    assert with_video.recording.video is not None
    for column in ("success", "tracking_rms", "tracking_max", "sim_time", "n_presses",
                   "peak_travel", "peak_force"):  # fmt: skip
        assert with_video.row[column] == plain.row[column], column
