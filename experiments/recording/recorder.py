"""Rerun ``.rrd`` recordings of simulated robot episodes.

This module takes plain numpy data (no MuJoCo, dm_control, ``envs`` or ``mcelmap`` import) and
writes it to a Rerun recording file, with a default blueprint saved into the same file::

    with RunRecorder("reports/press.rrd") as recorder:
        recorder.log_episode(EpisodeRecording(path="press/placement_0/mc-elmap/user_1/demo_0", ...))

Entity layout, one subtree per episode under its ``path``. Per-step data is on two timelines:
``sim_time`` (a duration timeline, seconds of simulation time) and ``frame`` (a sequence
timeline, the index of the recorded step: 0, 1, ... ``S - 1``).

| entity | archetype | when |
|---|---|---|
| ``<path>`` (and ``/``) | ViewCoordinates, right-handed z-up like MuJoCo | static |
| ``<path>/scene/static`` | the geoms of the bodies that never move (1), world frame | static |
| ``<path>/scene/moving`` | the geoms of the moving bodies (1): sizes, colours, names | static |
| ``<path>/scene/moving`` | their world poses | per step (2) |
| ``<path>/demonstrations`` | LineStrips3D, one strip per demonstration (3) | static |
| ``<path>/reproduction`` | LineStrips3D, the planned path (3) | static |
| ``<path>/tip_trace`` | LineStrips3D, the whole executed tool-tip path (3) | static |
| ``<path>/tip`` | Points3D: actual tool tip ("tip"), commanded one ("target") | per step (2) |
| ``<path>/joints`` | Scalars, one series per joint (named), rad | per step (4) |
| ``<path>/signals/<signal>`` | Scalars in the signal's unit, one series per column | per step (4) |
| ``<path>/events`` | TextLog ``"<kind>: <text>"``, Points3D marker at the tool tip | each event |
| ``<path>/video`` | AssetVideo (MP4) and VideoFrameReference | static; each frame |

(1) One instance per geom, in the order of ``EpisodeRecording.geoms``, of Boxes3D (boxes and
planes), Ellipsoids3D (spheres, ellipsoids), Cylinders3D, Capsules3D (geom names are not
recorded: a label column costs 9 kB an episode). A body is static when
its pose never leaves :data:`STATIC_TOLERANCE` of its first (the world, the table, the robot's
base, a prop that is not touched); a geom attached to the MuJoCo world body (``"world"``)
that is not in ``body_names`` is static, in the world frame. (2) At the steps where something
has moved more than :data:`POSE_TOLERANCE` (3 mm) since it was last logged
(:func:`hold_steps`): the viewer holds the last pose, so what it shows is always within
that of the truth. (3) Simplified to within :data:`PATH_TOLERANCE` (0.5 mm) of every point
(:func:`simplify_path`). (4) At the steps that keep the plot's straight lines within
:data:`SIGNAL_TOLERANCE` (0.1 %) of the series' range of every step's value
(:func:`line_steps`).

Joint and signal names must stay distinct as entity-path parts (:func:`entity_part`:
``"a/b"`` becomes ``"a.b"``, leading and trailing ``/`` are dropped).

Why this layout, measured on RAIL episodes (see the ``--record`` notes in the README): Rerun
stores a 16-byte row id per row and its footer (the manifest ``RrdReader.store()`` needs) a
few hundred bytes per chunk and column, so a recording's size is in rows and in
(entity, component) pairs more than in values. One entity per body and per geom, a transform
per body per step and a scalar entity per joint made a press episode 540 kB; this one is
about 120 kB of data (plus about 50 kB for its tab of the blueprint). Positions and
quaternions are float32, as Rerun stores them; scalars are float64 in Rerun, rounded to
float32 here (far below any tolerance above).

Reading a file back (rerun-sdk 0.41; ``rerun.dataframe`` no longer exists)::

    from rerun.chunk import RrdReader

    reader = RrdReader("reports/press.rrd")
    reader.recordings(), reader.blueprints()         # StoreEntry lists
    chunks = reader.store().stream().to_chunks()     # first recording store
    chunk.entity_path, chunk.num_rows, chunk.is_static, chunk.timeline_names
    batch = chunk.to_record_batch()                  # pyarrow; columns "sim_time", "frame",
    batch.column("Scalars:scalars").flatten()        # "Scalars:scalars", "Points3D:positions", ...

File writing: the stream is saved to ``<path>.part`` and renamed to ``<path>`` by
:meth:`RunRecorder.close`, after Rerun's file writer has finished (dropping Rerun's ``FileSink``
joins its writer thread, which writes the footer) and the file has been fsynced. An exception in a
``with RunRecorder(...)`` block finalises ``<path>.part`` (a valid, readable recording of what was
logged) and leaves it under that name; a killed process leaves a truncated ``<path>.part``. Either
way nothing half-written appears under ``<path>``.
"""

from __future__ import annotations

import logging
import os
import re
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Self

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.error_utils import catch_and_log_exceptions

from envs.geometry import GEOM_KINDS

log = logging.getLogger(__name__)

TIMELINE = "sim_time"
"""Name of the duration timeline every per-step entity is logged on (s of simulation time)."""

FRAME_TIMELINE = "frame"
"""Name of the sequence timeline beside :data:`TIMELINE`: the index of the recorded step."""

STATIC_TOLERANCE = 1e-6
"""A body whose position (m) and orientation (per unit-quaternion component) never leave this
distance of their first value is static: its geoms are logged once."""

POSE_TOLERANCE = 3e-3
"""The moving geoms, the tip and the target are logged again once one of them has moved more
than this from its last logged pose: 3 mm, and 3e-3 per component of a unit quaternion (about
0.3 degrees); two pixels of a 3D view of the whole scene 1000 pixels wide. What the viewer
shows between two logged steps (it holds the last) is within it of the truth."""

PATH_TOLERANCE = 5e-4
"""m: the demonstrations, the reproduction and the tip trace are drawn with the points that
keep each within this of every one of its points (the lines are 1 to 2.5 mm thick)."""

SIGNAL_TOLERANCE = 1e-3
"""The joint angles and each signal are logged at the steps that keep the plot's lines within
this fraction of the series' range over the episode (the largest of its columns') of the value
at every step (:func:`line_steps`): a third of a pixel in a plot 300 pixels high."""

WORLD_BODY = "world"
"""MuJoCo's world body: geoms attached to it may be given without a pose in ``body_names``."""


PART_SUFFIX = ".part"

INFINITE_PLANE_HALF_EXTENT_M = 2.0
"""Half-extent drawn for a MuJoCo plane of size 0 (infinite in MuJoCo, not drawable)."""

