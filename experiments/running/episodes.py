"""One RAIL episode as the job sees it: a picklable spec in, a CSV row and a recording out.

:func:`run_spec` runs in a worker process: it calls :func:`envs.run_episode`, flattens the
result into one row of ``results.csv`` (an :class:`experiments.running.episode_row.EpisodeRow`) and,
when asked, converts the episode's time series into an
:class:`experiments.recording.recorder.EpisodeRecording`, subsampled to
:data:`RECORD_RATE_HZ`; with
``EpisodeSpec.video`` it renders the episode to an MP4 there as it runs
(:class:`experiments.recording.video.VideoRecorder`, the ``recorder`` of
:func:`envs.run_episode`), and
the recording embeds it. ``episode_seconds`` leaves the rendering and encoding time out.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import os
import re
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import envs
from envs.trajectory import resample_quaternions
from experiments.recording.recorder import EpisodeRecording, SceneGeom, VideoFile
from experiments.running.episode_row import EpisodeRow
from experiments.running.executor import Executor
from experiments.running.run import Run, crash_reason

log = logging.getLogger(__name__)

#: Rate of the time series kept for the report's figures (the control loop runs at 500 Hz).
REPORT_RATE_HZ = 50.0
#: Rate of the recorded steps of a Rerun recording (frame k: the first control step at or
#: after k / RECORD_RATE_HZ s; the last step is recorded too).
RECORD_RATE_HZ = 30.0
_ENTITY_UNSAFE = re.compile(r"[^A-Za-z0-9_\-./]")


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything one episode needs (picklable: plain numbers and arrays).

    ``path`` (M, 3) m is the reproduction; ``obj`` (7,) the scene's object pose; ``demo_times``
    the time bases (T,) s of the learned demonstrations; ``quats`` (T_raw, 4) the test
    demonstration's raw end-effector quaternions (x, y, z, w) or None for tool-down;
    ``demonstration`` (T, 3) m the test demonstration itself (drawn in the recording).
    ``method`` is the method's canonical spec (``name`` or ``name:key=value,...``) and
    ``params`` its parameters as JSON. ``group`` is the training grouping (``"start"``: one
    model per placement and start pose; ``"placement"``: one per placement; ``""``
    outside the RAIL job) and ``start_group`` the start pose the model was fitted to, or
    ``"all"`` for a model over every start.
    """

    skill: str
    placement: int
    method: str
    train_users: tuple[int, ...]
    test_user: int
    demo: int
    start_pose: int
    path: np.ndarray
    obj: np.ndarray
    demo_times: tuple[np.ndarray, ...]
    quats: np.ndarray | None
    demonstration: np.ndarray
    mode: str
    smoke: bool
    record: bool
    fit_seconds: float
    seed: int
    group: str = ""
    start_group: str = "all"
    params: str = "{}"
    orientation: str = "down"
    code_version: str = ""
    #: Folder to render the episode's MP4 into ("": no video); :mod:`experiments.recording.video`.
    video: str = ""
    #: Why the method gave no path to run ("": it did, ``path``): ``fit raised ValueError: ...``,
    #: ``reproduce returned None``, ``path has NaN``, ``fit timed out after 600 s``...; the
    #: episode is not run, its row is a crash row with this reason.
    fault: str = ""
    #: What sets the episode apart from others of the same demonstration and model (a
    #: generalisation episode's ``<axis>_<level>/draw_<d>``): the last part of its entity path.
    variant: str = ""

    def identity(self) -> dict:
        """The row's identity fields (those of :class:`experiments.running.episode_row.EpisodeRow`
        before ``success``)."""
        return {
            "skill": self.skill,
            "placement": self.placement,
            "group": self.group,
            "start_group": self.start_group,
            "method": self.method,
            "params": self.params,
            "train_users": " ".join(map(str, self.train_users)),
            "test_user": self.test_user,
            "demo": self.demo,
            "start_pose": self.start_pose,
            "mode": self.mode,
            "orientation": self.orientation,
            "smoke": self.smoke,
            "seed": self.seed,
            "code_version": self.code_version,
        }

    @property
    def entity_path(self) -> str:
        """``<skill>[/<group>]/placement_<p>/<method>/user_<u>/demo_<d>[/<variant>]``; the
        characters of a method spec or variant that an entity path cannot hold (``:``, ``=``,
        ``,`` ...) become ``_``."""
        method = _ENTITY_UNSAFE.sub("_", self.method)
        group = f"{self.group}/" if self.group else ""
        variant = f"/{_ENTITY_UNSAFE.sub('_', self.variant)}" if self.variant else ""
        return (
            f"{self.skill}/{group}placement_{self.placement}/{method}/user_{self.test_user}/"
            f"demo_{self.demo}{variant}"
        )


