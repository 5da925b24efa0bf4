"""Offscreen rendering of an episode: a fixed camera on the scene, a frame every 1/fps s.

:class:`FrameRenderer` is a :data:`envs.episode.StepCallback`: pass it as ``recorder`` to
:func:`envs.run_episode` and it renders the scene with MuJoCo's offscreen
:class:`mujoco.Renderer` at the first control step at or after each ``k / fps`` s of
simulated time (from the first step), handing each frame to ``on_frame(time, pixels)``.
Headless machines render through EGL (``MUJOCO_GL=egl``, the default :mod:`envs` sets; on a
machine without a GPU, Mesa's software EGL). The camera is a free camera, :data:`SCENE_CAMERA`,
that sees the robot and every RAIL scene from the side: the robot at the left, the props at
the right; :func:`camera_eye` gives its position and look-at point for other viewers.

In software rendering (Mesa's llvmpipe behind EGL on a machine without a GPU) multisample
anti-aliasing costs most: MuJoCo's default 4 samples took 12 to 20 ms a 640x360 frame here,
none 3.5 to 6 ms; so the renderer is made with ``multisamples=0`` unless asked, and with a
shadow map of ``shadow_size`` (1024 px) instead of MuJoCo's 4096. Importing this module sets
``LP_NUM_THREADS=0`` (unless set): llvmpipe then rasterises in the calling thread instead of
a thread per core.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

# Mesa's software rasteriser (llvmpipe) starts a thread per core by default; they compete with
# the episodes, which already run one per core, and made a press episode with its video 1.7
# times slower (6.9 s instead of 3.9 s here, 2 cores). Read when the first GL context is made.
os.environ.setdefault("LP_NUM_THREADS", "0")

#: Frames per second of the rendered video.
DEFAULT_FPS = 30.0


@dataclass(frozen=True)
class FreeCamera:
    """A MuJoCo free camera: it looks at ``lookat`` (m) from ``distance`` (m), from the
    direction ``azimuth`` (deg, about world z from +x) and ``elevation`` (deg, negative:
    from above)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float

    def apply(self, camera: mujoco.MjvCamera) -> None:
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.lookat
        camera.distance = self.distance
        camera.azimuth = self.azimuth
        camera.elevation = self.elevation


#: The robot base at the origin and the RAIL props (x 0.4..0.85 m, y -0.56..0.45 m, z up to
#: 0.46 m) in view, from the robot's right-hand side and a little above.
SCENE_CAMERA = FreeCamera(lookat=(0.42, 0.0, 0.2), distance=1.6, azimuth=105.0, elevation=-18.0)


def camera_eye(camera: FreeCamera) -> tuple[np.ndarray, np.ndarray]:
    """The camera's position and the point it looks at (world frame, m), as MuJoCo places a
    free camera: ``lookat - distance * forward``, forward from azimuth and elevation."""
    azimuth, elevation = math.radians(camera.azimuth), math.radians(camera.elevation)
    forward = np.array(
        [
            math.cos(elevation) * math.cos(azimuth),
            math.cos(elevation) * math.sin(azimuth),
            math.sin(elevation),
        ]
    )
    lookat = np.asarray(camera.lookat, dtype=np.float64)
    return lookat - camera.distance * forward, lookat


FrameSink = Callable[[float, np.ndarray], None]
"""Called with (time s, pixels (height, width, 3) uint8) for each rendered frame."""


class FrameRenderer:
    """A step callback that renders a frame every ``1 / fps`` s of simulated time.

    The renderer is made at the first call, on that call's model (so one instance serves one
    episode); its multisampling and shadow-map size are set on the model for the renderer's
    creation only. Frame k is rendered at the first step whose time is at or after
    ``t0 + k / fps`` (t0: the first step's time, to within 1 us); if a step passes several
    frame times (a control period longer than ``1 / fps``), its frame is handed over once
    for each. ``frame_times`` lists the time of each frame handed over. :meth:`close` frees
    the OpenGL context; the callback may not be called after it.
    """

    def __init__(
        self,
        on_frame: FrameSink,
        *,
        fps: float = DEFAULT_FPS,
        width: int = 640,
        height: int = 360,
        camera: FreeCamera = SCENE_CAMERA,
        multisamples: int = 0,
        shadow_size: int = 1024,
    ) -> None:
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        if width < 16 or height < 16 or width % 2 or height % 2:
            raise ValueError(f"width and height must be even and >= 16, got {width}x{height}")
        self.on_frame = on_frame
        self.fps = float(fps)
        self.width, self.height = int(width), int(height)
        self.camera = camera
        self.multisamples, self.shadow_size = int(multisamples), int(shadow_size)
        self.frame_times: list[float] = []
        self._renderer: mujoco.Renderer | None = None
        self._model: mujoco.MjModel | None = None
        self._camera = mujoco.MjvCamera()
        camera.apply(self._camera)
        self._start: float | None = None
        self._closed = False

    def _make_renderer(self, model: mujoco.MjModel) -> mujoco.Renderer:
        quality, offscreen = model.vis.quality, model.vis.global_
        saved = (quality.offsamples, quality.shadowsize, offscreen.offwidth, offscreen.offheight)
        quality.offsamples, quality.shadowsize = self.multisamples, self.shadow_size
        offscreen.offwidth = max(offscreen.offwidth, self.width)
        offscreen.offheight = max(offscreen.offheight, self.height)
        try:
            return mujoco.Renderer(model, self.height, self.width)
        finally:
            quality.offsamples, quality.shadowsize, offscreen.offwidth, offscreen.offheight = saved

    def __call__(self, time: float, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if self._closed:
            raise RuntimeError("FrameRenderer is closed")
        if self._start is None:
            self._start = time
        due = int(math.floor((time - self._start + 1e-6) * self.fps)) + 1 - len(self.frame_times)
        if due <= 0:
            return
        if self._renderer is None or model is not self._model:
            if self._renderer is not None:
                self._renderer.close()
            self._renderer, self._model = self._make_renderer(model), model
        self._renderer.update_scene(data, camera=self._camera)
        pixels = self._renderer.render()
        for _ in range(due):
            self.frame_times.append(time)
            self.on_frame(time, pixels)

    def close(self) -> None:
        """Free the renderer (idempotent)."""
        self._closed = True
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
