"""experiments.recording.recorder: synthetic episodes to an .rrd, read back with RrdReader."""

from __future__ import annotations

import dataclasses
import logging
import re
import time
from collections import defaultdict

import numpy as np
import pyarrow as pa
import pytest
import rerun.blueprint as rrb
from rerun.chunk import Chunk, RrdReader

from experiments.recording.recorder import (
    FRAME_TIMELINE,
    MAX_EPISODE_TABS,
    PATH_TOLERANCE,
    POSE_TOLERANCE,
    SIGNAL_TOLERANCE,
    TIMELINE,
    EpisodeRecording,
    RunRecorder,
    SceneGeom,
    default_blueprint,
    entity_part,
    hold_steps,
    line_steps,
    signal_title,
    simplify_path,
)

log = logging.getLogger(__name__)

RATE_HZ = 30.0
STEPS = 200
PATHS = ("press/placement_0/mc-elmap/user_1/demo_0", "press/placement_0/uniform/user_1/demo_0")
# "ur5e/" is dm_control's name for the attachment frame of the robot (no geom of its own).
MOVING_BODIES = ("ur5e/shoulder_link", "ur5e/forearm_link", "button/cap")
STATIC_BODIES = ("world", "ur5e/", "ur5e/base", "table")
JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
TILTED = np.array([np.sin(np.pi / 8), 0.0, 0.0, np.cos(np.pi / 8)])  # 45 deg about x


def scene_geoms(extra_bodies: int = 0) -> tuple[SceneGeom, ...]:
    """Geoms of every kind on static and moving bodies; a plane on the world body."""

    def geom(body, name, kind, size, pos=(0, 0, 0), quat=IDENTITY, rgba=(0.5, 0.5, 0.5, 1)):
        return SceneGeom(body, name, kind, *map(np.asarray, (size, rgba, pos, quat)))

    return (
        geom("world", "floor", "plane", (0, 0, 0.05)),
        geom("table", "top", "box", (0.4, 0.3, 0.02), pos=(0, 0, -0.02)),
        geom("table", "leg", "box", (0.02, 0.02, 0.35), pos=(0.35, 0.25, -0.4)),
        geom("table", "upright", "capsule", (0.02, 0.1, 0), (0.2, 0, 0.1), TILTED),
        geom("ur5e/base", "base", "cylinder", (0.075, 0.04, 0)),
        geom("ur5e/shoulder_link", "upper", "capsule", (0.06, 0.2, 0), (0, 0, 0.1), TILTED),
        geom("ur5e/shoulder_link", "", "capsule", (0.05, 0.1, 0)),
        geom("ur5e/shoulder_link", "joint", "cylinder", (0.06, 0.07, 0), quat=TILTED),
        geom("ur5e/forearm_link", "forearm", "capsule", (0.04, 0.14, 0), (0.1, 0, 0)),
        geom("button/cap", "cap", "sphere", (0.02, 0, 0), rgba=(1, 0, 0, 1)),
        geom("button/cap", "dome", "ellipsoid", (0.03, 0.03, 0.01)),
        *(
            geom(f"ur5e/link_{i}", f"link_{i}", "cylinder", (0.04, 0.05, 0))
            for i in range(extra_bodies)
        ),
    )