@dataclass(frozen=True)
class EpisodeOutcome:
    """What a worker sends back: the CSV row, the recording (or None) and the few time series
    the report plots (``series``: time (S,) s and per-skill signals, subsampled); ``video``
    the MP4 it wrote ("" if none)."""

    row: dict
    recording: EpisodeRecording | None
    series: dict
    path: np.ndarray
    demonstration: np.ndarray
    video: str = ""


#: Where a run keeps each finished episode's plot data (:func:`save_plot_data`), under its
#: output directory; ignored by git (the figures are committed, the data is not).
PLOT_DATA_DIR = ".episodes"


def plot_data_path(out: Path, key: tuple[str, ...]) -> Path:
    """The plot-data file of the episode with results key ``key`` under ``out``."""
    digest = hashlib.sha1("\x1f".join(key).encode()).hexdigest()[:20]
    return out / PLOT_DATA_DIR / f"{digest}.npz"


def save_plot_data(outcome: EpisodeOutcome, path: Path) -> None:
    """Keep what the report draws of one episode (reproduction, demonstration, time series;
    float32), written through a temporary file and a rename."""
    arrays = {"path": outcome.path, "demonstration": outcome.demonstration}
    arrays |= {f"series_{name}": np.asarray(v) for name, v in outcome.series.items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            np.savez_compressed(stream, **{k: np.asarray(v, np.float32) for k, v in arrays.items()})
        os.replace(temporary, path)
    except BaseException as exc:
        Path(temporary).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            exc.filename = exc.filename or str(path)
        raise


def load_outcome(row: dict, path: Path) -> EpisodeOutcome:
    """An episode for the report: its results row and, if kept, its plot data (else empty
    arrays: the figures leave the episode out)."""
    empty = np.zeros((0, 3))
    if not path.exists():
        return EpisodeOutcome(row, None, {}, empty, empty)
    with np.load(path) as data:
        series = {k.removeprefix("series_"): data[k] for k in data.files if k.startswith("series_")}
        return EpisodeOutcome(row, None, series, data["path"], data["demonstration"])


def _episode_config(spec: EpisodeSpec) -> envs.EpisodeConfig:
    config = envs.EpisodeConfig()
    if spec.smoke:
        # CI smoke runs: a shorter hold; the motion itself is never shortened.
        config = dataclasses.replace(config, hold=0.2, settle=0.1)
    return config


class MethodFault(Exception):
    """An episode whose method gave no path (:attr:`EpisodeSpec.fault`): its crash row."""


def run_spec(spec: EpisodeSpec) -> EpisodeOutcome:
    """Run one episode (in a worker process); never raises for a failed episode (but raises
    :class:`MethodFault` for one whose method gave no path)."""
    if spec.fault:
        raise MethodFault(spec.fault)
    orientations = None
    if spec.quats is not None:
        orientations = resample_quaternions(spec.quats, len(spec.path))
    video = None
    if spec.video:
        from experiments.recording.selection import video_name
        from experiments.recording.video import VideoRecorder

        video = VideoRecorder(Path(spec.video) / video_name(spec.entity_path))
    started = time.perf_counter()
    result = envs.run_episode(
        spec.skill,
        spec.path,
        spec.obj,
        demo_times=list(spec.demo_times),
        orientations=orientations,
        mode=spec.mode,
        config=_episode_config(spec),
        recorder=video,
    )
    # The episode's own time: rendering and encoding its video are left out.
    seconds = time.perf_counter() - started - (video.seconds if video else 0.0)
    video_file = video.finish() if video else None
    if video is not None:
        log.debug("%s: video %s in %.2f s", spec.entity_path, video.error or "written",
                  video.seconds)  # fmt: skip
    row = EpisodeRow(
        **spec.identity(),
        success=result.success,
        valid=result.valid,
        invalid_reason=result.invalid_reason,
        reason=result.reason,
        completed=result.completed,
        tracking_rms=result.tracking_rms,
        tracking_max=result.tracking_max,
        unwanted_contacts=result.unwanted_contacts,
        ik_failures=result.ik_failures,
        ik_fallbacks=result.ik_fallbacks,
        joint_limit_hits=result.joint_limit_hits,
        physics_warnings=result.physics_warnings,
        start_converged=getattr(result.start, "converged", None),
        fit_seconds=spec.fit_seconds,
        episode_seconds=seconds,
        sim_time=result.sim_time,
        summary=envs.get_skill(spec.skill).summary_cells(result.summary),
    ).cells()
    video_path = str(video_file[0]) if video_file else ""
    if result.series is None or len(result.series.time) == 0:
        return EpisodeOutcome(row, None, {}, spec.path, spec.demonstration, video_path)
    keep = _subsample(result.series.time)
    series = _report_series(spec.skill, result, keep)
    recording = None
    if spec.record:
        recording = _recording(spec, result, record_steps(result.series.time, RECORD_RATE_HZ))
        if video_file is not None:
            recording = dataclasses.replace(recording, video=VideoFile(*video_file))
    return EpisodeOutcome(row, recording, series, spec.path, spec.demonstration, video_path)


def crash_row(spec: EpisodeSpec, reason: str) -> dict:
    """The row of an episode whose worker crashed (``reason``: an exception or a signal)."""
    return EpisodeRow(**spec.identity(), crashed=True, reason=crash_reason(reason),
                      fit_seconds=spec.fit_seconds).cells()  # fmt: skip


def pending_episodes(run: Run, keys: Sequence[tuple[str, ...]], out: Path) -> list[int]:
    """The indices of the episodes to run: those :meth:`Run.pending` gives, and the finished
    ones whose plot data this folder does not keep (a fresh clone: ``.episodes/`` is not in
    git), which are run again so that the figures show every episode (the simulation is
    deterministic: their rows come out the same on the same kind of machine)."""
    todo = run.pending(keys)
    waiting = set(todo)
    unplotted = [i for i, key in enumerate(keys)
                 if i not in waiting and not plot_data_path(out, key).exists()]  # fmt: skip
    if unplotted:
        log.warning("%d finished episodes have no plot data in %s (it is not kept in git): run "
                    "again to draw them", len(unplotted), out / PLOT_DATA_DIR)  # fmt: skip
    return sorted(waiting | set(unplotted))


def run_episodes(
    run: Run,
    specs: Sequence[EpisodeSpec],
    keys: Sequence[tuple[str, ...]],
    out: Path,
    executor: Executor,
    desc: str,
    on_outcome: Callable[[EpisodeOutcome], None] = lambda outcome: None,
    row_of: Callable[[EpisodeOutcome], dict] = lambda outcome: outcome.row,
    crash_of: Callable[[EpisodeSpec, str], dict] = lambda spec, reason: crash_row(spec, reason),
    cells: Sequence[dict] | None = None,
) -> None:
    """Run ``specs`` (their results keys ``keys``) with ``executor`` through ``run``: each
    finished episode's ``row_of`` row is added at once and its plot data kept under ``out``,
    then ``on_outcome`` sees it; a crashed one's row is ``crash_of``. ``cells[i]``, if given,
    are more columns of episode ``i``'s row (a generalisation episode's perturbation). Raises
    :class:`experiments.running.run.RunInterrupted` on Ctrl-C or SIGTERM, every finished row
    kept."""

    def more(index: int) -> dict:
        return cells[index] if cells is not None else {}

    def finished(index: int, outcome: EpisodeOutcome) -> None:
        run.table.add(more(index) | row_of(outcome))
        save_plot_data(outcome, plot_data_path(out, keys[index]))
        on_outcome(outcome)

    def crashed(index: int, reason: str) -> None:
        reason = specs[index].fault or reason  # a method's fault, not the episode's
        log.warning("%s: %s", specs[index].entity_path, reason)
        run.table.add(more(index) | crash_of(specs[index], reason))

    run.execute(run_spec, specs, executor, desc, finished, crashed)


def _subsample(times: np.ndarray) -> np.ndarray:
    """Indices of the steps kept at :data:`REPORT_RATE_HZ` (the last one always kept)."""
    if len(times) < 2:
        return np.arange(len(times))
    step = max(1, int(round(1.0 / (REPORT_RATE_HZ * float(np.median(np.diff(times)))))))
    keep = np.arange(0, len(times), step)
    return keep if keep[-1] == len(times) - 1 else np.append(keep, len(times) - 1)


def _report_series(skill: str, result: envs.EpisodeResult, keep: np.ndarray) -> dict:
    """The time series the report draws (subsampled) and the skill's ink trace (``ink``)."""
    series = result.series
    out = {"time": series.time[keep], "tip": series.tip[keep]}
    for name, values in series.skill_series.items():
        out[name] = np.asarray(values)[keep]
    trace = envs.get_skill(skill).trace
    if trace is not None and result.summary is not None:
        out["ink"] = np.asarray(getattr(result.summary, trace))
    return out


def record_steps(times: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices of the steps recorded at ``rate_hz``: for each k, the first step at or after
    ``times[0] + k / rate_hz`` (to within 1 us), then the last step if it is not one of them."""
    if len(times) == 0:
        return np.arange(0)
    frames = int(np.floor((times[-1] - times[0] + 1e-6) * rate_hz)) + 1
    grid = times[0] + np.arange(frames) / rate_hz
    keep = np.unique(np.searchsorted(times, grid - 1e-6))
    keep = keep[keep < len(times)]
    return keep if keep[-1] == len(times) - 1 else np.append(keep, len(times) - 1)


def _signals(skill: envs.Skill, series: envs.TimeSeries, keep: np.ndarray) -> tuple[dict, dict]:
    """The recording's scalar signals (name -> (S,) or (S, n)) and the names of the columns
    of the (S, n) ones: the tip error, the tool's contact force on the task targets (unless
    the skill records its own ``contact_force_n``, split by target) and the skill's
    ``recorded`` series."""
    signals = {"tip_error_m": np.linalg.norm(series.tip[keep] - series.target[keep], axis=1)}
    signal_series = {}
    if all(s.name != "contact_force_n" for s in skill.recorded.values()):
        signals["contact_force_n"] = np.asarray(series.contact_force)[keep]
    for name, recorded in skill.recorded.items():
        values = np.asarray(series.skill_series[name])[keep]
        signals[recorded.name] = values
        if recorded.columns is not None:
            signal_series[recorded.name] = tuple(
                f"{recorded.columns}_{k}" for k in range(values.shape[1])
            )
    return signals, signal_series


def _recording(spec: EpisodeSpec, result: envs.EpisodeResult, keep: np.ndarray) -> EpisodeRecording:
    series = result.series
    times = series.time[keep]
    geoms = tuple(
        SceneGeom(
            body=g.body,
            name=g.name or f"geom_{i}",
            kind=g.type,
            size=np.asarray(g.size, dtype=np.float64),
            rgba=np.clip(np.asarray(g.rgba, dtype=np.float64), 0.0, 1.0),
            pos=np.asarray(g.pos, dtype=np.float64),
            quat=np.asarray(g.quat, dtype=np.float64),
        )
        for i, g in enumerate(result.geometry or ())
        if g.type in envs.GEOM_KINDS
    )
    # Only the bodies something is drawn on: a frame without geoms needs no pose.
    drawn = {g.body for g in geoms}
    bodies = [i for i, name in enumerate(series.body_names) if name in drawn]
    signals, signal_series = _signals(envs.get_skill(spec.skill), series, keep)
    events = tuple(
        (float(e.time), str(e.kind), envs.describe_event(e))
        for e in result.events
        if times[0] <= e.time <= times[-1]
    )
    return EpisodeRecording(
        path=spec.entity_path,
        times=times,
        geoms=geoms,
        body_names=tuple(series.body_names[i] for i in bodies),
        body_pos=series.body_pos[keep][:, bodies],
        body_quat=series.body_quat[keep][:, bodies],
        demonstrations=(spec.demonstration,),
        reproduction=spec.path,
        target=series.target[keep],
        tip=series.tip[keep],
        joint_names=envs.JOINT_NAMES,
        joints=series.q[keep],
        signals=signals,
        events=events,
        signal_series=signal_series,
        eye=np.array(envs.camera_eye(envs.SCENE_CAMERA)),
    )