MAX_EPISODE_TABS = 8
"""The default blueprint has a tab for each of the first this many episodes (a tab costs
about 50 kB of the file); the "compare" tab lists every episode."""

SIGNAL_UNITS = {"m": "m", "n": "N", "rad": "rad", "s": "s"}
"""A signal's name ends in its unit (``_m``, ``_n`` ...): the unit shown in its view's title."""

DEFAULT_SIGNALS = ("tip_error_m", "contact_force_n")
"""The signals every episode has (the skill's own signals come with its recording)."""


def signal_title(name: str) -> str:
    """A signal's view title from its name: ``"button_travel_m"`` -> ``"button travel (m)"``."""
    stem, _, unit = name.rpartition("_")
    if unit not in SIGNAL_UNITS:
        return name.replace("_", " ")
    return f"{stem.replace('_', ' ')} ({SIGNAL_UNITS[unit]})"

TIP_LABELS = ("tip", "target")
"""The instances of the ``tip`` entity: the actual tool tip, the commanded one."""

_SAFE_PART = re.compile(r"[A-Za-z0-9_.\-]+")
_UNSAFE_CHAR = re.compile(r"[^A-Za-z0-9_.\-]")

# Colours (RGBA, 0-255) of the overlays; geoms keep their MuJoCo rgba.
_DEMO_COLORS = np.array(
    [[31, 119, 180, 200], [44, 160, 44, 200], [148, 103, 189, 200], [140, 86, 75, 200]],
    dtype=np.uint8,
)
_REPRODUCTION_COLOR = (214, 39, 40, 255)
_TIP_COLOR = (23, 190, 207, 255)
_TARGET_COLOR = (255, 127, 14, 255)
_EVENT_COLOR = (227, 119, 194, 255)
_DEMO_RADIUS_M = 0.0015
_REPRODUCTION_RADIUS_M = 0.0025
_TRACE_RADIUS_M = 0.001
_POINT_RADIUS_M = 0.006
_EVENT_RADIUS_M = 0.01


@dataclass(frozen=True)
class SceneGeom:
    """One primitive geom of the scene, attached to a body.

    Attributes:
        body: name of the body the geom is attached to, e.g. ``"ur5e/shoulder_link"``,
            ``"table"`` or ``"button/cap"``; must be in ``EpisodeRecording.body_names`` unless
            it is ``"world"``.
        name: geom name (may be empty; not recorded: geoms are instances of ``scene/static``
            or ``scene/moving``, in the order given).
        kind: ``"box" | "capsule" | "cylinder" | "sphere" | "ellipsoid" | "plane"``.
        size: (3,) m, MuJoCo's geom size convention: half-sizes for a box and an ellipsoid;
            radius and half-length for a capsule or cylinder (along its local z axis); radius
            for a sphere; half-extents x, y for a plane (0 meaning infinite).
        rgba: (4,) colour in [0, 1].
        pos: (3,) m, geom position in its body frame.
        quat: (4,) geom orientation in its body frame, (x, y, z, w) (MuJoCo stores w first:
            convert).
    """

    body: str
    name: str
    kind: str
    size: np.ndarray
    rgba: np.ndarray
    pos: np.ndarray
    quat: np.ndarray


@dataclass(frozen=True)
class VideoFile:
    """An MP4 of the episode, to be embedded in the recording (:class:`rr.AssetVideo`).

    Attributes:
        path: the MP4 file (read when the episode is logged).
        frame_times: (F,) s, the simulation time each frame shows, strictly increasing; F is
            the number of frames in the file.
    """

    path: Path | str
    frame_times: np.ndarray


@dataclass(frozen=True)
class EpisodeRecording:
    """Everything recorded of one simulated episode, as plain arrays.

    S is the number of recorded steps, B the number of bodies, J the number of joints.

    Attributes:
        path: entity subtree of this episode, e.g. ``"press/placement_0/mc-elmap/user_1/demo_0"``;
            parts of letters, digits, ``_``, ``-`` and ``.``, separated by ``/``.
        times: (S,) s, simulation time of each recorded step, strictly increasing (at ns
            resolution, the timeline's). Step i is frame i on the ``frame`` timeline.
        geoms: the scene's primitive geoms.
        body_names: (B,) names of the bodies whose poses are recorded.
        body_pos: (S, B, 3) m, world positions of the bodies.
        body_quat: (S, B, 4) world orientations (x, y, z, w); normalised when logged.
        demonstrations: each (T_i, 3) m, T_i >= 2.
        reproduction: (M, 3) m, M >= 2, the planned path.
        target: (S, 3) m, commanded tool-tip position.
        tip: (S, 3) m, actual tool-tip position.
        joint_names: (J,) joint names (6 for the UR5e).
        joints: (S, J) rad, joint angles.
        signals: name -> (S,) or (S, K) time series, e.g. ``"tip_error_m"``,
            ``"button_travel_m"`` (one column per button), ``"contact_force_n"``; the name's
            suffix should give the unit.
        events: (time s, kind, text) each, e.g. ``(1.23, "press_onset", "travel 4.1 mm")``;
            the text should give the unit of any number in it.
        signal_series: name -> (K,) names of the columns of a 2-D signal (default: their
            indices), e.g. ``{"button_travel_m": ("cap_0", "cap_1")}``.
        eye: optional (2, 3) m, the 3D view's initial camera position and the point it
            looks at (world frame, z up); default: Rerun's own framing.
        video: optional MP4 of the episode, embedded in the recording.
    """

    path: str
    times: np.ndarray
    geoms: tuple[SceneGeom, ...]
    body_names: tuple[str, ...]
    body_pos: np.ndarray
    body_quat: np.ndarray
    demonstrations: tuple[np.ndarray, ...]
    reproduction: np.ndarray
    target: np.ndarray
    tip: np.ndarray
    joint_names: tuple[str, ...]
    joints: np.ndarray
    signals: Mapping[str, np.ndarray]
    events: tuple[tuple[float, str, str], ...]
    signal_series: Mapping[str, Sequence[str]] = field(default_factory=dict)
    eye: np.ndarray | None = None
    video: VideoFile | None = None


# --------------------------------------------------------------------------------------------
# Names and paths


def entity_part(name: str) -> str:
    """A name made into one entity-path part: ``/`` becomes ``.``, other unsafe characters ``_``.

    Leading and trailing ``/`` are dropped first (dm_control names an attached model's frame
    ``"ur5e/"``: its part is ``"ur5e"``). Raises ValueError for an empty name.
    """
    if not name or not name.strip("/"):
        raise ValueError(f"empty name {name!r}")
    part = _UNSAFE_CHAR.sub("_", name.strip("/").replace("/", "."))
    # "." and ".." would read as path navigation to a human, even if Rerun accepts them.
    return f"_{part}" if set(part) == {"."} else part


