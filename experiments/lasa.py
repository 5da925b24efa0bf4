"""The paper's LASA experiment: every method on the 25 LASA shapes, in two protocols.

``python -m experiments.lasa [--protocol {paper,per-demo}] [--shapes ...] [--methods ...]
[--out reports/lasa] [--jobs N] [--quick]``
``python -m experiments.lasa mccb-check [--mccb-dir DIR] [--shapes ...] [--out reports/lasa]``
``python -m experiments.lasa report [--out reports/lasa]``  (rebuild README.md from the CSVs)

The full run (every shape and method) writes to ``reports/lasa``; ``--quick``, ``--shapes``
or ``--methods`` write to a run folder under ``runs/lasa/`` unless ``--out`` says where.

For each shape (7 demonstrations of 1000 points, mm) every method is fitted once to all seven
demonstrations and reproduces the shape with 100 nodes. The ``--protocol`` says from where
and against what:

* ``paper`` (the default): one reproduction, the initial node at the mean of the
  demonstrations' starts and the final node at the first demonstration's end (as the paper's
  code does); each metric is computed between that reproduction and every demonstration and
  averaged over the seven.
* ``per-demo`` (MCCB's protocol): the fitted model reproduces seven times, reproduction i
  pinned to demonstration i's first and last sample and scored against demonstration i
  alone; each metric is the mean over i.

Jerk is of a reproduction alone (averaged over the reproductions), taken as uniform in time
over a duration of 1. See :mod:`mcelmap.metrics` for the formulas.

``mccb-check`` compares our MCCB with the numbers MCCB's authors published, in their own
protocol and on their own preprocessed demonstrations (7 x 100 samples per shape): our
``mccb`` is fitted to those seven, reproduces each from its own first and last sample and is
scored against it (SSE, DTW, discrete Fréchet); their values are the ``optimal weighting``
rows of ``lasa_metrics.csv``. The reference directory is ``--mccb-dir``, else
``$MCELMAP_MCCB_DIR``, else ``../shared/data/mccb`` relative to the current directory.

Layout of ``--out`` (one sub-folder per part, so a run of one part keeps the others):
``<protocol>/results.csv`` (one row per shape, method and code version, appended as each
shape finishes; a rerun skips what the same code finished, ``--force`` reruns it),
``<protocol>/boxplots.png``, ``<protocol>/shapes.png``, ``<protocol>/run.json``;
``mccb-check/results.csv`` (one row per shape, demonstration and source),
``mccb-check/ratios.png``, ``mccb-check/run.json``; and ``README.md``, rebuilt after every
run from whichever of the parts exist.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from experiments.cli import HelpFormatter, expect_truncated_em, parse_names
from experiments.data import mccb_reference
from experiments.reporting.fit_summary import FIT_COLUMNS, fit_summary
from experiments.reporting.lasa import MCCB_CHECK_DIR, plot_protocol, plot_ratios, write_index
from experiments.running.code_version import code_version
from experiments.running.executor import (
    INTERRUPT_EXIT_STATUS,
    Interrupted,
    run_tasks,
    single_blas_thread,
)
from experiments.running.files import write_csv_atomically
from experiments.running.outputs import OutputError, check_output_dir, run_folder
from experiments.running.provenance import command_line, write_run_info
from experiments.running.results import ResultsTable
from mcelmap import Constraint
from mcelmap.baselines import ALL_METHODS, PathMethod, is_plugin, make_method
from mcelmap.errors import ConfigurationError
from mcelmap.lasa import PAPER_SHAPES, load_shape, own_end_constraints, paper_constraints
from mcelmap.metrics import angular_similarity, dtw, frechet, jerk, sse, swept_area

log = logging.getLogger(__name__)

N_NODES = 100
QUICK_SHAPES = ("NShape", "GShape", "Sine")
PROTOCOLS = ("paper", "per-demo")
PAIR_METRICS = {
    "frechet": frechet,
    "sse": sse,
    "angular": angular_similarity,
    "dtw": dtw,
    "swept_area": swept_area,
}
METRICS = (*PAIR_METRICS, "jerk")
#: ``fit_seconds``: the fit alone; ``reproduce_seconds``: all the row's reproductions (1 or
#: 7); ``node_x``/``node_y``: the reproduction (per-demo: the one of demonstration 1).
COLUMNS = (
    "protocol", "shape", "method", "code_version", *METRICS, "fit_seconds", "reproduce_seconds",
    "n_paths",
    *FIT_COLUMNS, "n_iter", "converged", "error", *(f"node_{k}" for k in ("x", "y")),
)  # fmt: skip

#: The MCCB check's metrics: ours (``mcelmap.metrics``) -> the published file's name.
CHECK_METRICS = {"sse": ("SSE", sse), "dtw": ("DTWD", dtw), "frechet": ("FD", frechet)}
CHECK_COLUMNS = (
    "shape", "demo", "source", *CHECK_METRICS, "w_pos", "w_grad", "w_lap", "fit_seconds",
    "error",
)  # fmt: skip


class UsageError(Exception):
    """Bad command-line input: reported as one line, exit status 2."""


# --------------------------------------------------------------------------------------------
# The two protocols


def protocol_cases(
    demos: Sequence[np.ndarray], protocol: str
) -> list[tuple[list[Constraint], list[np.ndarray]]]:
    """The reproductions a protocol asks for: (constraints, the demonstrations to score the
    reproduction against) per reproduction."""
    if protocol == "paper":
        return [(paper_constraints(list(demos)), list(demos))]
    if protocol == "per-demo":
        return [(own_end_constraints(demo), [demo]) for demo in demos]
    raise ValueError(f"unknown protocol {protocol!r}; choose from {', '.join(PROTOCOLS)}")


def reproduce_and_score(
    model: PathMethod, demos: Sequence[np.ndarray], protocol: str
) -> tuple[dict[str, float], list[np.ndarray], float]:
    """Reproduce with the fitted ``model`` as ``protocol`` says and score: (metrics, the
    reproductions, seconds spent reproducing). Each pair metric is the mean over the
    reproductions of its mean over that reproduction's demonstrations."""
    paths, per_path = [], []
    seconds = 0.0
    for constraints, references in protocol_cases(demos, protocol):
        start = time.perf_counter()
        path = model.reproduce(constraints)
        seconds += time.perf_counter() - start
        values = {
            m: np.mean([fn(path, ref) for ref in references]) for m, fn in PAIR_METRICS.items()
        }
        values["jerk"] = jerk(path)
        paths.append(path)
        per_path.append(values)
    scores = {m: float(np.mean([v[m] for v in per_path])) for m in METRICS}
    return scores, paths, seconds


