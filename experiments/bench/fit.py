"""``python -m experiments.bench fit``: the cost of one MC-Elmap fit, fast and dense.

Measured in one run, on one core:

* every weighting on each of the paper's 25 LASA shapes (7 demos of 1000 points, 100 nodes,
  at most 10 EM iterations), as a user calls it: ``fit(demos)``, then ``reproduce`` with the
  paper's start and end pins; the seconds of the fit, of the reproduction and of both per
  shape are each the minimum of ``--repeats`` runs; the table gives the median, min and max
  over the shapes of fit + reproduce, and the medians of each part;
* for the weightings the dense reference implements, the fit with the pins inside it (the
  problem :mod:`mcelmap.reference` solves: dense K, W and operators, one clarabel QP per
  M-step, SLSQP for alpha), once per shape, and the ratio of the medians; the largest
  difference between the two maps (relative to the demonstrations' extent) is reported too;
* growth with N (demos), T (samples per demo) and M (nodes) for a fixed weighting, with the
  slope of log(seconds) against log(N T) and log(M);
* the tuner's cost: each baseline tuned by :mod:`mcelmap.tuner` (its plain name) against the
  same method untuned (``<name>/default``), one fit each on ``--tuner-shapes`` LASA shapes:
  the median seconds of both, their ratio and the fits one tuning runs.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from experiments.bench.report import write_readme
from experiments.running.files import write_text_atomically
from experiments.running.provenance import provenance
from mcelmap import MCElmap, reference
from mcelmap.baselines import TUNED_METHODS, make_method
from mcelmap.demonstrations import resample
from mcelmap.lasa import PAPER_SHAPES, load_shape, paper_constraints

WEIGHTINGS = ("validated", "auto", "beta-only", "authors", "uniform", "cartesian")
DENSE_WEIGHTINGS = {"auto": "auto", "beta-only": "beta-only", "uniform": (1 / 3,) * 3,
                    "cartesian": (1.0, 0.0, 0.0)}  # fmt: skip
N_NODES = 100
MAX_ITER = 10
#: Targets (s) on the median fit + reproduce; None where none is set.
TARGETS = {"validated": 0.040, "auto": 0.050, "beta-only": 0.050, "authors": None,
           "uniform": 0.006, "cartesian": 0.006}  # fmt: skip
GROWTH = {
    "N": (1, 2, 5, 10, 20, 50),
    "T": (100, 300, 1000, 3000, 10000),
    "M": (50, 100, 200, 500, 1000, 2000),
}


def best_seconds(work: Callable[[], object], repeats: int) -> float:
    """Minimum wall time of ``repeats`` calls of ``work``."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return min(times)


def model(weighting: str, n_nodes: int = N_NODES) -> MCElmap:
    """The model a user fits: the EM's defaults (its tolerance and bound)."""
    # The dense reference implements the paper's as-printed coordinates.
    scale = "as-printed" if weighting in DENSE_WEIGHTINGS else "per-node"
    return MCElmap(n_nodes=n_nodes, weighting=weighting, coordinate_scale=scale)


def fast_fit(demos, weighting, n_nodes=N_NODES):
    """The fit with the pins inside it: the problem the dense reference solves, with its
    fixed MAX_ITER M-steps (no tolerance: the reference has none)."""
    scale = "as-printed" if weighting in DENSE_WEIGHTINGS else "per-node"
    fitted = MCElmap(n_nodes=n_nodes, weighting=weighting, coordinate_scale=scale,
                     max_iter=MAX_ITER, tol=0.0)  # fmt: skip
    return fitted.fit(demos, paper_constraints(demos))


def user_calls(demos, weighting) -> dict[str, Callable[[], object]]:
    """What a user calls, to time: ``fit(demos)``, ``reproduce(pins)`` of a fitted model, and
    both in a row."""
    cons = paper_constraints(demos)
    fitted = model(weighting).fit(demos)
    return {
        "fit": lambda: model(weighting).fit(demos),
        "reproduce": lambda: fitted.reproduce(cons),
        "fit_reproduce": lambda: model(weighting).fit(demos).reproduce(cons),
    }


def dense_fit(demos, weighting):
    cons = paper_constraints(demos)
    pinned = {(c.index % N_NODES, k): float(v) for c in cons for k, v in enumerate(c.point)}
    init = np.mean([resample(d, N_NODES) for d in demos], axis=0)
    return reference.fit(demos, N_NODES, DENSE_WEIGHTINGS[weighting], pinned, init, MAX_ITER)


def summary(seconds: list[float]) -> dict[str, float]:
    return {"median": float(np.median(seconds)), "min": min(seconds), "max": max(seconds)}