def episode_entity_path(path: str) -> str:
    """The episode's entity path without leading or trailing ``/``, checked part by part."""
    if not isinstance(path, str):
        raise ValueError(f"path: expected a str, got {type(path).__name__}")
    stripped = path.strip("/")
    parts = stripped.split("/")
    bad = [part for part in parts if not _SAFE_PART.fullmatch(part)]
    if not stripped or bad:
        raise ValueError(
            f"path: {path!r} must be '/'-separated parts of letters, digits, '_', '-', '.'"
            + (f" (bad parts: {bad})" if stripped else "")
        )
    return stripped


def _unique_parts(names: Sequence[str], field: str) -> list[str]:
    """Entity parts of ``names``, which must be non-empty strings unique after sanitising."""
    parts: list[str] = []
    seen: dict[str, str] = {}
    for index, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise ValueError(f"{field}[{index}]: expected a non-empty str, got {name!r}")
        part = entity_part(name)
        if part in seen:
            raise ValueError(
                f"{field}[{index}]: {name!r} collides with {seen[part]!r} as entity part {part!r}"
            )
        seen[part] = name
        parts.append(part)
    return parts


# --------------------------------------------------------------------------------------------
# Validation


def _format_shape(shape: Sequence[int | None]) -> str:
    return "(" + ", ".join("?" if n is None else str(n) for n in shape) + ")"


def _float_array(value: object, field: str, shape: Sequence[int | None]) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape`` (None: any length); else ValueError."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{field}: not a numeric array ({err})") from err
    fits = array.ndim == len(shape) and all(
        want is None or want == got for want, got in zip(shape, array.shape, strict=False)
    )
    if not fits:
        raise ValueError(f"{field}: expected shape {_format_shape(shape)}, got {array.shape}")
    bad = np.argwhere(~np.isfinite(array))
    if len(bad):
        raise ValueError(f"{field}: not finite at index {tuple(int(i) for i in bad[0])}")
    return array


def _unit_quaternions(quat: np.ndarray, field: str) -> np.ndarray:
    """``quat`` (..., 4) divided by its norm; ValueError naming ``field`` for a zero quaternion."""
    norm = np.linalg.norm(quat, axis=-1, keepdims=True)
    bad = np.argwhere(norm[..., 0] < 1e-9)
    if len(bad):
        raise ValueError(f"{field}: zero quaternion at index {tuple(int(i) for i in bad[0])}")
    return quat / norm


def _strictly_increasing_ns(seconds: np.ndarray, field: str) -> np.ndarray:
    """(N,) s -> (N,) int64 ns, rounded; checked strictly increasing at ns resolution.

    Rounding here, not in ``rr.TimeColumn``: it truncates ``seconds * 1e9``, which turns
    1.025 s into 1024999999 ns.
    """
    nanos = np.round(seconds * 1e9).astype(np.int64)
    steps = np.flatnonzero(np.diff(nanos) <= 0)
    if len(steps):
        i = int(steps[0]) + 1
        raise ValueError(
            f"{field}: not strictly increasing at index {i} "
            f"({seconds[i - 1]!r} s then {seconds[i]!r} s, at ns resolution)"
        )
    return nanos


def _time_ns(times: object) -> np.ndarray:
    """(S,) s -> (S,) int64 ns; checked finite, non-empty and strictly increasing."""
    seconds = _float_array(times, "times", (None,))
    if len(seconds) == 0:
        raise ValueError("times: no steps")
    return _strictly_increasing_ns(seconds, "times")


@dataclass(frozen=True)
class _Geom:
    """A validated geom: its body's entity part, rerun-ready size, colour and pose in its body
    frame."""

    body_part: str
    kind: str
    size: np.ndarray  # (3,) m
    rgba: np.ndarray  # (4,) uint8
    pos: np.ndarray  # (3,) m
    quat: np.ndarray  # (4,) unit, x, y, z, w


@dataclass(frozen=True)
class _Signal:
    """A validated signal: (S, K) values and the K series names (None: one unnamed series)."""

    values: np.ndarray
    names: tuple[str, ...] | None


@dataclass(frozen=True)
class _Video:
    path: Path
    frame_ns: np.ndarray  # (F,) int64


@dataclass(frozen=True)
class _Episode:
    """A validated episode, arrays converted to what is logged."""

    path: str
    time_ns: np.ndarray  # (S,) int64
    geoms: tuple[_Geom, ...]
    body_parts: tuple[str, ...]  # (B,)
    body_pos: np.ndarray  # (S, B, 3) m
    body_quat: np.ndarray  # (S, B, 4) unit
    demonstrations: tuple[np.ndarray, ...]  # (T_i, 3) m
    reproduction: np.ndarray  # (M, 3) m
    target: np.ndarray  # (S, 3) m
    tip: np.ndarray  # (S, 3) m
    joint_names: tuple[str, ...]  # (J,)
    joints: np.ndarray  # (S, J) rad
    signals: dict[str, _Signal]  # entity part -> signal
    event_ns: np.ndarray  # (E,) int64
    event_kinds: tuple[str, ...]  # (E,)
    event_texts: tuple[str, ...]  # (E,)
    eye: np.ndarray | None  # (2, 3) m
    video: _Video | None


def _check_geoms(geoms: Sequence[SceneGeom], body_names: Sequence[str]) -> tuple[_Geom, ...]:
    known = set(body_names) | {WORLD_BODY}
    checked: list[_Geom] = []
    for index, geom in enumerate(geoms):
        field = f"geoms[{index}]"
        if not isinstance(geom, SceneGeom):
            raise ValueError(f"{field}: expected a SceneGeom, got {type(geom).__name__}")
        for attribute in ("body", "name", "kind"):
            if not isinstance(getattr(geom, attribute), str):
                raise ValueError(f"{field}.{attribute}: expected a str")
        if geom.kind not in GEOM_KINDS:
            raise ValueError(f"{field}.kind: {geom.kind!r} is not one of {GEOM_KINDS}")
        if geom.body not in known:
            raise ValueError(f"{field}.body: {geom.body!r} is not in body_names")
        size = _float_array(geom.size, f"{field}.size", (3,))
        if np.any(size < 0):
            raise ValueError(f"{field}.size: negative entry in {size.tolist()}")
        rgba = _float_array(geom.rgba, f"{field}.rgba", (4,))
        if np.any((rgba < 0) | (rgba > 1)):
            raise ValueError(f"{field}.rgba: {rgba.tolist()} not in [0, 1]")
        pos = _float_array(geom.pos, f"{field}.pos", (3,))
        quat = _unit_quaternions(_float_array(geom.quat, f"{field}.quat", (4,)), f"{field}.quat")
        color = np.round(rgba * 255).astype(np.uint8)
        checked.append(_Geom(entity_part(geom.body), geom.kind, size, color, pos, quat))
    return tuple(checked)