def run_shape(shape: str, methods: tuple[str, ...], protocol: str = "paper") -> list[dict]:
    """Fit and score every method on one shape; one row per method (errors recorded)."""
    demos = load_shape(shape)
    rows = []
    for name in methods:
        row: dict = {"protocol": protocol, "shape": shape, "method": name, "error": ""}
        try:
            start = time.perf_counter()
            model = make_method(name, n_nodes=N_NODES).fit(demos)
            row["fit_seconds"] = time.perf_counter() - start
            scores, paths, row["reproduce_seconds"] = reproduce_and_score(model, demos, protocol)
        except Exception as exc:  # a failing method is a result of the experiment
            log.warning("%s on %s (%s) failed: %s", name, shape, protocol, exc)
            row["error"] = f"{type(exc).__name__}: {exc}"
            rows.append(row)
            continue
        row.update(scores)
        row["n_paths"] = len(paths)
        row.update(fit_summary(model))
        row["n_iter"] = getattr(model, "n_iter_", "")
        row["converged"] = getattr(model, "converged_", "")
        # The path itself, so the figures can be redrawn from the CSV alone.
        row["node_x"] = " ".join(f"{v:.6g}" for v in paths[0][:, 0])
        row["node_y"] = " ".join(f"{v:.6g}" for v in paths[0][:, 1])
        rows.append(row)
    return rows


def method_settings(name: str) -> dict:
    """What ``make_method(name)`` builds, for the report: the class, and for the classes that
    have them the ``weighting``/``coordinate_scale``/``weights`` settings."""
    model = make_method(name, n_nodes=N_NODES)
    settings = {
        key: getattr(model, key)
        for key in ("weighting", "coordinate_scale", "weights")
        if isinstance(getattr(model, key, None), str)
    }
    details = ", ".join(f"{k}={v}" for k, v in settings.items())
    settings["description"] = type(model).__name__ + (f"({details})" if details else "")
    return settings



#: The columns that identify a row of a protocol's results.csv.
KEY_COLUMNS = ("protocol", "shape", "method", "code_version")


def _shape_task(task: tuple[str, tuple[str, ...], str]) -> list[dict]:
    shape, methods, protocol = task
    version = code_version()
    return [{**row, "code_version": version} for row in run_shape(shape, methods, protocol)]


