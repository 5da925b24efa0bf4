"""``reports/bench/README.md``: the benchmarks' figures in words, rebuilt by each benchmark.

Built from whichever of ``fit.json`` and ``sim.json`` lie in the folder, so running one
benchmark keeps the other's section.
"""

from __future__ import annotations

import json
from pathlib import Path

from experiments.running.files import write_text_atomically


def _em_text(report: dict) -> str:
    """How the benchmark's EM stopped: the defaults' tolerance, or (older reports) a bound."""
    if "tol" in report:
        return (f"the EM stopping at tol {report['tol']} or {report['max_iter']} M-steps; the "
                f"pinned and dense fits {report['dense_max_iter']} M-steps")  # fmt: skip
    return f"at most {report['max_iter']} EM iterations"


def _ms(seconds: float | None) -> str:
    return "" if seconds is None else f"{1e3 * seconds:.2f}"


def _ratio(value: float | None) -> str:
    return "" if value is None else f"{value:.3f}"


def _fit_section(report: dict) -> str:
    lines = [
        "## `python -m experiments.bench fit`",
        "",
        f"`{report.get('provenance', {}).get('command', 'python -m experiments.bench fit')}`: "
        "every weighting fitted to "
        f"each of {len(report['shapes'])} LASA shapes (7 demonstrations of 1000 samples, "
        f"{report['n_nodes']} nodes, {_em_text(report)}), then one "
        "reproduction from the paper's constraints; the minimum of the repeats per shape, then "
        "the median over the shapes, on one core. `target` is the issue's limit on fit + "
        "reproduce; `dense` is the same fit by the dense reference formulation "
        "(`mcelmap.reference`).",
        "",
        "| weighting | fit (ms) | reproduce (ms) | fit + reproduce (ms) | target (ms) | met | "
        "dense fit (ms) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, entry in report["weightings"].items():
        total = entry["fit_reproduce_seconds"]["median"]
        target = report["targets_seconds"].get(name)
        met = "" if target is None else ("yes" if total <= target else "no")
        dense = entry.get("dense_seconds", {}).get("median")
        lines.append(
            f"| {name} | {_ms(entry['fit_seconds']['median'])} | "
            f"{_ms(entry['reproduce_seconds']['median'])} | {_ms(total)} | {_ms(target)} | "
            f"{met} | {_ms(dense)} |"
        )
    growth = report.get("growth")
    if growth:
        slopes = ", ".join(f"{k}: {growth[f'slope_{k}']:.2f}" for k in ("N", "T", "M"))
        lines += ["", f"Growth of the `{growth['weighting']}` fit time (log-log slope against "
                  f"the number of demonstrations N, samples per demonstration T and nodes M): "
                  f"{slopes}."]  # fmt: skip
    tuners = report.get("tuners")
    if tuners:
        shapes = ", ".join(report["tuner_shapes"])
        lines += ["", "The tuner's cost per fit (`mcelmap.tuner`, each baseline under its plain "
                  f"name against `<name>/default`, one fit on each of {shapes}, "
                  "median seconds): a tuned fit runs its grid's fit settings once per fold "
                  "(at most 4 folds), then the chosen one.", "",
                  "| method | tuned (s) | untuned (s) | ratio | fits per tuning |",
                  "|---|---|---|---|---|"]  # fmt: skip
        lines += [f"| {name} | {e['tuned_seconds']['median']:.3f} | "
                  f"{e['untuned_seconds']['median']:.4f} | {e['ratio']:.0f} | "
                  f"{e['fits_per_tuning']} |" for name, e in tuners.items()]  # fmt: skip
    return "\n".join(lines)


def _sim_section(report: dict) -> str:
    episode = report["episode"]
    lines = [
        "## `python -m experiments.bench sim`",
        "",
        f"`{report.get('provenance', {}).get('command', 'python -m experiments.bench sim')}`: "
        "one RAIL "
        f"{episode['skill']} episode (user {episode['user']}, demonstration {episode['index']}, "
        f"{episode['mode']} mode) on one core. Real-time factor = simulated time / wall time "
        f"(target {report['target_rtf']:g}); per-step costs in microseconds; `of physics`: the "
        "loop's real-time factor over that of the physics alone (below).",
        "",
        "| IK period (steps) | IK rate (Hz) | real-time factor (loop) | (episode) | IK per solve "
        "(us) | physics per step (us) | monitors per step (us) | of physics | tracking RMS (mm) "
        "| success |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in report["rows"]:
        default = " (default)" if row["ik_period"] == report["default_ik_period"] else ""
        lines.append(
            f"| {row['ik_period']}{default} | {row['ik_rate_hz']:g} | {row['rtf_loop']:.1f} | "
            f"{row['rtf_episode']:.1f} | {1e6 * row['ik_per_solve_s']:.0f} | "
            f"{1e6 * row['physics_per_step_s']:.1f} | {1e6 * row['monitors_per_step_s']:.1f} | "
            f"{_ratio(row.get('loop_over_physics_only'))} | {1e3 * row['tracking_rms_m']:.2f} | "
            f"{row['success']} |"
        )
    physics = report.get("physics_only")  # absent from a sim.json of before it was measured
    if physics:
        lines += [
            "",
            f"Physics only: the default episode's {physics['steps']} steps from its start state, "
            "its servo targets replayed through `mj_step` alone (ending in the episode's final "
            f"state): {1e6 * physics['per_step_s']:.1f} us per step, {physics['rtf']:.1f}x real "
            "time.",
        ]
    return "\n".join(lines)


def write_readme(folder: Path) -> Path:
    """Write ``folder/README.md`` from the benchmark JSON files in ``folder``."""
    sections = []
    for name, section in (("fit.json", _fit_section), ("sim.json", _sim_section)):
        path = folder / name
        if path.exists():
            report = json.loads(path.read_text())
            machine = report.get("machine", {})
            sections.append(section(report) + f"\n\nMachine: {machine}; full figures in "
                            f"[`{name}`]({name}).")  # fmt: skip
    text = (
        "# Benchmarks\n\nRebuilt by `python -m experiments.bench fit` and `... sim` (each "
        "rewrites its JSON and this file). Timings are per core (one core, one BLAS thread), "
        "the best of a few repeats, so that a shared machine's noise stays out.\n\n"
        + "\n\n".join(sections)
        + "\n"
    )
    readme = folder / "README.md"
    write_text_atomically(readme, text)
    return readme