def _check_events(events: Sequence[tuple[float, str, str]]) -> tuple[np.ndarray, list, list]:
    nanos: list[int] = []
    kinds: list[str] = []
    texts: list[str] = []
    for index, event in enumerate(events):
        field = f"events[{index}]"
        if not isinstance(event, tuple | list) or len(event) != 3:
            raise ValueError(f"{field}: expected (time s, kind, text), got {event!r}")
        when, kind, text = event
        seconds = _float_array(when, f"{field}[0] (time)", ())
        if not isinstance(kind, str) or not kind:
            raise ValueError(f"{field}[1] (kind): expected a non-empty str, got {kind!r}")
        if not isinstance(text, str):
            raise ValueError(f"{field}[2] (text): expected a str, got {text!r}")
        nanos.append(int(np.round(float(seconds) * 1e9)))
        kinds.append(kind)
        texts.append(text)
    return np.asarray(nanos, dtype=np.int64), kinds, texts


def _check_signals(signals: object, series: object, steps: int) -> dict[str, _Signal]:
    if not isinstance(signals, Mapping):
        raise ValueError(f"signals: expected a mapping, got {type(signals).__name__}")
    if not isinstance(series, Mapping):
        raise ValueError(f"signal_series: expected a mapping, got {type(series).__name__}")
    unknown = sorted(set(series) - set(signals))
    if unknown:
        raise ValueError(f"signal_series: {unknown[0]!r} is not a signal")
    names = list(signals)
    checked: dict[str, _Signal] = {}
    for name, part in zip(names, _unique_parts(names, "signals"), strict=True):
        field = f"signals[{name!r}]"
        raw = np.asarray(signals[name])
        shape = (steps,) if raw.ndim < 2 else (steps, None)
        values = _float_array(raw, field, shape).reshape(steps, -1)
        labels = series.get(name)
        if labels is not None:
            labels = tuple(labels)
            if len(labels) != values.shape[1] or not all(
                isinstance(label, str) and label for label in labels
            ):
                raise ValueError(
                    f"signal_series[{name!r}]: expected {values.shape[1]} non-empty names, "
                    f"got {labels!r}"
                )
        checked[part] = _Signal(values, labels)
    return checked


def _check_video(video: object) -> _Video | None:
    if video is None:
        return None
    if not isinstance(video, VideoFile):
        raise ValueError(f"video: expected a VideoFile, got {type(video).__name__}")
    path = Path(video.path)
    if not path.is_file():
        raise ValueError(f"video.path: {path} is not a file")
    seconds = _float_array(video.frame_times, "video.frame_times", (None,))
    if len(seconds) == 0:
        raise ValueError("video.frame_times: no frames")
    return _Video(path, _strictly_increasing_ns(seconds, "video.frame_times"))


def check_episode(episode: EpisodeRecording) -> _Episode:
    """Validate ``episode``; ValueError whose message starts with the field at fault.

    Checks shapes against S = len(times), B = len(body_names) and J = len(joint_names),
    finiteness, strictly increasing times, non-zero quaternions, known geom bodies and kinds,
    and names that stay distinct as entity-path parts.
    """
    if not isinstance(episode, EpisodeRecording):
        raise ValueError(f"episode: expected an EpisodeRecording, got {type(episode).__name__}")
    path = episode_entity_path(episode.path)
    time_ns = _time_ns(episode.times)
    steps = len(time_ns)
    body_names = tuple(episode.body_names)
    body_parts = _unique_parts(body_names, "body_names")
    bodies = len(body_parts)
    body_pos = _float_array(episode.body_pos, "body_pos", (steps, bodies, 3))
    body_quat = _float_array(episode.body_quat, "body_quat", (steps, bodies, 4))
    demonstrations = tuple(
        _float_array(demo, f"demonstrations[{i}]", (None, 3))
        for i, demo in enumerate(episode.demonstrations)
    )
    for i, demo in enumerate(demonstrations):
        if len(demo) < 2:
            raise ValueError(f"demonstrations[{i}]: {len(demo)} points, a line needs 2")
    reproduction = _float_array(episode.reproduction, "reproduction", (None, 3))
    if len(reproduction) < 2:
        raise ValueError(f"reproduction: {len(reproduction)} points, a line needs 2")
    joint_names = tuple(episode.joint_names)
    _unique_parts(joint_names, "joint_names")
    event_ns, event_kinds, event_texts = _check_events(tuple(episode.events))
    eye = None if episode.eye is None else _float_array(episode.eye, "eye", (2, 3))
    if eye is not None and np.linalg.norm(eye[0] - eye[1]) < 1e-6:
        raise ValueError("eye: the camera position is the point it looks at")
    return _Episode(
        path=path,
        time_ns=time_ns,
        geoms=_check_geoms(tuple(episode.geoms), body_names),
        body_parts=tuple(body_parts),
        body_pos=body_pos,
        body_quat=_unit_quaternions(body_quat, "body_quat"),
        demonstrations=demonstrations,
        reproduction=reproduction,
        target=_float_array(episode.target, "target", (steps, 3)),
        tip=_float_array(episode.tip, "tip", (steps, 3)),
        joint_names=joint_names,
        joints=_float_array(episode.joints, "joints", (steps, len(joint_names))),
        signals=_check_signals(episode.signals, episode.signal_series, steps),
        event_ns=event_ns,
        event_kinds=tuple(event_kinds),
        event_texts=tuple(event_texts),
        eye=eye,
        video=_check_video(episode.video),
    )


# --------------------------------------------------------------------------------------------
# Logging


def hold_steps(values: np.ndarray, tolerance: float) -> np.ndarray:
    """The steps of ``values`` (S, ...) to log for a reader that holds each logged value until
    the next (Rerun's latest-at: transforms, points), so that what it shows at every step is
    within ``tolerance`` (in every component) of the value there.

    Step 0 and the last step are kept, and every step whose value is more than ``tolerance``
    from the last kept one.
    """
    flat = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    steps = len(flat)
    if steps <= 2:
        return np.arange(steps)
    keep = [0]
    start = 1
    while start < steps:
        far = _first_far(flat, flat[keep[-1]], start, tolerance)
        if far is None:
            break
        keep.append(far)
        start = far + 1
    if keep[-1] != steps - 1:
        keep.append(steps - 1)
    return np.asarray(keep)