def bench_shapes(shapes, repeats: int, dense: bool) -> dict:
    results: dict[str, dict] = {}
    lasa = {name: load_shape(name) for name in shapes}
    for weighting in WEIGHTINGS:
        parts: dict[str, list[float]] = {"fit": [], "reproduce": [], "fit_reproduce": []}
        pinned, slow, deviation = [], [], []
        for name in tqdm(shapes, desc=f"fit {weighting}", leave=False):
            demos = lasa[name]
            for part, work in user_calls(demos, weighting).items():
                parts[part].append(best_seconds(work, repeats))
            if dense and weighting in DENSE_WEIGHTINGS:
                start = time.perf_counter()
                pinned_nodes = fast_fit(demos, weighting).nodes_
                pinned.append(time.perf_counter() - start)
                start = time.perf_counter()
                dense_nodes = dense_fit(demos, weighting)
                slow.append(time.perf_counter() - start)
                extent = float(np.ptp(np.vstack(demos), axis=0).max())
                deviation.append(float(np.abs(pinned_nodes - dense_nodes).max() / extent))
        entry = {f"{part}_seconds": summary(values) for part, values in parts.items()}
        entry["per_shape_fit_reproduce"] = dict(zip(shapes, parts["fit_reproduce"], strict=True))
        if slow:
            entry["pinned_fit_seconds"] = summary(pinned)
            entry["dense_seconds"] = summary(slow)
            entry["per_shape_dense"] = dict(zip(shapes, slow, strict=True))
            entry["dense_over_fast"] = entry["dense_seconds"]["median"] / np.median(pinned)
            entry["max_relative_map_difference"] = max(deviation)
        results[weighting] = entry
    return results


def synthetic_demos(n_demos: int, length: int) -> list[np.ndarray]:
    """``n_demos`` demonstrations of ``length`` samples from NShape: its 7 demos cycled,
    resampled, and (beyond the first 7) offset by a small seeded perturbation."""
    base = load_shape("NShape")
    rng = np.random.default_rng(n_demos * 100_003 + length)
    out = []
    for j in range(n_demos):
        demo = resample(base[j % len(base)], length)
        if j >= len(base):
            demo = demo + rng.normal(scale=1.0, size=2) * np.linspace(0, 1, length)[:, None]
        out.append(demo)
    return out


def bench_growth(weighting: str, repeats: int) -> dict:
    rows = {}
    cases = (
        [("N", n, synthetic_demos(n, 1000), N_NODES) for n in GROWTH["N"]]
        + [("T", t, synthetic_demos(7, t), N_NODES) for t in GROWTH["T"]]
        + [("M", m, synthetic_demos(7, 1000), m) for m in GROWTH["M"]]
    )
    for axis, value, demos, n_nodes in tqdm(cases, desc="growth", leave=False):
        seconds = best_seconds(lambda d=demos, m=n_nodes: fast_fit(d, weighting, m), repeats)
        rows.setdefault(axis, []).append(
            {axis: value, "N_T": len(demos) * len(demos[0]), "M": n_nodes, "seconds": seconds}
        )
    for axis, size_key in (("N", "N_T"), ("T", "N_T"), ("M", "M")):
        sizes = np.log([r[size_key] for r in rows[axis]])
        times = np.log([r["seconds"] for r in rows[axis]])
        rows[f"slope_{axis}"] = float(np.polyfit(sizes, times, 1)[0])
    rows["weighting"] = weighting
    return rows


#: The shapes the tuner's cost is measured on (a tuned MCCB fit takes seconds).
TUNER_SHAPES = ("Angle", "NShape", "Sshape", "GShape", "Worm")


def bench_tuners(shapes) -> dict:
    """Per tuned baseline: median seconds of one tuned and one untuned fit over ``shapes``,
    the ratio of the medians and the fits per tuning (the tuner's own count; 1 for an
    elastic map, whose candidates are scored on one pilot fit)."""
    results = {}
    for name in tqdm(TUNED_METHODS, desc="tuners", leave=False):
        tuned, untuned, fits = [], [], []
        for shape in shapes:
            demos = load_shape(shape)
            start = time.perf_counter()
            model = make_method(name, n_nodes=N_NODES).fit(demos)
            tuned.append(time.perf_counter() - start)
            # A map with tune_gain fits once (its pilot); its folds are batched solves.
            fits.append(model.tuning_.n_fits if hasattr(model, "tuning_") else 1)
            start = time.perf_counter()
            make_method(f"{name}/default", n_nodes=N_NODES).fit(demos)
            untuned.append(time.perf_counter() - start)
        results[name] = {"tuned_seconds": summary(tuned), "untuned_seconds": summary(untuned),
                         "ratio": float(np.median(tuned) / np.median(untuned)),
                         "fits_per_tuning": int(np.median(fits))}  # fmt: skip
    return results