def parse_methods(text: str) -> tuple[str, ...]:
    """``--methods``: names of :data:`ALL_METHODS` or plug-ins (``package.module:ClassName``,
    checked by importing them); anything else exits with one line."""
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    plugins = [n for n in names if n not in ALL_METHODS and is_plugin(n)]
    for name in plugins:
        try:
            make_method(name, n_nodes=N_NODES)
        except ConfigurationError as exc:
            raise UsageError(f"--methods: {exc}") from None
    builtin = ",".join(n for n in names if n not in plugins)
    valid = parse_names(builtin, ALL_METHODS, "--methods") if builtin else ()
    return tuple(n for n in names if n in plugins or n in valid)


def default_out(args: argparse.Namespace, part: str) -> Path:
    """``reports/lasa`` for the full run of ``part`` (every shape and method), else a run
    folder named after the options."""
    if not (args.quick or args.shapes or getattr(args, "methods", None)):
        return Path("reports/lasa")
    described = " ".join(
        f"{k}={v}"
        for k, v in (("shapes", args.shapes), ("methods", getattr(args, "methods", None)))
        if v
    )
    return run_folder("lasa", f"{part} {described}{' quick' * args.quick}")


def run_experiment(args: argparse.Namespace) -> int:
    """Run the shapes and methods whose rows are not yet in ``<out>/<protocol>/results.csv``
    (same code; ``--force`` reruns them), then rebuild the figures and README from every row
    of the current code there."""
    shapes = QUICK_SHAPES if args.quick else PAPER_SHAPES
    if args.shapes:
        shapes = parse_names(args.shapes, PAPER_SHAPES, "--shapes")
    methods = parse_methods(args.methods) if args.methods else ALL_METHODS
    methods = tuple(dict.fromkeys(methods))
    folder = args.out / args.protocol
    # A shape whose worker crashed is rerun on resume (its rows say "crashed: ...").
    table = ResultsTable(
        folder / "results.csv",
        COLUMNS,
        KEY_COLUMNS,
        is_crash=lambda row: row.get("error", "").startswith("crashed:"),
    )
    version = code_version()
    tasks = []
    for shape in shapes:
        todo = tuple(
            m for m in methods if args.force or not table.done((args.protocol, shape, m, version))
        )
        if todo:
            tasks.append((shape, todo, args.protocol))
    skipped = len(shapes) * len(methods) - sum(len(t[1]) for t in tasks)
    if skipped:
        log.warning(
            "%d of %d results are already in %s (same code, %s): skipped (--force reruns them)",
            skipped,
            len(shapes) * len(methods),
            table.path,
            version,
        )
    failures: list[dict] = []

    def finished(_index: int, shape_rows: list[dict]) -> None:
        for row in shape_rows:
            table.add(row)
        failures.extend(r for r in shape_rows if r["error"])

    def crashed(index: int, reason: str) -> None:
        shape, todo, protocol = tasks[index]
        for method in todo:
            row = {
                "protocol": protocol,
                "shape": shape,
                "method": method,
                "code_version": version,
                "error": f"crashed: {reason}",
            }
            failures.append(table.add(row))

    order = {s: i for i, s in enumerate(PAPER_SHAPES)}
    ranks = {m: i for i, m in enumerate(ALL_METHODS)}

    def row_order(row: dict) -> tuple:
        return (
            row["code_version"] != version,
            order.get(row["shape"], len(order)),
            ranks.get(row["method"], len(ranks)),
            row["code_version"],
        )

    started = time.perf_counter()
    folder.mkdir(parents=True, exist_ok=True)
    try:
        with table:
            run_tasks(
                _shape_task,
                tasks,
                args.jobs,
                finished,
                crashed,
                desc=f"LASA shapes ({args.protocol})",
            )
    except Interrupted as stop:
        table.save(row_order)
        print(
            f"interrupted ({stop.signal_name}): {stop.finished} of {stop.total} shapes kept in "
            f"{table.path}; the report was not rebuilt. Resume with:\n  "
            + command_line("lasa", [*args.argv, "--out", str(args.out)]),
            file=sys.stderr,
        )
        return INTERRUPT_EXIT_STATUS
    if args.drop_other_versions:
        dropped = table.drop_other_versions(version)
        log.warning("dropped %d rows of other code versions from %s", dropped, table.path)
    table.save(row_order)
    elapsed = time.perf_counter() - started
    rows = sorted((r for r in table.rows if r["code_version"] == version), key=row_order)
    all_shapes = tuple(s for s in PAPER_SHAPES if any(r["shape"] == s for r in rows))
    present = list(dict.fromkeys(r["method"] for r in rows))
    all_methods = (*(m for m in ALL_METHODS if m in present),
                   *(m for m in present if m not in ALL_METHODS))  # plug-ins last  # fmt: skip
    plot_protocol(rows, all_shapes, all_methods, folder, args.protocol)
    write_run_info(
        folder,
        "lasa",
        args.argv,
        protocol=args.protocol,
        elapsed_seconds=round(elapsed, 1),
        jobs=args.jobs,
        shapes=list(all_shapes),
        methods=list(all_methods),
        ran=sum(len(t[1]) for t in tasks),
        other_versions=len(table.rows) - len(rows),
        method_settings={m: method_settings(m) for m in all_methods},
    )
    readme = write_index(args.out)
    for r in failures:
        print(f"FAILED {r['method']} on {r['shape']}: {r['error']}", file=sys.stderr)
    print(
        f"{sum(len(t[1]) for t in tasks)} results ({args.protocol} protocol) in {elapsed:.1f} s "
        f"with {args.jobs} processes, {skipped} already done; wrote {folder}/ and {readme}"
    )
    return 1 if failures else 0