def _first_far(flat: np.ndarray, ref: np.ndarray, start: int, tolerance: float) -> int | None:
    """The first row of ``flat`` from ``start`` on more than ``tolerance`` from ``ref``."""
    window = 32
    while start < len(flat):
        stop = min(start + window, len(flat))
        far = np.flatnonzero(np.any(np.abs(flat[start:stop] - ref) > tolerance, axis=1))
        if len(far):
            return start + int(far[0])
        start, window = stop, 2 * window
    return None


def signal_tolerance(values: np.ndarray) -> float:
    """:data:`SIGNAL_TOLERANCE` times the range of ``values`` (S, K) over all its columns."""
    return SIGNAL_TOLERANCE * float(np.max(values) - np.min(values)) if values.size else 0.0


def line_steps(times: np.ndarray, values: np.ndarray, tolerance: np.ndarray | float) -> np.ndarray:
    """The steps of ``values`` (S, K) at ``times`` (S,) to log for a reader that draws straight
    lines between the logged points (a plot), so that every step's value is within
    ``tolerance`` ((K,) or a scalar) of the line drawn through it.

    Greedy: from each kept step, the next kept one is the last step such that the line to it
    passes within ``tolerance`` of every step in between (the line's slope stays inside the
    corridor the steps in between allow, as in swinging-door compression); the first and last
    steps are kept.
    """
    flat = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    times = np.asarray(times, dtype=np.float64)
    steps = len(flat)
    if steps <= 2:
        return np.arange(steps)
    tolerance = np.broadcast_to(np.asarray(tolerance, dtype=np.float64), flat.shape[1:])
    keep = [0]
    anchor = 0
    lower = np.full(flat.shape[1], -np.inf)
    upper = np.full(flat.shape[1], np.inf)
    for end in range(anchor + 1, steps):
        span = times[end] - times[anchor]
        slope = (flat[end] - flat[anchor]) / span
        if np.any(slope < lower) or np.any(slope > upper):
            # The line to ``end`` misses a step in between: the last end that worked is kept,
            # and the corridor restarts from it with the steps after it.
            anchor = end - 1
            keep.append(anchor)
            span = times[end] - times[anchor]
            lower = np.full(flat.shape[1], -np.inf)
            upper = np.full(flat.shape[1], np.inf)
        # ``end`` is now a step in between for the lines to later steps.
        lower = np.maximum(lower, (flat[end] - tolerance - flat[anchor]) / span)
        upper = np.minimum(upper, (flat[end] + tolerance - flat[anchor]) / span)
    if keep[-1] != steps - 1:
        keep.append(steps - 1)
    return np.asarray(keep)


def _clock(episode: _Episode, steps: np.ndarray) -> list[rr.TimeColumn]:
    """The ``sim_time`` and ``frame`` columns of the recorded steps ``steps``."""
    return [
        rr.TimeColumn(TIMELINE, duration=episode.time_ns[steps].astype("timedelta64[ns]")),
        rr.TimeColumn(FRAME_TIMELINE, sequence=steps),
    ]