def make_episode(
    path: str, steps: int = STEPS, extra_bodies: int = 0, seed: int = 0
) -> EpisodeRecording:
    """A synthetic episode at 30 Hz: arm links turning by a radian about z on circles of
    0.5 m, slowly at the start and end (at most about 0.1 m/s, like a RAIL arm), a cap pressed
    once in the second half (still before and after), a tip on a helix; the static bodies
    never move."""
    rng = np.random.default_rng(seed)
    times = np.arange(steps) / RATE_HZ
    moving = MOVING_BODIES + tuple(f"ur5e/link_{i}" for i in range(extra_bodies))
    body_names = STATIC_BODIES + moving
    phase = 2 * np.pi * times / times[-1]
    turn = (1 - np.cos(phase / 2)) / 2  # 0 -> 1, smoothly
    angle = turn[:, None] + np.arange(len(body_names)) * 0.1  # (S, B)
    body_pos = np.stack([0.5 * np.cos(angle), 0.5 * np.sin(angle), np.full_like(angle, 0.3)], -1)
    half = angle / 2  # a turn about z by the same angle
    zeros = np.zeros_like(half)
    body_quat = np.stack([zeros, zeros, np.sin(half), np.cos(half)], axis=-1)
    still = len(MOVING_BODIES) - 1  # the cap: still but for a press
    press = np.clip(np.sin(2 * phase), 0, None) * (times > times[-1] / 2) * 0.004
    for b, name in enumerate(body_names):
        if name in STATIC_BODIES:
            body_pos[:, b] = (0.1 * b, 0.0, 0.0)
            body_quat[:, b] = IDENTITY
    cap = len(STATIC_BODIES) + still
    body_pos[:, cap] = (0.6, -0.2, 0.1)
    body_pos[:, cap, 2] -= press
    body_quat[:, cap] = IDENTITY
    tip = np.column_stack([0.3 * np.cos(phase), 0.3 * np.sin(phase), 0.2 - 0.01 * times])
    demos = tuple(tip[::2] + 0.01 * rng.standard_normal((len(tip[::2]), 3)) for _ in range(3))
    return EpisodeRecording(
        path=path,
        times=times,
        geoms=scene_geoms(extra_bodies),
        body_names=body_names,
        body_pos=body_pos,
        body_quat=body_quat,
        demonstrations=demos,
        reproduction=tip[::2].copy(),
        target=tip + 0.001,
        tip=tip,
        joint_names=JOINT_NAMES,
        joints=np.column_stack([np.sin(phase + k) for k in range(len(JOINT_NAMES))]),
        signals={
            "tip_error_m": 0.001 + 0.0002 * np.sin(7 * phase),
            "button_travel_m": np.column_stack([press, 0.5 * press]),
            "contact_force_n": 20 * press / 0.004,
            "tracker/solve_ms": rng.random(steps),
        },
        events=(
            (float(times[steps // 4]), "press_onset", "travel 0.1 mm"),
            (float(times[steps // 2]), "press_max", "travel 4.0 mm"),
            (float(times[-1]), "done", "episode end"),
        ),
        signal_series={"button_travel_m": ("cap_0", "cap_1")},
        eye=np.array([[1.5, -1.0, 1.0], [0.4, 0.0, 0.2]]),
    )


# --------------------------------------------------------------------------------------------
# Reading back


def read_chunks(path) -> list[Chunk]:
    """Every chunk of the file's (first) recording store."""
    return RrdReader(path).store().stream().to_chunks()


def temporal_rows(chunks: list[Chunk]) -> dict[str, int]:
    """Entity path -> number of rows on a timeline (static rows left out)."""
    rows: dict[str, int] = defaultdict(int)
    for chunk in chunks:
        if not chunk.is_static:
            rows[chunk.entity_path] += chunk.num_rows
    return dict(rows)


def column(
    chunks: list[Chunk], entity: str, component: str, timeline: str = TIMELINE
) -> tuple[np.ndarray, list]:
    """(times on ``timeline``, values per row) of ``component`` on ``entity``'s temporal
    chunks, sorted by time; each value is the row's list of instances."""
    times, values = [], []
    for chunk in chunks:
        if chunk.entity_path != f"/{entity}" or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        times.append(batch.column(timeline).cast(pa.int64()).to_numpy())
        values.extend(batch.column(component).to_pylist())
    when = np.concatenate(times)
    order = np.argsort(when, kind="stable")
    return when[order], [values[i] for i in order]


def static_values(chunks: list[Chunk], entity: str, component: str) -> list:
    """The static value of ``component`` on ``entity`` (a list: one item per instance)."""
    for chunk in chunks:
        if chunk.entity_path == f"/{entity}" and chunk.is_static:
            batch = chunk.to_record_batch()
            if component in batch.schema.names:
                return batch.column(component).to_pylist()[-1]
    raise KeyError(f"{entity}: no static {component}")


def held(times_ns: np.ndarray, logged_ns: np.ndarray, logged: np.ndarray) -> np.ndarray:
    """What a latest-at reader shows at ``times_ns`` of values logged at ``logged_ns``."""
    return logged[np.searchsorted(logged_ns, times_ns, side="right") - 1]


def episode_ns(episode: EpisodeRecording) -> np.ndarray:
    return np.round(episode.times * 1e9).astype(np.int64)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """Two episodes recorded into one file: (file path, episodes, chunks)."""
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    episodes = [make_episode(p, seed=i) for i, p in enumerate(PATHS)]
    with RunRecorder(path, recording_id="test-run") as recorder:
        for episode in episodes:
            recorder.log_episode(episode)
    return path, episodes, read_chunks(path)


# --------------------------------------------------------------------------------------------
# Layout and values


def test_file_is_renamed_from_part(recording):
    path, _, _ = recording
    assert path.exists()
    assert not path.with_name(path.name + ".part").exists()
    (entry,) = RrdReader(path).recordings()
    assert (entry.application_id, entry.recording_id) == ("mcelmap", "test-run")


def test_entity_paths_exist_per_episode(recording):
    _, episodes, chunks = recording
    present = {chunk.entity_path for chunk in chunks}
    for episode in episodes:
        root = f"/{episode.path}"
        expected = {
            root,
            *(
                f"{root}/{entity}"
                for entity in ("scene/static", "scene/moving", "demonstrations", "reproduction",
                               "tip_trace", "tip", "joints", "events")
            ),
            *(f"{root}/signals/{entity_part(name)}" for name in episode.signals),
        }  # fmt: skip
        assert expected <= present, sorted(expected - present)


def test_entity_names_have_no_empty_or_dotted_parts(recording):
    _, _, chunks = recording
    for path in {chunk.entity_path for chunk in chunks} - {"/"}:
        for part in path.strip("/").split("/"):
            assert part and not part.startswith(".") and not part.endswith("."), path


@pytest.mark.parametrize(
    ("name", "part"),
    [("ur5e/", "ur5e"), ("buttons/", "buttons"), ("ur5e/presser/", "ur5e.presser"),
     ("/world", "world"), ("ur5e/shoulder_link", "ur5e.shoulder_link"), ("a b", "a_b"),
     ("..", "_..")],
)  # fmt: skip
def test_entity_part(name, part):
    assert entity_part(name) == part


@pytest.mark.parametrize("name", ["", "/", "//"])
def test_entity_part_refuses_empty_names(name):
    with pytest.raises(ValueError, match="empty"):
        entity_part(name)


def test_every_temporal_chunk_is_on_sim_time_and_frame(recording):
    _, episodes, chunks = recording
    for chunk in chunks:
        if chunk.is_static:
            continue
        assert {TIMELINE, FRAME_TIMELINE} <= set(chunk.timeline_names), chunk.entity_path
    for episode in episodes:
        for entity in ("scene/moving", "tip", "joints", "signals/tip_error_m"):
            when, _ = column(chunks, f"{episode.path}/{entity}", "rerun.controls.RowId")
            frames, _ = column(
                chunks, f"{episode.path}/{entity}", "rerun.controls.RowId", FRAME_TIMELINE
            )
            # frame i is the recorded step i, at times[i]
            np.testing.assert_array_equal(episode_ns(episode)[frames], when)
            assert frames[0] == 0 and frames[-1] == len(episode.times) - 1


#: Each geometry archetype and the component whose length counts its instances.
_SIZE_COMPONENTS = {"Boxes3D": "half_sizes", "Capsules3D": "lengths", "Cylinders3D": "lengths",
                    "Ellipsoids3D": "half_sizes"}  # fmt: skip


def _geom_counts(chunks, entity: str) -> dict[str, int]:
    """Instances per geometry archetype logged statically under ``entity`` (absent ones left
    out)."""
    counts = {}
    for primitive, size in _SIZE_COMPONENTS.items():
        try:
            counts[primitive] = len(static_values(chunks, entity, f"{primitive}:{size}"))
        except KeyError:  # no such geometry there
            continue
    return counts


def test_static_bodies_are_logged_once_and_only_moving_ones_per_step(recording):
    _, episodes, chunks = recording
    rows = temporal_rows(chunks)
    episode = episodes[0]
    root = episode.path
    assert f"/{root}/scene/static" not in rows
    # floor (world), top and leg (table); upright (table); base (ur5e/base)
    assert _geom_counts(chunks, f"{root}/scene/static") == {
        "Boxes3D": 3, "Capsules3D": 1, "Cylinders3D": 1,
    }  # fmt: skip
    # one chunk of static geometry per episode for the static bodies
    assert sum(c.entity_path == f"/{root}/scene/static" for c in chunks) == 1
    # upper, the unnamed one, forearm; joint; cap and dome
    assert _geom_counts(chunks, f"{root}/scene/moving") == {
        "Capsules3D": 3, "Cylinders3D": 1, "Ellipsoids3D": 2,
    }  # fmt: skip
    assert 2 <= rows[f"/{root}/scene/moving"] <= len(episode.times)


def test_moving_geoms_are_within_the_pose_tolerance_at_every_step(recording):
    _, episodes, chunks = recording
    episode = episodes[1]
    when, centers = column(chunks, f"{episode.path}/scene/moving", "Cylinders3D:centers")
    shown = held(episode_ns(episode), when, np.array(centers))[:, 0]  # the "joint" cylinder
    body = episode.body_names.index("ur5e/shoulder_link")
    # the cylinder is at its body's origin: its centre is the body's position
    error = np.abs(shown - episode.body_pos[:, body]).max()
    assert error <= POSE_TOLERANCE + 1e-6
    assert len(when) < len(episode.times)  # steps that moved less were left out


def test_tip_and_target_are_instances_of_tip(recording):
    _, episodes, chunks = recording
    episode = episodes[0]
    assert static_values(chunks, f"{episode.path}/tip", "Points3D:labels") == ["tip", "target"]
    when, positions = column(chunks, f"{episode.path}/tip", "Points3D:positions")
    shown = held(episode_ns(episode), when, np.array(positions))
    assert np.abs(shown[:, 0] - episode.tip).max() <= POSE_TOLERANCE + 1e-6
    assert np.abs(shown[:, 1] - episode.target).max() <= POSE_TOLERANCE + 1e-6


def test_signals_plot_within_their_tolerance(recording):
    _, episodes, chunks = recording
    for episode in episodes:
        for name in ("button_travel_m", "tip_error_m", "contact_force_n"):
            expected = np.asarray(episode.signals[name]).reshape(len(episode.times), -1)
            when, values = column(chunks, f"{episode.path}/signals/{name}", "Scalars:scalars")
            values = np.array(values)
            drawn = np.column_stack(
                [np.interp(episode_ns(episode), when, values[:, k]) for k in range(values.shape[1])]
            )
            tolerance = SIGNAL_TOLERANCE * np.ptp(expected)
            # float32 rounding on top of the tolerance
            assert np.abs(drawn - expected).max() <= tolerance + 1e-6 * np.abs(expected).max()
            if name == "button_travel_m":  # zero, a press, zero: a few points suffice
                assert len(when) < len(episode.times) / 2
    names = static_values(chunks, f"{PATHS[0]}/signals/button_travel_m", "SeriesLines:names")
    assert names == ["cap_0", "cap_1"]
    assert static_values(chunks, f"{PATHS[0]}/joints", "SeriesLines:names") == list(JOINT_NAMES)


def test_joints_are_one_entity_with_a_series_per_joint(recording):
    _, episodes, chunks = recording
    episode = episodes[0]
    when, values = column(chunks, f"{episode.path}/joints", "Scalars:scalars")
    values = np.array(values)
    assert values.shape[1] == len(JOINT_NAMES)
    drawn = np.column_stack([np.interp(episode_ns(episode), when, values[:, k]) for k in range(6)])
    assert np.abs(drawn - episode.joints).max() <= SIGNAL_TOLERANCE * 2 + 1e-6


def test_capsule_is_converted_to_rerun_end_point_convention(recording):
    _, episodes, chunks = recording
    entity = f"{episodes[0].path}/scene/static"
    (start,) = static_values(chunks, entity, "Capsules3D:translations")
    (length,) = static_values(chunks, entity, "Capsules3D:lengths")
    # "upright": a capsule centred at (0.2, 0, 0.1) in the table's frame (the table sits at
    # x = 0.3), half-length 0.1 along z tilted 45 deg about x: the axis is
    # (0, -sin 45, cos 45), Rerun's capsule starts at centre - 0.1 * axis
    axis = np.array([0.0, -np.sqrt(0.5), np.sqrt(0.5)])
    table = STATIC_BODIES.index("table")
    np.testing.assert_allclose(start, np.array([0.1 * table + 0.2, 0, 0.1]) - 0.1 * axis, atol=1e-6)
    assert length == pytest.approx(0.2)


def test_paths_are_simplified_within_their_tolerance(recording):
    _, episodes, chunks = recording
    episode = episodes[0]
    (strip,) = static_values(chunks, f"{episode.path}/tip_trace", "LineStrips3D:strips")
    strip = np.array(strip)
    assert 2 <= len(strip) < len(episode.tip)
    np.testing.assert_allclose(strip[0], episode.tip[0], atol=1e-6)
    np.testing.assert_allclose(strip[-1], episode.tip[-1], atol=1e-6)
    # every point of the trace is within the tolerance of the drawn polyline
    distances = [
        min(_segment_distance(point, a, b) for a, b in zip(strip[:-1], strip[1:], strict=True))
        for point in episode.tip
    ]
    assert max(distances) <= np.sqrt(3) * PATH_TOLERANCE + 1e-6


def _segment_distance(point, a, b):
    ab = b - a
    t = np.clip(np.dot(point - a, ab) / max(np.dot(ab, ab), 1e-18), 0, 1)
    return np.linalg.norm(point - (a + t * ab))


def test_events_and_markers(recording):
    _, episodes, chunks = recording
    rows = temporal_rows(chunks)
    for episode in episodes:
        assert rows[f"/{episode.path}/events"] == len(episode.events)
        times, texts = column(chunks, f"{episode.path}/events", "TextLog:text")
        assert [text for (text,) in texts] == [
            f"{kind}: {text}" for _, kind, text in episode.events
        ]
        np.testing.assert_array_equal(times, [round(t * 1e9) for t, _, _ in episode.events])
        _, labels = column(chunks, f"{episode.path}/events", "Points3D:labels")
        assert [label for (label,) in labels] == [kind for _, kind, _ in episode.events]
    _, markers = column(chunks, f"{episodes[0].path}/events", "Points3D:positions")
    np.testing.assert_allclose(markers[-1][0], episodes[0].tip[-1], atol=1e-6)


def _blueprint_values(path, component: str) -> list:
    reader = RrdReader(path)
    (entry,) = reader.blueprints()
    values = []
    for chunk in reader.store(store=entry).stream().to_chunks():
        batch = chunk.to_record_batch()
        if component in batch.schema.names:
            values += batch.column(component).flatten().to_pylist()
    return values


def test_blueprint_is_in_the_file(recording):
    path, episodes, _ = recording
    (entry,) = RrdReader(path).blueprints()
    assert entry.application_id == "mcelmap"
    origins = {
        origin.strip("/") for origin in _blueprint_values(path, "ViewBlueprint:space_origin")
    }
    for episode in episodes:
        assert {episode.path, f"{episode.path}/joints", f"{episode.path}/events"} <= origins
    names = set(_blueprint_values(path, "ViewBlueprint:display_name"))
    assert {"scene", "joint angles (rad)", "tip error (m)", "button travel (m)",
            "contact force (N)", "events"} <= names  # fmt: skip
    # the 3D scene opens on the episode's eye
    positions = _blueprint_values(path, "EyeControls3D:position")
    np.testing.assert_allclose(positions[0], episodes[0].eye[0], atol=1e-6)


def test_default_blueprint_builds_for_one_and_many():
    default_blueprint(PATHS[:1])
    default_blueprint(PATHS)
    with pytest.raises(ValueError, match="episode_paths"):
        default_blueprint([])


def test_blueprint_has_a_tab_for_the_first_episodes_only(tmp_path):
    paths = [f"press/placement_0/m/user_{i}/demo_0" for i in range(MAX_EPISODE_TABS + 3)]
    with RunRecorder(tmp_path / "many.rrd") as recorder:
        for path in paths:
            recorder.log_episode(make_episode(path, steps=20))
    origins = {o.strip("/") for o in _blueprint_values(tmp_path / "many.rrd",
                                                       "ViewBlueprint:space_origin")}  # fmt: skip
    assert set(paths[:MAX_EPISODE_TABS]) <= origins
    assert not set(paths[MAX_EPISODE_TABS:]) & origins
    # ... but the compare tab shows every episode's paths
    queries = " ".join(_blueprint_values(tmp_path / "many.rrd", "ViewContents:query"))
    assert all(f"{path}/reproduction" in queries for path in paths)


# --------------------------------------------------------------------------------------------
# Size


def press_sized_episode(path: str) -> EpisodeRecording:
    """A synthetic stand-in of a RAIL press episode at the default rate: 10.9 s at 30 Hz,
    nine moving bodies (the arm's seven and two caps), 17 geoms, six joints, the press
    signals; every moving body moves at every step (more than a real episode, whose arm
    holds still at the start and end)."""
    episode = make_episode(path, steps=327, extra_bodies=6)
    demo = (
        np.linspace(episode.tip[0], episode.tip[-1], 1000)
        + 0.01 * np.sin(np.linspace(0, 6, 1000))[:, None]
    )
    return dataclasses.replace(episode, demonstrations=(demo,))


def _file_size(path, episodes, **recorder_options) -> int:
    with RunRecorder(path, **recorder_options) as recorder:
        for episode in episodes:
            recorder.log_episode(episode)
    return path.stat().st_size


def test_a_press_episode_is_at_most_200_kb(tmp_path, record_property):
    """At the default rate and tolerances, each press-sized episode adds at most 200 kB to a
    recording, its tab of the blueprint included; its data alone is at most 150 kB."""
    episodes = [press_sized_episode(f"press/start/placement_0/m/user_1/demo_{i}") for i in range(3)]
    one = _file_size(tmp_path / "1.rrd", episodes[:1])
    three = _file_size(tmp_path / "3.rrd", episodes)
    data = _file_size(tmp_path / "data.rrd", episodes[:1], blueprint=rrb.Blueprint())
    per_episode = (three - one) / 2
    for name, value in (("one_episode_bytes", one), ("per_further_episode_bytes", per_episode),
                        ("data_bytes", data)):  # fmt: skip
        record_property(name, value)
    log.info("press-sized episode: %d B alone (%d B of data), %d B per further episode",
             one, data, per_episode)  # fmt: skip
    assert per_episode <= 200_000
    assert data <= 150_000


# --------------------------------------------------------------------------------------------
# Step selection


def test_hold_steps_keep_every_step_within_the_tolerance():
    rng = np.random.default_rng(3)
    values = np.cumsum(rng.normal(scale=1e-3, size=(500, 4)), axis=0)
    values[100:300] = values[100]  # still
    steps = hold_steps(values, 3e-3)
    shown = values[steps][np.searchsorted(steps, np.arange(500), side="right") - 1]
    assert np.abs(shown - values).max() <= 3e-3
    assert steps[0] == 0 and steps[-1] == 499
    assert not np.any((steps > 101) & (steps < 299))  # nothing logged while still
    np.testing.assert_array_equal(hold_steps(values[:2], 1.0), [0, 1])


def test_line_steps_keep_every_step_within_the_tolerance_of_the_line():
    rng = np.random.default_rng(4)
    times = np.sort(rng.uniform(0, 10, 800))
    values = np.column_stack([np.sin(times), np.where(times > 5, 1.0, 0.0)])
    values += rng.normal(scale=1e-4, size=values.shape)
    tolerance = np.array([1e-3, 1e-2])
    steps = line_steps(times, values, tolerance)
    drawn = np.column_stack([np.interp(times, times[steps], values[steps, k]) for k in range(2)])
    assert np.all(np.abs(drawn - values) <= tolerance + 1e-12)
    assert len(steps) < len(times) / 4
    # exact data is kept exactly: a straight line needs its two ends
    np.testing.assert_array_equal(line_steps(times, 2 * times, 0.0), [0, len(times) - 1])


def test_simplify_path_keeps_ends_and_corners():
    square = np.array([[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    np.testing.assert_allclose(simplify_path(square, 1e-6), square[[0, 2, 3, 4]])


# --------------------------------------------------------------------------------------------
# Bad input


def _replace(**changes):
    return dataclasses.replace(make_episode(PATHS[0], steps=20), **changes)


def _bad_geom():
    return (SceneGeom("table", "g", "mesh", np.ones(3), np.ones(4), np.zeros(3), IDENTITY),)


def _nan_tip():
    tip = make_episode(PATHS[0], steps=20).tip.copy()
    tip[7, 1] = np.nan
    return tip


BAD_EPISODES = {
    "body_pos": lambda: _replace(body_pos=np.zeros((20, 3, 3))),
    "body_quat": lambda: _replace(body_quat=np.zeros((20, 7, 4))),
    "times": lambda: _replace(times=np.r_[np.arange(10), np.arange(10)] / RATE_HZ),
    "tip": lambda: _replace(tip=_nan_tip()),
    "target": lambda: _replace(target=np.zeros((19, 3))),
    "joints": lambda: _replace(joints=np.zeros((20, 5))),
    "joint_names": lambda: _replace(joint_names=("a", "a", "b", "c", "d", "e")),
    "signals['button_travel_m']": lambda: _replace(signals={"button_travel_m": np.zeros(21)}),
    "signal_series['button_travel_m']": lambda: _replace(
        signal_series={"button_travel_m": ("only one",)}
    ),
    "signal_series: 'nope'": lambda: _replace(signal_series={"nope": ("a",)}),
    "geoms[0].kind": lambda: _replace(geoms=_bad_geom()),
    "geoms[0].body": lambda: _replace(
        geoms=(dataclasses.replace(_bad_geom()[0], kind="box", body="x"),)
    ),
    "demonstrations[1]": lambda: _replace(demonstrations=(np.zeros((5, 3)), np.zeros((5, 2)))),
    "reproduction": lambda: _replace(reproduction=np.zeros((1, 3))),
    "events[0]": lambda: _replace(events=((0.1, "press"),)),
    "path": lambda: _replace(path="press/config 0"),
    "eye": lambda: _replace(eye=np.zeros((2, 3))),
    "video": lambda: _replace(video="clip.mp4"),
}


@pytest.mark.parametrize("field", BAD_EPISODES)
def test_bad_input_raises_value_error_naming_the_field(tmp_path, field):
    with RunRecorder(tmp_path / "bad.rrd") as recorder:
        with pytest.raises(ValueError, match="^" + re.escape(field)):
            recorder.log_episode(BAD_EPISODES[field]())
        recorder.log_episode(make_episode(PATHS[0], steps=20))  # still usable after a refusal
    assert {c.entity_path for c in read_chunks(tmp_path / "bad.rrd")} >= {f"/{PATHS[0]}/tip"}


def test_overlapping_episode_paths_are_refused(tmp_path):
    with RunRecorder(tmp_path / "dup.rrd") as recorder:
        recorder.log_episode(make_episode(PATHS[0], steps=20))
        for clash in (PATHS[0], PATHS[0] + "/retry", "press/placement_0"):
            with pytest.raises(ValueError, match="^path"):
                recorder.log_episode(make_episode(clash, steps=20))


# --------------------------------------------------------------------------------------------
# File handling


def test_interrupted_run_leaves_only_the_part_file(tmp_path):
    path = tmp_path / "interrupted.rrd"
    with pytest.raises(KeyboardInterrupt), RunRecorder(path) as recorder:
        recorder.log_episode(make_episode(PATHS[0], steps=20))
        raise KeyboardInterrupt
    assert not path.exists()
    part = tmp_path / "interrupted.rrd.part"
    # finalised: readable, footer and all
    assert f"/{PATHS[0]}/tip" in temporal_rows(read_chunks(part))


def test_closed_recorder_refuses_episodes(tmp_path):
    recorder = RunRecorder(tmp_path / "closed.rrd")
    recorder.close()
    recorder.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        recorder.log_episode(make_episode(PATHS[0], steps=20))


def test_logging_cost_of_a_long_episode(tmp_path, record_property):
    """S = 5000 steps, 14 bodies: the step selection and the columnar logging take well under
    a few seconds."""
    episode = make_episode(PATHS[0], steps=5000, extra_bodies=7)
    assert len(episode.body_names) == 14
    with RunRecorder(tmp_path / "long.rrd") as recorder:
        started = time.perf_counter()
        recorder.log_episode(episode)
        logged = time.perf_counter() - started
    total = time.perf_counter() - started
    record_property("log_episode_s", logged)
    record_property("log_and_close_s", total)
    log.info("S=5000, B=14: log_episode %.3f s, with close %.3f s", logged, total)
    assert temporal_rows(read_chunks(tmp_path / "long.rrd"))[f"/{PATHS[0]}/tip"] >= 2
    assert total < 5.0


def test_a_signal_view_is_titled_by_its_name_and_unit():
    assert signal_title("button_travel_m") == "button travel (m)"
    assert signal_title("contact_force_n") == "contact force (N)"
    assert signal_title("tip_height_m") == "tip height (m)"
    assert signal_title("progress") == "progress"