# --------------------------------------------------------------------------------------------
# Our MCCB against MCCB's published numbers


def mccb_variants(seed: int) -> dict[str, PathMethod]:
    """Our MCCB as every experiment runs it (``ours``), and the same with its preprocessing
    off (``ours/no-preprocessing``: no DTW alignment, no smoothing), since the reference
    demonstrations are already aligned and smoothed and ``ours`` does both again."""
    from mcelmap.baselines.mccb import MCCB

    return {
        "ours": make_method("mccb", n_nodes=N_NODES, seed=seed),
        "ours/no-preprocessing": MCCB(
            n_nodes=N_NODES, time_alignment=False, smoothing_span=1, seed=seed
        ),
    }


def mccb_check_shape(reference: mccb_reference.ShapeReference, seed: int = 0) -> list[dict]:
    """Rows (one per demonstration and source) of the MCCB check of one shape: the published
    values, ours recomputed on their reproductions, and our MCCB variants' scores."""
    demos = reference.demos
    rows = []

    def add(source, demo_index, values, weights=None, seconds=None, error=""):
        row = {"shape": reference.name, "demo": demo_index + 1, "source": source, "error": error}
        row.update(values)
        if weights is not None:
            row["w_pos"], row["w_grad"], row["w_lap"] = (float(w) for w in weights)
        if seconds is not None:
            row["fit_seconds"] = seconds
        rows.append(row)

    for i, demo in enumerate(demos):
        published = {}
        for ours_name, (their_name, _) in CHECK_METRICS.items():
            if their_name in reference.published:
                published[ours_name] = float(reference.published[their_name][i])
        add("published", i, published, reference.weights)
        theirs = reference.reproductions[i]
        add(
            "published/recomputed", i, {m: fn(theirs, demo) for m, (_, fn) in CHECK_METRICS.items()}
        )
    for source, model in mccb_variants(seed).items():
        try:
            start = time.perf_counter()
            model.fit(list(demos))
            seconds = time.perf_counter() - start
            paths = [model.reproduce(own_end_constraints(demo)) for demo in demos]
        except Exception as exc:  # recorded, like the experiment's failures
            log.warning("%s on %s failed: %s", source, reference.name, exc)
            for i in range(len(demos)):
                add(source, i, {}, error=f"{type(exc).__name__}: {exc}")
            continue
        for i, (path, demo) in enumerate(zip(paths, demos, strict=True)):
            values = {m: fn(path, demo) for m, (_, fn) in CHECK_METRICS.items()}
            add(source, i, values, model.weights_, seconds)
    return rows


