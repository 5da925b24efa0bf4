"""Time parametrisation of a path into a trajectory sampled at the control rate.

A path is an (M, d) array of nodes (d = 3 for tip positions, m).  Its nodes are
taken to correspond, in order, to the samples of the demonstrations it came from
(as for paths fitted to the demonstrations): node i of M gets the time of the
demonstration sample at the same fraction i/(M-1) of the recording, averaged over
the demonstrations given.  That carries over both the duration and the speed
profile of the demonstrations (the node spacing along the path sets the speed).

Construction (all times s):

1. node times ``s_i`` from the demonstration times as above (shifted to start at 0);
2. a cubic spline ``S(s)`` through the nodes ("not-a-knot"), C2;
3. a time warp ``s = phi(t)`` whose rate ``phi'`` rises from 0 to 1 over ``ramp_in``
   seconds and falls back to 0 over ``ramp_out`` seconds (quintic smoothstep, so
   velocity and acceleration start and end at 0: the gentle ramp-in); duration
   ``D + (ramp_in + ramp_out) / 2`` where D is the demonstrations' duration;
4. a hold of ``hold`` seconds at the last node.

Orientations (optional, (M, 4) quaternions xyzw aligned with the nodes) are
interpolated by slerp at the same warped times; :func:`resample_quaternions` aligns a
recorded orientation sequence (e.g. RAIL ``datasetRaw`` end-effector quaternions) with
the M nodes by the same fraction-of-recording correspondence.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, Slerp

from envs.config import EpisodeConfig


@dataclass
class Trajectory:
    """A trajectory sampled every ``dt`` seconds.

    Attributes:
        t: sample times (N,), s, from 0.
        pos: positions (N, d), m.
        vel: velocities (N, d), m/s.
        quat: orientations (N, 4) xyzw, or None.
        dt: sample period, s.
        motion_end: time at which the motion ends and the hold begins, s.
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray | None
    dt: float
    motion_end: float

    @property
    def duration(self) -> float:
        return float(self.t[-1])


def _smootherstep_integral(x: np.ndarray) -> np.ndarray:
    """Integral from 0 to x of 6u^5 - 15u^4 + 10u^3 (x in [0, 1])."""
    return x**6 - 3 * x**5 + 2.5 * x**4


def _smootherstep(x: np.ndarray) -> np.ndarray:
    return 6 * x**5 - 15 * x**4 + 10 * x**3


#: The longest demonstration an episode is timed like, s: an episode samples its trajectory
#: every ``dt`` (2 ms), so a longer one would allocate without bound (600 s: 300 000 samples).
MAX_DEMO_DURATION = 600.0


