"""MP4 videos of episodes, rendered headless in the worker that runs them (``--video DIR``).

:class:`VideoRecorder` is the ``recorder`` step callback of :func:`envs.run_episode`: an
:class:`envs.FrameRenderer` (a frame every 1/30 s of simulated time, seen from
:data:`envs.SCENE_CAMERA`) feeding :class:`Mp4Writer`, which encodes H.264 with PyAV (the
``av`` package, whose wheels carry FFmpeg and libx264: nothing to install beside it). The file
is written to ``<name>.mp4.part`` and renamed when the episode ends, so a folder never holds a
half-written video under its final name. A failure to render or encode (no EGL, a full disk)
stops the video with a warning and never the episode: the episode's results do not depend on
it.

Encoding: yuv420p (what players and Rerun's viewer decode), no B-frames (a frame's
presentation time is its decode time: Rerun's VideoFrameReference looks frames up by it),
constant quality (``crf`` 23), x264 preset ``veryfast``, one encoder thread (the episodes
already run one per core).
"""

from __future__ import annotations

import logging
import os
from fractions import Fraction
from pathlib import Path
from time import perf_counter

import av
import numpy as np

import envs

log = logging.getLogger(__name__)

FPS = 30
WIDTH, HEIGHT = 640, 360
PART_SUFFIX = ".part"


class Mp4Writer:
    """Frames (height, width, 3) uint8 RGB in, an H.264 MP4 at ``path`` out (on :meth:`close`;
    until then at ``path.part``). Frame k is shown at k / fps s."""

    def __init__(
        self,
        path: Path | str,
        *,
        fps: int = FPS,
        width: int = WIDTH,
        height: int = HEIGHT,
        crf: int = 23,
        preset: str = "veryfast",
    ) -> None:
        self.path = Path(path)
        self.part_path = self.path.with_name(self.path.name + PART_SUFFIX)
        self.width, self.height = width, height
        self.frames = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._container = av.open(str(self.part_path), mode="w", format="mp4")
        stream = self._container.add_stream("libx264", rate=Fraction(fps))
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        self._time_base = Fraction(1, fps)
        stream.codec_context.time_base = self._time_base
        stream.codec_context.max_b_frames = 0
        stream.codec_context.thread_count = 1
        stream.codec_context.options = {"crf": str(crf), "preset": preset}
        self._stream = stream

    def write(self, pixels: np.ndarray) -> None:
        if pixels.shape != (self.height, self.width, 3):
            raise ValueError(f"frame of shape {pixels.shape}, expected ({self.height}, "
                             f"{self.width}, 3)")  # fmt: skip
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(pixels), format="rgb24")
        # In codec time (1/fps): the muxer changes the stream's time base when it starts.
        frame.pts = self.frames
        frame.time_base = self._time_base
        self._container.mux(self._stream.encode(frame))
        self.frames += 1

    def close(self) -> Path:
        """Flush the encoder, finish the file and rename it to ``path``; returns ``path``."""
        self._container.mux(self._stream.encode(None))
        self._container.close()
        os.replace(self.part_path, self.path)
        return self.path

    def abort(self) -> None:
        """Close without publishing: ``path.part`` is removed."""
        try:
            self._container.close()
        except Exception:  # noqa: BLE001 (it is being thrown away)
            pass
        self.part_path.unlink(missing_ok=True)


class VideoRecorder:
    """The ``recorder`` of one episode: renders and encodes it into ``path``.

    Call :meth:`finish` after the episode: it returns the MP4's path and the simulated time
    of each of its frames, or None if the video failed (the reason is logged and kept in
    ``error``). Rendering and encoding time is summed in ``seconds``.
    """

    def __init__(self, path: Path | str, *, fps: int = FPS, width: int = WIDTH,
                 height: int = HEIGHT) -> None:  # fmt: skip
        self.path = Path(path)
        self.error = ""
        self.seconds = 0.0
        self._writer: Mp4Writer | None = None
        self._size = (fps, width, height)
        self._renderer = envs.FrameRenderer(self._on_frame, fps=fps, width=width, height=height)

    def _on_frame(self, time: float, pixels: np.ndarray) -> None:
        if self._writer is None:
            fps, width, height = self._size
            self._writer = Mp4Writer(self.path, fps=fps, width=width, height=height)
        self._writer.write(pixels)

    def __call__(self, time: float, model, data) -> None:
        if self.error:
            return
        started = perf_counter()
        try:
            self._renderer(time, model, data)
        except Exception as exc:  # noqa: BLE001 (the episode goes on without its video)
            self._fail(exc)
        self.seconds += perf_counter() - started

    def _fail(self, exc: Exception) -> None:
        self.error = f"{type(exc).__name__}: {exc}"
        log.warning("%s: no video (%s)", self.path.name, self.error)
        self._renderer.close()
        if self._writer is not None:
            self._writer.abort()
            self._writer = None

    def finish(self) -> tuple[Path, np.ndarray] | None:
        """Close the renderer and the file; (path, frame times (F,) s) or None."""
        self._renderer.close()
        if self.error:
            return None
        if self._writer is None:
            self.error = "no frame rendered (the episode ran no step)"
            return None
        try:
            path = self._writer.close()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)
            return None
        return path, np.asarray(self._renderer.frame_times)