def run_mccb_check(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.lasa mccb-check",
        formatter_class=HelpFormatter,
        description="Our MCCB against the LASA numbers MCCB's authors published, in their "
        "protocol (each preprocessed demonstration reproduced from its own ends).",
    )
    parser.add_argument(
        "--mccb-dir",
        type=Path,
        help=f"MCCB's published results (default ${mccb_reference.ENV_VAR}, else "
        f"{mccb_reference.DEFAULT_DIR} relative to the current directory)",
    )
    parser.add_argument("--shapes", help="comma-separated LASA shapes (default: the paper's 25)")
    parser.add_argument("--out", type=Path,
                        help="output directory (default reports/lasa for all shapes, else a run "
                        "folder under runs/lasa/)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of our MCCB's mixture initialisation")  # fmt: skip
    parser.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK_SHAPES)}")
    args = parser.parse_args(argv)
    shapes = QUICK_SHAPES if args.quick else PAPER_SHAPES
    if args.shapes:
        shapes = parse_names(args.shapes, PAPER_SHAPES, "--shapes")
    if not 0 <= args.seed < 2**32:
        raise UsageError(f"--seed must be in 0..{2**32 - 1}, got {args.seed}")
    args.out = args.out or default_out(args, "mccb-check")
    _check_out(args.out)
    try:
        directory = mccb_reference.resolve_reference_dir(args.mccb_dir)
        references = mccb_reference.load_reference(directory, shapes)
    except mccb_reference.ReferenceNotFoundError as exc:
        raise UsageError(str(exc)) from exc
    folder = args.out / MCCB_CHECK_DIR
    folder.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    rows = []
    for shape in tqdm(shapes, desc="MCCB check", file=sys.stderr):
        rows.extend(mccb_check_shape(references[shape], args.seed))
    elapsed = time.perf_counter() - started
    write_csv_atomically(folder / "results.csv", CHECK_COLUMNS, rows)
    plot_ratios(rows, folder / "ratios.png")
    write_run_info(folder, "lasa", ["mccb-check", *argv], reference_dir=str(directory),
                   seed=args.seed, elapsed_seconds=round(elapsed, 1),
                   shapes=list(shapes))  # fmt: skip
    readme = write_index(args.out)
    failures = sorted({(r["source"], r["shape"], r["error"]) for r in rows if r["error"]})
    for source, shape, error in failures:
        print(f"FAILED {source} on {shape}: {error}", file=sys.stderr)
    print(f"MCCB check of {len(shapes)} shapes against {directory} in {elapsed:.1f} s; wrote "
          f"{folder}/ and {readme}")  # fmt: skip
    return 1 if failures else 0


# --------------------------------------------------------------------------------------------
# Command line


def run_report(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.lasa report",
        formatter_class=HelpFormatter,
        description="Rebuild OUT/README.md from OUT/{paper,per-demo,mccb-check}/results.csv.",
    )
    parser.add_argument("--out", type=Path, default=Path("reports/lasa"))
    args = parser.parse_args(argv)
    try:
        print(f"wrote {write_index(args.out)}")
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from exc
    return 0


def _check_out(out: Path) -> None:
    try:
        check_output_dir(out, "--out")
    except OutputError as exc:
        raise UsageError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.lasa",
        description=__doc__,
        formatter_class=HelpFormatter,
    )
    parser.add_argument(
        "--protocol",
        choices=PROTOCOLS,
        default="paper",
        help="paper: one reproduction from the mean start to the first demonstration's end, "
        "scored against all seven; per-demo: each demonstration reproduced from its own ends, "
        "scored against itself",
    )
    parser.add_argument("--shapes", help="comma-separated LASA shapes (default: the paper's 25)")
    parser.add_argument(
        "--methods", help=f"comma-separated methods (default: {', '.join(ALL_METHODS)})"
    )
    parser.add_argument("--out", type=Path,
                        help="output directory (default reports/lasa for every shape and method, "
                        "else a run folder under runs/lasa/ named after the options)")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="processes")
    parser.add_argument("--quick", action="store_true",
                        help=f"only {', '.join(QUICK_SHAPES)} (for CI)")  # fmt: skip
    parser.add_argument(
        "--force", action="store_true", help="rerun results already in results.csv (default: skip)"
    )
    parser.add_argument("--drop-other-versions", action="store_true",
                        help="after the run, remove from results.csv the rows of other code "
                        "versions (kept otherwise)")  # fmt: skip
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    expect_truncated_em()
    single_blas_thread()
    try:
        try:
            if argv[:1] == ["mccb-check"]:
                return run_mccb_check(argv[1:])
            if argv[:1] == ["report"]:
                return run_report(argv[1:])
            args = build_parser().parse_args(argv)
            if args.jobs < 1:
                raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
            args.argv = argv
            args.out = args.out or default_out(args, args.protocol)
            _check_out(args.out)
            return run_experiment(args)
        except SystemExit as exc:
            # parse_names exits with its message: report it as the one-line usage error it is.
            if isinstance(exc.code, str):
                raise UsageError(exc.code.removeprefix("error: ")) from None
            raise
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