def node_times(num_nodes: int, demo_times: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
    """Times (num_nodes,) s of path nodes from demonstration sample times.

    Args:
        num_nodes: M, number of path nodes (>= 2).
        demo_times: one (T,) array of increasing sample times, or a list of them.
    """
    if num_nodes < 2:
        raise ValueError(f"a path needs at least 2 nodes, got {num_nodes}")
    if isinstance(demo_times, np.ndarray) and demo_times.ndim == 1:
        demo_times = [demo_times]
    if isinstance(demo_times, str) or not isinstance(demo_times, Sequence | np.ndarray):
        raise ValueError(f"demo_times must be a (T,) array or a list of them, got {demo_times!r}")
    if len(demo_times) == 0:
        raise ValueError("demo_times is empty: give the sample times of at least one demo")
    frac = np.linspace(0.0, 1.0, num_nodes)
    out = np.zeros(num_nodes)
    for times in demo_times:
        try:
            raw = np.asarray(times)
        except ValueError as exc:  # ragged
            raise ValueError(f"demonstration times must be a 1-D array: {exc}") from None
        if raw.dtype.kind not in "iuf":
            raise ValueError(f"demonstration times must be real numbers, got dtype {raw.dtype}")
        times = np.asarray(raw, dtype=float)
        if times.ndim != 1 or times.size < 2 or not (np.diff(times) > 0).all():
            raise ValueError("demonstration times must be 1-D, strictly increasing, >= 2 samples")
        if not np.isfinite(times).all() or times[-1] - times[0] > MAX_DEMO_DURATION:
            raise ValueError(
                f"demonstration times must be finite and span at most {MAX_DEMO_DURATION:g} s "
                f"(MAX_DEMO_DURATION), got {times[0]!r} .. {times[-1]!r} s"
            )
        out += np.interp(frac, np.linspace(0.0, 1.0, times.size), times - times[0])
    return out / len(demo_times)


def slerp_quaternions(
    times_src: np.ndarray, quats_src: np.ndarray, times_dst: np.ndarray
) -> np.ndarray:
    """Slerp quaternions (K, 4) xyzw given at times (K,) to times (N,); returns (N, 4) xyzw.

    Times outside [times_src[0], times_src[-1]] are clamped.
    """
    quats_src = np.asarray(quats_src, dtype=float)
    if quats_src.ndim != 2 or quats_src.shape[1] != 4 or len(times_src) != len(quats_src):
        raise ValueError(
            f"quaternions must be (K, 4) xyzw matching {len(times_src)} times, "
            f"got {quats_src.shape}"
        )
    times_src = np.asarray(times_src, dtype=float)
    tq = np.clip(np.asarray(times_dst, dtype=float), times_src[0], times_src[-1])
    return Slerp(times_src, Rotation.from_quat(quats_src))(tq).as_quat()


def resample_quaternions(quats: np.ndarray, num_nodes: int) -> np.ndarray:
    """Orientations (num_nodes, 4) xyzw for path nodes from a recorded sequence (K, 4) xyzw.

    Node i of M gets the recorded orientation at the fraction i/(M-1) of the recording
    (slerp between samples), as :func:`node_times` does for times.
    """
    quats = np.asarray(quats, dtype=float)
    if quats.ndim != 2 or quats.shape[1] != 4 or len(quats) < 2:
        raise ValueError(f"quats must be (K, 4) xyzw with K >= 2, got shape {quats.shape}")
    if num_nodes < 2:
        raise ValueError(f"a path needs at least 2 nodes, got {num_nodes}")
    source = np.linspace(0.0, 1.0, len(quats))
    return slerp_quaternions(source, quats, np.linspace(0.0, 1.0, num_nodes))


def time_parametrize(
    path: np.ndarray,
    demo_times: np.ndarray | Sequence[np.ndarray],
    config: EpisodeConfig,
    quats: np.ndarray | None = None,
) -> Trajectory:
    """Trajectory through a path with the demonstrations' duration and speed profile.

    Args:
        path: nodes (M, d), m.
        demo_times: sample times (T,) s of the demonstration(s) the path came from,
            or a list of such arrays.
        config: the sample period ``dt`` (the control period), the velocity ramps
            ``ramp_in`` / ``ramp_out`` and the end ``hold``, s.
        quats: optional orientations (M, 4) xyzw aligned with the nodes.

    Returns:
        The sampled :class:`Trajectory`.
    """
    dt, ramp_in, ramp_out, hold = config.dt, config.ramp_in, config.ramp_out, config.hold
    if np.asarray(path).dtype.kind not in "iuf":
        raise ValueError(f"path must be a real (M, d) array, got dtype {np.asarray(path).dtype}")
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[0] < 2 or not np.isfinite(path).all():
        raise ValueError(f"path must be a finite (M, d) array with M >= 2, got shape {path.shape}")
    if quats is not None:
        if np.asarray(quats).dtype.kind not in "iuf":
            raise ValueError(f"quats must be real (M, 4) xyzw, got dtype {np.asarray(quats).dtype}")
        quats = np.asarray(quats, dtype=float)
        if quats.shape != (path.shape[0], 4):
            raise ValueError(f"quats must be ({path.shape[0]}, 4) xyzw, got {quats.shape}")
        norms = np.linalg.norm(quats, axis=1)
        if not (np.isfinite(quats).all() and (norms >= 1e-6).all()):
            raise ValueError("quats must be finite quaternions xyzw of non-zero norm")
    s_nodes = node_times(path.shape[0], demo_times)  # strictly increasing, from 0
    D = float(s_nodes[-1])
    if min(ramp_in, ramp_out, hold) < 0 or ramp_in + ramp_out > D:
        raise ValueError(
            f"ramps ({ramp_in} s in, {ramp_out} s out) must be >= 0 and fit in the "
            f"demonstrations' duration {D:.3f} s; the hold ({hold} s) must be >= 0"
        )
    spline = CubicSpline(s_nodes, path, axis=0)
    dspline = spline.derivative()
    total_motion = D + 0.5 * (ramp_in + ramp_out)
    n = int(np.ceil((total_motion + hold) / dt)) + 1
    t = np.arange(n) * dt
    # phi(t) and phi'(t): rate rises over ramp_in, equals 1, falls over ramp_out.
    tm = np.minimum(t, total_motion)
    rate = np.ones(n)
    phi = tm - 0.5 * ramp_in
    if ramp_in > 0:
        x = np.clip(tm / ramp_in, 0, 1)
        early = tm < ramp_in
        rate[early] = _smootherstep(x[early])
        phi[early] = ramp_in * _smootherstep_integral(x[early])
    if ramp_out > 0:
        t_out = total_motion - ramp_out
        late = tm > t_out
        x = np.clip((tm - t_out) / ramp_out, 0, 1)
        rate[late] = 1.0 - _smootherstep(x[late])
        phi[late] = (t_out - 0.5 * ramp_in) + ramp_out * (x[late] - _smootherstep_integral(x[late]))
    rate[t >= total_motion] = 0.0
    phi = np.clip(phi, 0.0, D)
    pos = spline(phi)
    vel = dspline(phi) * rate[:, None]
    q = slerp_quaternions(s_nodes, quats, phi) if quats is not None else None
    return Trajectory(t=t, pos=pos, vel=vel, quat=q, dt=dt, motion_end=total_motion)