def _rotate(quat: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """``vector`` (..., 3) rotated by the unit quaternions ``quat`` (..., 4), (x, y, z, w)."""
    axis, w = quat[..., :3], quat[..., 3:]
    twice_cross = 2.0 * np.cross(axis, vector)
    return vector + w * twice_cross + np.cross(axis, twice_cross)


def _compose(quat_a: np.ndarray, quat_b: np.ndarray) -> np.ndarray:
    """The rotation ``quat_b`` then ``quat_a`` (Hamilton product a * b), (..., 4) x, y, z, w."""
    ax, ay, az, aw = np.moveaxis(quat_a, -1, 0)
    bx, by, bz, bw = np.moveaxis(quat_b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


#: Rerun primitive of each MuJoCo geom kind (a sphere is an ellipsoid, a plane a flat box).
PRIMITIVES = {
    "box": "box",
    "plane": "box",
    "sphere": "ellipsoid",
    "ellipsoid": "ellipsoid",
    "cylinder": "cylinder",
    "capsule": "capsule",
}
_ARCHETYPES = {
    "box": rr.Boxes3D,
    "ellipsoid": rr.Ellipsoids3D,
    "cylinder": rr.Cylinders3D,
    "capsule": rr.Capsules3D,
}
#: The component holding each primitive's position (Rerun's capsule starts at its
#: translation and ends at ``translation + length * z``; the others are centred).
_POSITION_FIELD = {"box": "centers", "ellipsoid": "centers", "cylinder": "centers",
                   "capsule": "translations"}  # fmt: skip


def _group(geoms: Sequence[_Geom]) -> dict[str, list[_Geom]]:
    groups: dict[str, list[_Geom]] = {}
    for geom in geoms:
        groups.setdefault(PRIMITIVES[geom.kind], []).append(geom)
    return groups


def _half_sizes(geom: _Geom) -> np.ndarray:
    match geom.kind:
        case "plane":
            half_x, half_y = (h if h > 0 else INFINITE_PLANE_HALF_EXTENT_M for h in geom.size[:2])
            return np.array([half_x, half_y, 0.0])
        case "sphere":
            return np.full(3, geom.size[0])
    return geom.size


def _shape_fields(primitive: str, geoms: Sequence[_Geom]) -> dict[str, object]:
    """The static fields of a primitive's instances: sizes and colours, solid."""
    fields: dict[str, object] = {
        "colors": np.array([g.rgba for g in geoms]),
        "fill_mode": rr.components.FillMode.Solid,
    }
    if primitive in ("box", "ellipsoid"):
        fields["half_sizes"] = np.array([_half_sizes(g) for g in geoms])
    else:
        fields["radii"] = [float(g.size[0]) for g in geoms]
        fields["lengths"] = [2.0 * float(g.size[1]) for g in geoms]
    return fields


def _local_positions(primitive: str, geoms: Sequence[_Geom]) -> np.ndarray:
    """(n, 3) m, where each primitive is placed in its body frame (a capsule's start)."""
    pos = np.array([g.pos for g in geoms])
    if primitive == "capsule":
        half = np.array([[0.0, 0.0, g.size[1]] for g in geoms])
        pos = pos - _rotate(np.array([g.quat for g in geoms]), half)
    return pos


def _moves(pos: np.ndarray, quat: np.ndarray) -> bool:
    """Whether a body's poses (S, 3), (S, 4) ever leave :data:`STATIC_TOLERANCE` of the first."""
    return bool(
        np.any(np.abs(pos - pos[0]) > STATIC_TOLERANCE)
        or np.any(np.abs(quat - quat[0]) > STATIC_TOLERANCE)
    )


def _world_poses(
    episode: _Episode, primitive: str, geoms: Sequence[_Geom], steps: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """World positions (T, n, 3) and orientations (T, n, 4) of ``geoms`` at ``steps`` (None:
    geoms of the world body, one pose)."""
    local_pos, local_quat = _local_positions(primitive, geoms), np.array([g.quat for g in geoms])
    if steps is None:
        return local_pos[None], local_quat[None]
    bodies = [episode.body_parts.index(g.body_part) for g in geoms]
    body_pos = episode.body_pos[steps][:, bodies]
    body_quat = episode.body_quat[steps][:, bodies]
    position = body_pos + _rotate(body_quat, np.broadcast_to(local_pos, body_pos.shape))
    orientation = _compose(body_quat, np.broadcast_to(local_quat, body_quat.shape))
    return position, orientation / np.linalg.norm(orientation, axis=-1, keepdims=True)


def _log_scene(stream: rr.RecordingStream, episode: _Episode) -> None:
    """The geoms of the bodies that never move at ``scene/static`` (world frame, static); the
    geoms of the moving bodies at ``scene/moving``: sizes, colours and names static, world
    poses at the steps where any of them has moved more than :data:`POSE_TOLERANCE`."""
    # MuJoCo's world is z-up; the 3D view takes its up axis from its origin, the episode root.
    stream.log(episode.path, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    moving = {
        body
        for index, body in enumerate(episode.body_parts)
        if _moves(episode.body_pos[:, index], episode.body_quat[:, index])
    }
    fixed = [g for g in episode.geoms if g.body_part not in moving]
    if fixed:
        shapes = []
        for primitive, geoms in _group(fixed).items():
            on_bodies = [g for g in geoms if g.body_part in episode.body_parts]
            on_world = [g for g in geoms if g.body_part not in episode.body_parts]
            ordered = on_bodies + on_world
            positions = (
                [_world_poses(episode, primitive, on_bodies, np.arange(1))] if on_bodies else []
            )
            if on_world:
                positions.append(_world_poses(episode, primitive, on_world, None))
            position = np.concatenate([p[0] for p, _ in positions])
            orientation = np.concatenate([q[0] for _, q in positions])
            shapes.append(
                _ARCHETYPES[primitive].from_fields(
                    **_shape_fields(primitive, ordered),
                    **{_POSITION_FIELD[primitive]: position.astype(np.float32)},
                    quaternions=orientation.astype(np.float32),
                )
            )
        stream.log(f"{episode.path}/scene/static", *shapes, static=True)
    moving_geoms = [g for g in episode.geoms if g.body_part in moving]
    if not moving_geoms:
        return
    groups = _group(moving_geoms)
    steps = np.arange(len(episode.time_ns))
    poses = {
        primitive: _world_poses(episode, primitive, geoms, steps)
        for primitive, geoms in groups.items()
    }
    flat = np.concatenate(
        [np.concatenate([p, q], axis=-1).reshape(len(steps), -1) for p, q in poses.values()], axis=1
    )
    steps = hold_steps(flat, POSE_TOLERANCE)
    entity = f"{episode.path}/scene/moving"
    stream.log(
        entity,
        *(_ARCHETYPES[primitive].from_fields(**_shape_fields(primitive, geoms))
          for primitive, geoms in groups.items()),
        static=True,
    )  # fmt: skip
    columns = []
    for primitive, (position, orientation) in poses.items():
        count = position.shape[1]
        batch = _ARCHETYPES[primitive].columns(
            **{_POSITION_FIELD[primitive]: position[steps].reshape(-1, 3).astype(np.float32)},
            quaternions=orientation[steps].reshape(-1, 4).astype(np.float32),
        )
        columns.extend(batch.partition([count] * len(steps)))
    stream.send_columns(entity, indexes=_clock(episode, steps), columns=columns)


def simplify_path(points: np.ndarray, tolerance: float = PATH_TOLERANCE) -> np.ndarray:
    """The points of the polyline ``points`` (N, 3) to draw so that it passes within
    ``tolerance`` (per coordinate) of every point of it (:func:`line_steps` along the
    points); float32."""
    keep = line_steps(np.arange(len(points), dtype=np.float64), points, tolerance)
    return points[keep].astype(np.float32)


def _log_paths(stream: rr.RecordingStream, episode: _Episode) -> None:
    """Demonstrations, reproduction and the executed tip path, each a static line set,
    simplified to within :data:`PATH_TOLERANCE`."""
    if episode.demonstrations:
        count = len(episode.demonstrations)
        stream.log(
            f"{episode.path}/demonstrations",
            rr.LineStrips3D(
                [simplify_path(demo) for demo in episode.demonstrations],
                colors=_DEMO_COLORS[np.arange(count) % len(_DEMO_COLORS)],
                radii=_DEMO_RADIUS_M,
                labels=[f"demo {i}" for i in range(count)],
            ),
            static=True,
        )
    stream.log(
        f"{episode.path}/reproduction",
        rr.LineStrips3D(
            [simplify_path(episode.reproduction)],
            colors=[_REPRODUCTION_COLOR],
            radii=_REPRODUCTION_RADIUS_M,
        ),
        static=True,
    )
    stream.log(
        f"{episode.path}/tip_trace",
        rr.LineStrips3D([simplify_path(episode.tip)], colors=[_TIP_COLOR], radii=_TRACE_RADIUS_M),
        static=True,
    )


def _log_tip(stream: rr.RecordingStream, episode: _Episode) -> None:
    """The actual and the commanded tool tip, instances 0 and 1 of ``tip`` (labelled "tip" and
    "target"), at the steps where either moves; colours, radii and labels static."""
    entity = f"{episode.path}/tip"
    stream.log(
        entity,
        rr.Points3D.from_fields(
            colors=[_TIP_COLOR, _TARGET_COLOR],
            radii=[_POINT_RADIUS_M, _POINT_RADIUS_M],
            labels=list(TIP_LABELS),
        ),
        static=True,
    )
    positions = np.stack([episode.tip, episode.target], axis=1).astype(np.float32)  # (S, 2, 3)
    steps = hold_steps(positions, POSE_TOLERANCE)
    stream.send_columns(
        entity,
        indexes=_clock(episode, steps),
        columns=rr.Points3D.columns(positions=positions[steps].reshape(-1, 3)).partition(
            [2] * len(steps)
        ),
    )


def _log_scalars(
    stream: rr.RecordingStream,
    episode: _Episode,
    entity: str,
    values: np.ndarray,
    names: Sequence[str] | None,
) -> None:
    """(S, K) ``values`` at ``entity``, K series (named ``names``) at the steps where any
    changes; float32 precision."""
    values = values.astype(np.float32).astype(np.float64)
    if names is not None:
        stream.log(entity, rr.SeriesLines(names=list(names)), static=True)
    steps = line_steps(episode.time_ns * 1e-9, values, signal_tolerance(values))
    stream.send_columns(
        entity,
        indexes=_clock(episode, steps),
        columns=rr.Scalars.columns(scalars=values[steps]),
    )


def _tip_at(episode: _Episode, when_ns: np.ndarray) -> np.ndarray:
    """(E, 3) m, tool tip linearly interpolated at ``when_ns`` (held at the ends)."""
    return np.column_stack(
        [np.interp(when_ns, episode.time_ns, episode.tip[:, axis]) for axis in range(3)]
    )


def _log_events(stream: rr.RecordingStream, episode: _Episode) -> None:
    """Each event: a line of the text log and a labelled marker at the tool tip, one row of
    the ``events`` entity (on ``frame``, the recorded step at or before it)."""
    if len(episode.event_ns) == 0:
        return
    outside = (episode.event_ns < episode.time_ns[0]) | (episode.event_ns > episode.time_ns[-1])
    if np.any(outside):
        log.warning(
            "%s: %d event(s) outside the recorded times; their markers sit at the nearest end",
            episode.path,
            int(np.sum(outside)),
        )
    frames = np.clip(np.searchsorted(episode.time_ns, episode.event_ns, side="right") - 1, 0, None)
    clock = [
        rr.TimeColumn(TIMELINE, duration=episode.event_ns.astype("timedelta64[ns]")),
        rr.TimeColumn(FRAME_TIMELINE, sequence=frames),
    ]
    texts = [
        f"{kind}: {text}"
        for kind, text in zip(episode.event_kinds, episode.event_texts, strict=True)
    ]
    count = len(texts)
    stream.send_columns(
        f"{episode.path}/events",
        indexes=clock,
        columns=[
            *rr.TextLog.columns(text=texts),
            *rr.Points3D.columns(
                positions=_tip_at(episode, episode.event_ns).astype(np.float32),
                labels=list(episode.event_kinds),
                colors=[_EVENT_COLOR] * count,
                radii=[_EVENT_RADIUS_M] * count,
            ),
        ],
    )


def _log_video(stream: rr.RecordingStream, episode: _Episode) -> None:
    """The MP4 at ``video`` (static) and, at each frame's time, the reference to it."""
    video = episode.video
    if video is None:
        return
    entity = f"{episode.path}/video"
    asset = rr.AssetVideo(path=video.path)
    stream.log(entity, asset, static=True)
    pts_ns = asset.read_frame_timestamps_nanos()
    count = min(len(pts_ns), len(video.frame_ns))
    if count != len(video.frame_ns) or count != len(pts_ns):
        log.warning(
            "%s: %d frames in %s, %d frame times given; showing the first %d",
            episode.path,
            len(pts_ns),
            video.path,
            len(video.frame_ns),
            count,
        )
    when = video.frame_ns[:count]
    frames = np.clip(np.searchsorted(episode.time_ns, when, side="right") - 1, 0, None)
    stream.send_columns(
        entity,
        indexes=[
            rr.TimeColumn(TIMELINE, duration=when.astype("timedelta64[ns]")),
            rr.TimeColumn(FRAME_TIMELINE, sequence=frames),
        ],
        columns=rr.VideoFrameReference.columns_nanos(pts_ns[:count]),
    )


def _log_checked_episode(stream: rr.RecordingStream, episode: _Episode) -> None:
    _log_scene(stream, episode)
    _log_paths(stream, episode)
    _log_tip(stream, episode)
    _log_scalars(stream, episode, f"{episode.path}/joints", episode.joints, episode.joint_names)
    for part, signal in episode.signals.items():
        _log_scalars(stream, episode, f"{episode.path}/signals/{part}", signal.values, signal.names)
    _log_events(stream, episode)
    _log_video(stream, episode)


# --------------------------------------------------------------------------------------------
# Blueprint


@dataclass(frozen=True)
class EpisodeLayout:
    """What the blueprint shows of one episode: its path, the entity parts of its signals
    (``signals/<part>``), whether it has a video, and the 3D view's initial eye (2, 3) m."""

    path: str
    signals: tuple[str, ...] = DEFAULT_SIGNALS
    video: bool = False
    eye: np.ndarray | None = None


def _as_layout(episode: str | EpisodeLayout) -> EpisodeLayout:
    if isinstance(episode, EpisodeLayout):
        return episode
    return EpisodeLayout(episode_entity_path(episode))


def _episode_layout(layout: EpisodeLayout) -> rrb.Container:
    """One episode: the 3D scene (and the video) left; the time series and events right."""
    path = layout.path
    signals = f"{path}/signals"
    plots = [
        rrb.TimeSeriesView(origin=f"{path}/joints", name="joint angles (rad)"),
        *(
            rrb.TimeSeriesView(origin=signals, contents=f"$origin/{name}", name=signal_title(name))
            for name in layout.signals
        ),
        rrb.TextLogView(origin=f"{path}/events", name="events"),
    ]
    eye = None
    if layout.eye is not None:
        eye = rrb.EyeControls3D(
            position=layout.eye[0], look_target=layout.eye[1], eye_up=(0.0, 0.0, 1.0)
        )
    scene = rrb.Spatial3DView(
        origin=path,
        contents=[
            "+ $origin/**",
            "- $origin/joints/**",
            "- $origin/signals/**",
            "- $origin/video/**",
        ],
        name="scene",
        eye_controls=eye,
    )
    left: rrb.View | rrb.Container = scene
    if layout.video:
        video = rrb.Spatial2DView(origin=f"{path}/video", name="video")
        left = rrb.Vertical(scene, video, row_shares=[3, 2])
    return rrb.Horizontal(left, rrb.Vertical(*plots), column_shares=[3, 2], name=path)


def _comparison_layout(layouts: Sequence[EpisodeLayout]) -> rrb.Container:
    """All episodes together: their paths in one 3D view, each signal in one plot."""
    overlays = [
        f"+ {layout.path}/{entity}"
        for layout in layouts
        for entity in ("demonstrations", "reproduction", "tip_trace", "tip")
    ]
    plots = [
        rrb.TimeSeriesView(
            contents=[
                f"+ {layout.path}/signals/{name}" for layout in layouts if name in layout.signals
            ],
            name=signal_title(name),
        )
        for name in dict.fromkeys(name for layout in layouts for name in layout.signals)
    ]
    return rrb.Grid(
        rrb.Spatial3DView(contents=overlays, name="paths, all episodes"), *plots, name="compare"
    )


def default_blueprint(episodes: Sequence[str | EpisodeLayout]) -> rrb.Blueprint:
    """The layout saved into the recording; it opens on the first episode's tab.

    The first :data:`MAX_EPISODE_TABS` episodes get a tab each. An episode's tab has its 3D
    scene (robot links and props, demonstrations, reproduction, tip trace, tip, target and
    event markers), seen from the episode's ``eye`` when it has one, its video below it if
    it has one, and on the right the time series of
    the joint angles and of each of its signals (one view each, titled by
    :func:`signal_title`), and the log of its events. With several episodes, a last "compare"
    tab overlays every episode's paths and plots each signal of every episode on one axis.
    ``episodes`` are paths or :class:`EpisodeLayout` (a bare path has the
    :data:`DEFAULT_SIGNALS`, no video and Rerun's own camera).
    """
    layouts = [_as_layout(episode) for episode in episodes]
    if not layouts:
        raise ValueError("episode_paths: empty")
    tabs = [_episode_layout(layout) for layout in layouts[:MAX_EPISODE_TABS]]
    if len(layouts) > 1:
        tabs.append(_comparison_layout(layouts))
    root = tabs[0] if len(tabs) == 1 else rrb.Tabs(*tabs, active_tab=0)
    return rrb.Blueprint(root, rrb.TimePanel(timeline=TIMELINE), collapse_panels=False)


# --------------------------------------------------------------------------------------------
# Recorder


def _fsync(path: Path) -> None:
    """Push ``path`` (a file or a directory) to disk, so a rename after it is not ahead of it."""
    flags = (os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)) if path.is_dir() else os.O_RDONLY
    descriptor = os.open(path, flags)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def _nested(path: str, other: str) -> bool:
    return path == other or path.startswith(f"{other}/") or other.startswith(f"{path}/")


class RunRecorder:
    """Writes episodes to one ``.rrd`` file: ``<path>.part`` while recording, ``<path>`` on close.

    The constructor opens a private ``rr.RecordingStream`` (not the global one) with a file sink
    on ``<path>.part``, creating the parent directory; :meth:`log_episode` sends each episode's
    data; :meth:`close` saves the blueprint (``blueprint`` or :func:`default_blueprint` of the
    logged paths), finalises the file and renames it to ``<path>``. Usable as a context
    manager: on an exception the finalised ``<path>.part`` is left in place and ``<path>`` is not
    touched. A recorder dropped without :meth:`close` leaves ``<path>.part`` as well.

    With Rerun disabled by the environment (``RERUN=off``) nothing is written.
    """

    def __init__(
        self,
        path: Path | str,
        application_id: str = "mcelmap",
        recording_id: str | None = None,
        *,
        blueprint: rrb.BlueprintLike | None = None,
    ) -> None:
        self.path = Path(path)
        self.part_path = self.path.with_name(self.path.name + PART_SUFFIX)
        self._blueprint = blueprint
        self._layouts: list[EpisodeLayout] = []
        # Chosen here: a disabled stream's get_recording_id() fails an assertion.
        self.recording_id = recording_id if recording_id is not None else uuid.uuid4().hex
        self._stream: rr.RecordingStream | None = rr.RecordingStream(
            application_id,
            recording_id=self.recording_id,
            make_default=False,
            make_thread_default=False,
        )
        self._enabled = self._stream.is_enabled()
        if not self._enabled:
            log.warning("Rerun is disabled (RERUN=off?): %s will not be written", self.path)
            return
        self.part_path.parent.mkdir(parents=True, exist_ok=True)
        self._stream.save(self.part_path)  # truncates a .part left by an earlier run
        # For views rooted at "/" (the "compare" tab).
        self._stream.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    @property
    def episode_paths(self) -> tuple[str, ...]:
        """Entity paths of the episodes logged so far, in order."""
        return tuple(layout.path for layout in self._layouts)

    def log_episode(self, episode: EpisodeRecording) -> None:
        """Validate ``episode`` and send it: static data once, per-step data in columns.

        Raises ValueError (naming the field) on bad input, before anything is sent, and if the
        episode's path equals, contains or lies inside an already logged episode's path;
        RuntimeError after :meth:`close`. An error raised by Rerun itself part-way (Rerun's
        strict mode is on for this call) leaves the calls already made in the file.
        """
        if self._stream is None:
            raise RuntimeError(f"RunRecorder({self.path}) is closed")
        checked = check_episode(episode)
        clash = [other for other in self.episode_paths if _nested(checked.path, other)]
        if clash:
            raise ValueError(f"path: {checked.path!r} overlaps already logged {clash[0]!r}")
        if not self._enabled:
            return
        started = time.perf_counter()
        # Strict, so a Rerun error raises here instead of becoming a warning and a hole.
        with catch_and_log_exceptions(context="RunRecorder.log_episode", strict=True):
            _log_checked_episode(self._stream, checked)
        self._layouts.append(
            EpisodeLayout(
                checked.path, tuple(checked.signals), checked.video is not None, checked.eye
            )
        )
        log.debug(
            "logged %s: %d steps, %d bodies in %.3f s",
            checked.path,
            len(checked.time_ns),
            len(checked.body_parts),
            time.perf_counter() - started,
        )

    def close(self) -> None:
        """Save the blueprint, finish the file and rename it to ``path``. Idempotent."""
        self._finish(publish=True)

    def _finish(self, *, publish: bool) -> None:
        stream, self._stream = self._stream, None
        if stream is None or not self._enabled:
            return
        if self._layouts or self._blueprint is not None:
            blueprint = self._blueprint
            if blueprint is None:
                blueprint = default_blueprint(self._layouts)
            stream.send_blueprint(blueprint, make_active=True, make_default=True)
        stream.flush()
        # Dropping Rerun's FileSink joins its writer thread, which writes the footer: once
        # disconnect returns, the file is complete.
        stream.disconnect()
        _fsync(self.part_path)
        if not publish:
            log.warning("recording interrupted: left %s, %s untouched", self.part_path, self.path)
            return
        os.replace(self.part_path, self.path)
        _fsync(self.path.parent)
        log.info("wrote %s (%d episodes)", self.path, len(self._layouts))

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self._finish(publish=exc_type is None)