def print_tuners(tuners: dict) -> None:
    print("\nThe tuner's cost: one fit on the LASA shapes (7 demos), seconds, median")
    print(f"{'method':<18} {'tuned':>8} {'untuned':>8} {'ratio':>7} {'fits':>5}")
    for name, entry in tuners.items():
        print(f"{name:<18} {entry['tuned_seconds']['median']:8.3f}"
              f" {entry['untuned_seconds']['median']:8.4f} {entry['ratio']:7.1f}"
              f" {entry['fits_per_tuning']:5d}")  # fmt: skip


def print_report(shapes_result: dict, growth: dict | None) -> None:
    print(
        f"\nfit(demos) then reproduce(pins) on the LASA shapes ({N_NODES} nodes, the EM's "
        f"defaults; the pinned and dense fits {MAX_ITER} M-steps), seconds; fit + reproduce: "
        f"median, min, max, target"
    )
    print(f"{'weighting':<10} {'fit':>8} {'repro':>8} {'f+r med':>8} {'min':>8} {'max':>8}"
          f" {'target':>7} {'pinned':>8} {'dense':>8} {'ratio':>7} {'max |dy|':>9}")  # fmt: skip
    for weighting, entry in shapes_result.items():
        both = entry["fit_reproduce_seconds"]
        target = TARGETS[weighting]
        line = (
            f"{weighting:<10} {entry['fit_seconds']['median']:8.4f}"
            f" {entry['reproduce_seconds']['median']:8.5f} {both['median']:8.4f}"
            f" {both['min']:8.4f} {both['max']:8.4f}"
            f" {'-' if target is None else f'{target:.3f}':>7}"
        )
        if "dense_seconds" in entry:
            line += f" {entry['pinned_fit_seconds']['median']:8.4f}"
            line += (
                f" {entry['dense_seconds']['median']:8.3f} {entry['dense_over_fast']:7.1f}"
                f" {entry['max_relative_map_difference']:9.1e}"
            )
        print(line)
    if growth is None:
        return
    print(f"\nGrowth ({growth['weighting']} weighting), seconds of one fit")
    for axis in ("N", "T", "M"):
        cells = "  ".join(f"{r[axis]}: {r['seconds']:.4f}" for r in growth[axis])
        print(f"{axis}: {cells}   slope {growth[f'slope_{axis}']:.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.bench fit", description=__doc__)
    parser.add_argument("--shapes", default=",".join(PAPER_SHAPES),
                        help="comma-separated LASA shapes (default: the paper's 25)")  # fmt: skip
    parser.add_argument("--repeats", type=int, default=5, help="runs per fast fit (min taken)")
    parser.add_argument("--no-dense", action="store_true", help="skip the dense reference")
    parser.add_argument("--no-growth", action="store_true", help="skip the N, T, M sweeps")
    parser.add_argument("--tuner-shapes", default=",".join(TUNER_SHAPES),
                        help="LASA shapes for the tuner's cost ('' to skip)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("reports/bench/fit.json"))
    args = parser.parse_args(argv)
    shapes = [s.strip() for s in args.shapes.split(",") if s.strip()]
    unknown = sorted(set(shapes) - set(PAPER_SHAPES))
    tuner_shapes = [s.strip() for s in args.tuner_shapes.split(",") if s.strip()]
    unknown += sorted(set(tuner_shapes) - set(PAPER_SHAPES))
    if unknown:
        parser.error(f"--shapes/--tuner-shapes: unknown LASA shapes {unknown}; choose from "
                     f"{PAPER_SHAPES}")  # fmt: skip
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")

    shapes_result = bench_shapes(shapes, args.repeats, dense=not args.no_dense)
    growth = None if args.no_growth else bench_growth("uniform", args.repeats)
    print_report(shapes_result, growth)
    tuners = bench_tuners(tuner_shapes) if tuner_shapes else None
    if tuners:
        print_tuners(tuners)
    report = {
        "machine": {
            "python": platform.python_version(),
            "processor": platform.machine(),
            "cores_used": 1,
        },  # fmt: skip
        "n_nodes": N_NODES,
        "max_iter": MCElmap().max_iter,
        "tol": MCElmap().tol,
        "dense_max_iter": MAX_ITER,
        "targets_seconds": TARGETS,
        "shapes": shapes,
        "weightings": shapes_result,
        "growth": growth,
        "tuner_shapes": tuner_shapes,
        "tuners": tuners,
    }
    report["provenance"] = provenance("bench", ["fit", *(argv or [])])
    write_text_atomically(args.out, json.dumps(report, indent=2))
    print(f"\nwrote {args.out} and {write_readme(args.out.parent)}")
    return 0
