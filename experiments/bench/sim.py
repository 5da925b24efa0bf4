"""``python -m experiments.bench sim``: the real-time factor of a dynamic press episode.

Measured in one run, on one core (the dispatcher pins it), without logging
(``EpisodeConfig(record=False)``, no recorder): a RAIL pressing demonstration tracked in
dynamic mode (servos and physics at 2 ms) in the button scene, for the default IK period
and, for comparison, the IK solved every control step (500 Hz) and every second step.
Each figure is the minimum over ``--repeats`` runs of the same episode:

* real-time factor = simulated tracking time / wall time of the tracking loop, and of
  the whole episode (scene and IK model compilation, start IK and settling included);
* per control step: the IK (one mink QP per IK period, interpolated in between), the
  physics (one ``mj_step``) and the monitors (contacts, task scores, checks); and the
  IK's cost per solve;
* the physics alone: the same scene from the same start state (start IK, settle) for the
  same number of steps, only ``mj_step`` with the servo targets (``ctrl``) the default
  episode sent, replayed (its final state must equal the episode's, bit for bit: the same
  physics ran); its real-time factor, and the ratio of each episode's loop and whole-episode
  rates to it (1 would be an episode that costs no more than its physics).

Target: at least 10x real time with the default settings.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from dm_control import mjcf

from envs import EpisodeConfig, make_task, run_episode
from experiments.bench.report import write_readme
from experiments.data import rail as rail_data
from experiments.running.files import write_text_atomically
from experiments.running.provenance import provenance

#: The real-time factor a whole default episode must reach on one core (issue 13: 60x, at
#: unchanged tracking accuracy; it was 10x before).
TARGET_RTF = 60.0


@dataclass(frozen=True)
class Measurement:
    """Best of the repeats of one configuration; times in s."""

    ik_period: int
    sim_time: float
    loop_wall: float
    episode_wall: float
    ik_per_step: float
    physics_per_step: float
    monitors_per_step: float
    tracking_rms: float
    success: bool

    @property
    def rtf_loop(self) -> float:
        return self.sim_time / self.loop_wall

    @property
    def rtf_episode(self) -> float:
        return self.sim_time / self.episode_wall

    @property
    def ik_per_solve(self) -> float:
        return self.ik_per_step * self.ik_period


@dataclass(frozen=True)
class PhysicsOnly:
    """Best of the repeats of the physics alone: ``steps`` mj_step calls of ``dt``; times in
    s."""

    steps: int
    sim_time: float
    wall: float

    @property
    def per_step(self) -> float:
        return self.wall / self.steps

    @property
    def rtf(self) -> float:
        return self.sim_time / self.wall


def _pressing_demonstration(data_dir: Path | None, user: int, index: int):
    """(pos (T, 3) m, time (T,) s, obj (7,)) of one RAIL pressing demonstration."""
    demos = rail_data.load_skill(rail_data.find_or_download(data_dir), "PRESSING", users=[user])
    if not 0 <= index < len(demos):
        raise SystemExit(f"--index {index}: user {user} has {len(demos)} pressing demonstrations")
    demo = demos[index]
    return demo.pos, demo.time, demo.obj


def measure(pos, times, obj, ik_period: int, repeats: int) -> Measurement:
    """Run the dynamic press episode ``repeats`` times; keep the fastest loop."""
    config = EpisodeConfig(record=False, ik_period=ik_period)
    best = None
    for _ in range(repeats):
        start = time.perf_counter()
        result = run_episode("press", pos, obj, demo_times=times, config=config)
        episode_wall = time.perf_counter() - start
        if not result.completed:
            raise RuntimeError(f"the benchmark episode failed: {result.reason}")
        if best is None or result.wall_time < best.loop_wall:
            best = Measurement(
                ik_period=ik_period,
                sim_time=result.sim_time,
                loop_wall=result.wall_time,
                episode_wall=episode_wall,
                ik_per_step=result.timing.ik,
                physics_per_step=result.timing.physics,
                monitors_per_step=result.timing.monitors,
                tracking_rms=result.tracking_rms,
                success=result.success,
            )
    return best


def measure_physics_only(pos, times, obj, repeats: int) -> PhysicsOnly:
    """Replay the default dynamic press episode's ``ctrl`` through ``mj_step`` alone,
    ``repeats`` times from its start state; keep the fastest.

    Raises RuntimeError if a replay does not end in the episode's final state (qpos, qvel).
    """
    config = EpisodeConfig(record=False)
    ctrl, final = [], []

    def keep(t, model, data) -> None:
        ctrl.append(data.ctrl.copy())
        final[:] = [data.qpos.copy(), data.qvel.copy()]

    result = run_episode("press", pos, obj, demo_times=times, config=config, recorder=keep)
    if not result.completed:
        raise RuntimeError(f"the benchmark episode failed: {result.reason}")
    ctrl = np.array(ctrl)  # (steps, nu): the servo targets of each step
    task = make_task("press", obj, config=config)
    task.start_q, task.series_steps = result.start.q, len(ctrl)
    best = np.inf
    for _ in range(repeats):
        physics = mjcf.Physics.from_mjcf_model(task.root_entity.mjcf_model)
        task.initialize_episode(physics, np.random.RandomState(0))  # start pose, settled
        model, data = physics.model.ptr, physics.data.ptr
        start = time.perf_counter()
        for step_ctrl in ctrl:
            data.ctrl[:] = step_ctrl
            mujoco.mj_step(model, data)
        best = min(best, time.perf_counter() - start)
        if not (np.array_equal(data.qpos, final[0]) and np.array_equal(data.qvel, final[1])):
            raise RuntimeError("the replayed physics did not end in the episode's final state")
    return PhysicsOnly(steps=len(ctrl), sim_time=len(ctrl) * config.dt, wall=best)


def print_report(rows: list[Measurement], default_period: int, physics: PhysicsOnly) -> None:
    print(
        f"\nDynamic press episode ({rows[0].sim_time:.2f} s simulated, 2 ms steps), "
        "best of the repeats, one core"
    )
    print(
        f"{'IK rate':>10} {'RTF loop':>9} {'RTF all':>8} {'IK/solve':>9} {'IK/step':>8} "
        f"{'physics':>8} {'monitors':>9} {'loop/phys':>10} {'rms mm':>7} {'pressed':>8}"
    )
    for m in rows:
        rate = 1.0 / (m.ik_period * EpisodeConfig().dt)
        label = f"{rate:.0f} Hz" + ("*" if m.ik_period == default_period else "")
        print(
            f"{label:>10} {m.rtf_loop:>8.1f}x {m.rtf_episode:>7.1f}x "
            f"{m.ik_per_solve * 1e6:>7.0f}us {m.ik_per_step * 1e6:>6.0f}us "
            f"{m.physics_per_step * 1e6:>6.1f}us {m.monitors_per_step * 1e6:>7.1f}us "
            f"{m.rtf_loop / physics.rtf:>10.3f} "
            f"{m.tracking_rms * 1e3:>7.3f} {'yes' if m.success else 'no':>8}"
        )
    default = next(m for m in rows if m.ik_period == default_period)
    verdict = "met" if default.rtf_episode >= TARGET_RTF else "NOT met"
    print(
        f"* default (IK every {default_period} control steps): {default.rtf_episode:.1f}x real "
        f"time for the whole episode, target {TARGET_RTF:.0f}x {verdict}"
    )
    print(
        f"Physics only (the default episode's {physics.steps} steps, its ctrl replayed through "
        f"mj_step): {physics.per_step * 1e6:.1f}us per step, {physics.rtf:.1f}x real time; "
        f"the default episode runs at {default.rtf_loop / physics.rtf:.3f} of that rate "
        f"(loop), {default.rtf_episode / physics.rtf:.3f} (whole episode)"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.bench sim", description=__doc__)
    rail_data.add_data_dir_argument(parser)
    parser.add_argument("--user", type=int, default=1, help="RAIL user (default 1)")
    parser.add_argument("--index", type=int, default=0, help="demonstration index (default 0)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per setting (min taken)")
    parser.add_argument("--out", type=Path, default=Path("reports/bench/sim.json"))
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    try:
        pos, times, obj = _pressing_demonstration(args.data_dir, args.user, args.index)
    except rail_data.RailDataError as exc:
        parser.exit(1, f"error: {exc}\n")
    default_period = EpisodeConfig().ik_period
    periods = sorted({1, 2, default_period})
    run_episode("press", pos, obj, demo_times=times, config=EpisodeConfig(record=False))  # warm-up
    rows = [measure(pos, times, obj, period, args.repeats) for period in periods]
    physics = measure_physics_only(pos, times, obj, args.repeats)
    print_report(rows, default_period, physics)
    report = {
        "machine": {
            "python": platform.python_version(),
            "processor": platform.machine(),
            "cores_used": len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity")
            else None,
        },
        "episode": {"skill": "PRESSING", "user": args.user, "index": args.index, "mode": "dynamic"},
        "target_rtf": TARGET_RTF,
        "default_ik_period": default_period,
        "physics_only": {
            "steps": physics.steps,
            "sim_time_s": physics.sim_time,
            "wall_s": physics.wall,
            "per_step_s": physics.per_step,
            "rtf": physics.rtf,
        },
        "rows": [
            {
                "ik_period": m.ik_period,
                "ik_rate_hz": 1.0 / (m.ik_period * EpisodeConfig().dt),
                "sim_time_s": m.sim_time,
                "rtf_loop": m.rtf_loop,
                "rtf_episode": m.rtf_episode,
                "ik_per_solve_s": m.ik_per_solve,
                "ik_per_step_s": m.ik_per_step,
                "physics_per_step_s": m.physics_per_step,
                "monitors_per_step_s": m.monitors_per_step,
                "loop_over_physics_only": m.rtf_loop / physics.rtf,
                "episode_over_physics_only": m.rtf_episode / physics.rtf,
                "tracking_rms_m": m.tracking_rms,
                "success": m.success,
            }
            for m in rows
        ],
    }
    report["provenance"] = provenance("bench", ["sim", *(argv or [])])
    write_text_atomically(args.out, json.dumps(report, indent=2))
    print(f"\nwrote {args.out} and {write_readme(args.out.parent)}")
    return 0
