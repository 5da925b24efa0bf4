"""The paper's LASA experiment: every method on the 25 LASA shapes, in two protocols.

``python -m experiments.lasa [--protocol {paper,per-demo}] [--shapes ...] [--methods ...]
[--out reports/lasa] [--jobs N] [--executor local|ray] [--quick]``
``python -m experiments.lasa mccb-check [--mccb-dir DIR] [--shapes ...] [--out reports/lasa]``
``python -m experiments.lasa smoothness [--shapes ...] [--out reports/lasa]``
``python -m experiments.lasa report [--out reports/lasa]``  (rebuild README.md from the CSVs)

The full run (every shape and method) writes to ``reports/lasa``; ``--quick``, ``--shapes``
or ``--methods`` write to a run folder under ``runs/lasa/`` unless ``--out`` says where.

The two protocols (``paper``, the default, and MCCB's ``per-demo``), the metrics and the
rows: :mod:`experiments.protocols.lasa`. The shapes run through the run layer
(:class:`experiments.running.run.Run`: skip what is done, crash rows, interrupts, versions) on
this machine's process pool or a Ray cluster (``--executor ray [--address HOST:PORT]``).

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
``mccb-check/ratios.png``, ``mccb-check/run.json``; ``smoothness/results.csv`` (one row per
shape, protocol and variant: :mod:`experiments.protocols.smoothness`), ``smoothness/front.png``,
``smoothness/run.json``; and ``README.md``, rebuilt after every run from whichever of the parts
exist.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from tqdm import tqdm

from experiments.cli import (
    HelpFormatter,
    UsageError,
    add_executor_arguments,
    executor_from_args,
    job_main,
    parse_names,
)
from experiments.data import mccb_reference
from experiments.protocols import smoothness
from experiments.protocols.lasa import (
    COLUMNS,
    KEY_COLUMNS,
    N_NODES,
    PROTOCOLS,
    QUICK_SHAPES,
    run_shape,
)
from experiments.reporting.fit_summary import tuning_text
from experiments.reporting.lasa import (
    MCCB_CHECK_DIR,
    SMOOTHNESS_DIR,
    plot_front,
    plot_protocol,
    plot_ratios,
    write_index,
)
from experiments.running.code_version import code_version, plugin_modules
from experiments.running.executor import Executor
from experiments.running.files import write_csv_atomically
from experiments.running.lock import FolderLock, check_job_kind
from experiments.running.outputs import check_output_dir, run_folder
from experiments.running.provenance import command_line, write_run_info
from experiments.running.results import ResultsTable
from experiments.running.run import Run, crash_reason, is_crash
from mcelmap.baselines import ALL_METHODS, PathMethod, is_plugin, make_method
from mcelmap.errors import ConfigurationError
from mcelmap.lasa import PAPER_SHAPES, own_end_constraints
from mcelmap.metrics import dtw, frechet, sse

log = logging.getLogger(__name__)

#: The MCCB check's metrics: ours (``mcelmap.metrics``) -> the published file's name.
CHECK_METRICS = {"sse": ("SSE", sse), "dtw": ("DTWD", dtw), "frechet": ("FD", frechet)}
CHECK_COLUMNS = (
    "shape", "demo", "source", *CHECK_METRICS, "w_pos", "w_grad", "w_lap", "fit_seconds",
    "error",
)  # fmt: skip


def method_settings(name: str) -> dict:
    """What ``make_method(name)`` builds, for the report: the class, and for the classes that
    have them the ``weighting``/``coordinate_scale``/``weights`` settings."""
    tuned = make_method(name, n_nodes=N_NODES)
    model = getattr(tuned, "estimator", tuned)  # a tuned method's class, with its grid below
    settings = {
        key: getattr(model, key)
        for key in ("weighting", "coordinate_scale", "weights")
        if isinstance(getattr(model, key, None), str)
    }
    details = ", ".join(f"{k}={v}" for k, v in settings.items())
    settings["description"] = type(model).__name__ + (f"({details})" if details else "")
    if tuning_text(tuned):
        settings["description"] += ", " + tuning_text(tuned)
    return settings



def _score_shape(item: tuple[str, tuple[str, ...], str, str]) -> list[dict]:
    """The rows of one shape's methods (run in a worker)."""
    shape, methods, protocol, version = item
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


def _crash_rows(item: tuple[str, tuple[str, ...], str, str], reason: str) -> list[dict]:
    """The rows of a shape whose worker crashed: one per method, ``crashed`` with the reason."""
    shape, methods, protocol, version = item
    return [{"protocol": protocol, "shape": shape, "method": method, "code_version": version,
             "crashed": True, "error": crash_reason(reason)} for method in methods]  # fmt: skip


def run_experiment(args: argparse.Namespace, executor: Executor) -> int:
    """Run the shapes and methods whose rows are not yet in ``<out>/<protocol>/results.csv``
    (same code; ``--force`` reruns them) on ``executor``, then rebuild the figures and README
    from every row of the current code there."""
    shapes = QUICK_SHAPES if args.quick else PAPER_SHAPES
    if args.shapes:
        shapes = parse_names(args.shapes, PAPER_SHAPES, "--shapes")
    methods = parse_methods(args.methods) if args.methods else ALL_METHODS
    methods = tuple(dict.fromkeys(methods))
    folder = args.out / args.protocol
    table = ResultsTable(folder / "results.csv", COLUMNS, KEY_COLUMNS, is_crash=is_crash)
    order = {s: i for i, s in enumerate(PAPER_SHAPES)}
    ranks = {m: i for i, m in enumerate(ALL_METHODS)}
    version = code_version(plugin_modules(methods))

    def row_order(row: dict) -> tuple:
        return (row["code_version"] != version, order.get(row["shape"], len(order)),
                ranks.get(row["method"], len(ranks)), row["code_version"])  # fmt: skip

    run = Run(table, row_order, command_line("lasa", [*args.argv, "--out", str(args.out)]),
              "shapes", args.force, args.drop_other_versions, (version,), kind="lasa",
              folder=args.out, wait=getattr(args, "wait", False))  # fmt: skip
    with run:
        return _run_experiment(args, executor, run, shapes, methods)


def _run_experiment(args: argparse.Namespace, executor: Executor, run: Run,
                    shapes: tuple[str, ...], methods: tuple[str, ...]) -> int:  # fmt: skip
    table, folder, version = run.table, args.out / args.protocol, run.version
    keys = [(args.protocol, shape, m, version) for shape in shapes for m in methods]
    todo = set(run.pending(keys))
    items = []
    for s, shape in enumerate(shapes):
        pending = tuple(m for k, m in enumerate(methods) if s * len(methods) + k in todo)
        if pending:
            items.append((shape, pending, args.protocol, version))
    failures: list[dict] = []

    def finished(_index: int, shape_rows: list[dict]) -> None:
        for row in shape_rows:
            table.add(row)
        failures.extend(row for row in shape_rows if row["error"])

    def crashed(index: int, reason: str) -> None:
        failures.extend(table.add(row) for row in _crash_rows(items[index], reason))

    run.execute(_score_shape, items, executor, f"LASA shapes ({args.protocol})", finished, crashed)
    rows = run.finish()
    all_shapes = tuple(s for s in PAPER_SHAPES if any(r["shape"] == s for r in rows))
    present = list(dict.fromkeys(r["method"] for r in rows))
    all_methods = (*(m for m in ALL_METHODS if m in present),
                   *(m for m in present if m not in ALL_METHODS))  # plug-ins last  # fmt: skip
    plot_protocol(rows, all_shapes, all_methods, folder, args.protocol)
    run.write_info(folder, "lasa", args.argv, protocol=args.protocol, jobs=args.jobs,
                   shapes=list(all_shapes), methods=list(all_methods),
                   method_settings={m: method_settings(m) for m in all_methods})  # fmt: skip
    readme = write_index(args.out)
    for r in failures:
        print(f"FAILED {r['method']} on {r['shape']}: {r['error']}", file=sys.stderr)
    ran = sum(len(item[1]) for item in items)
    print(f"{ran} results ({args.protocol} protocol) in {run.seconds:.1f} s with {args.jobs} "
          f"processes, {len(keys) - ran} already done; wrote {folder}/ and {readme}")  # fmt: skip
    return 1 if failures else 0


# --------------------------------------------------------------------------------------------
# Our MCCB against MCCB's published numbers


def mccb_variants(seed: int) -> dict[str, PathMethod]:
    """Our MCCB in its authors' configuration (``ours``: ``mccb/default``, their 5 Gaussians;
    the experiments' ``mccb`` tunes them), and the same with its preprocessing off
    (``ours/no-preprocessing``: no DTW alignment, no smoothing), since the reference
    demonstrations are already aligned and smoothed and ``ours`` does both again."""
    from mcelmap.baselines.mccb import MCCB

    return {
        "ours": make_method("mccb/default", n_nodes=N_NODES, seed=seed),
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
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of our MCCB's mixture initialisation")  # fmt: skip
    args, shapes = _parse_part(parser, argv)
    if not 0 <= args.seed < 2**32:
        raise UsageError(f"--seed must be in 0..{2**32 - 1}, got {args.seed}")
    args.out = args.out or default_out(args, "mccb-check")
    check_output_dir(args.out, "--out")
    try:
        directory = mccb_reference.resolve_reference_dir(args.mccb_dir)
        references = mccb_reference.load_reference(directory, shapes)
    except mccb_reference.ReferenceNotFoundError as exc:
        raise UsageError(str(exc)) from exc
    with FolderLock(args.out, command_line("lasa", ["mccb-check", *argv]), wait=args.wait):
        check_job_kind(args.out, "lasa")
        return _mccb_check(args, argv, shapes, directory, references)


def _mccb_check(args: argparse.Namespace, argv: list[str], shapes, directory: Path,
                references: dict) -> int:  # fmt: skip
    failures, elapsed, readme = _run_part(
        args.out, MCCB_CHECK_DIR, argv, shapes,
        lambda shape: mccb_check_shape(references[shape], args.seed),
        CHECK_COLUMNS, (plot_ratios, "ratios.png"), "source",
        reference_dir=str(directory), seed=args.seed,
    )  # fmt: skip
    print(f"MCCB check of {len(shapes)} shapes against {directory} in {elapsed:.1f} s; wrote "
          f"{args.out / MCCB_CHECK_DIR}/ and {readme}")  # fmt: skip
    return 1 if failures else 0


def _parse_part(parser: argparse.ArgumentParser, argv: list[str]) -> tuple:
    """A one-pass part's flags (its own first, then --shapes, --out, --quick, --wait) parsed:
    (the arguments, the shapes)."""
    parser.add_argument("--shapes", help="comma-separated LASA shapes (default: the paper's 25)")
    parser.add_argument("--out", type=Path,
                        help="output directory (default reports/lasa for all shapes, else a run "
                        "folder under runs/lasa/)")  # fmt: skip
    parser.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK_SHAPES)}")
    add_wait_argument(parser)
    args = parser.parse_args(argv)
    shapes = QUICK_SHAPES if args.quick else PAPER_SHAPES
    if args.shapes:
        shapes = parse_names(args.shapes, PAPER_SHAPES, "--shapes")
    return args, shapes


def _run_part(out: Path, part: str, argv: list[str], shapes, rows_of, columns, figure,
              source: str, **info) -> tuple[list, float, Path]:  # fmt: skip
    """One of the LASA job's one-pass parts (``mccb-check``, ``smoothness``): the rows of
    every shape (``rows_of(shape)``) into ``out/part/results.csv``, its figure (``figure`` is
    (plot(rows, path), file name)), run.json with ``info``, the index; the failures (by the
    rows' ``source`` column, shape and error) printed. Returns (failures, seconds, index)."""
    folder = out / part
    folder.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    rows = []
    for shape in tqdm(shapes, desc=part, file=sys.stderr):
        rows.extend(rows_of(shape))
    elapsed = time.perf_counter() - started
    write_csv_atomically(folder / "results.csv", columns, rows)
    plot, name = figure
    plot(rows, folder / name)
    write_run_info(folder, "lasa", [part, *argv], elapsed_seconds=round(elapsed, 1),
                   shapes=list(shapes), **info)  # fmt: skip
    readme = write_index(out)
    failures = sorted({(r[source], r["shape"], r["error"]) for r in rows if r["error"]})
    for name, shape, error in failures:
        print(f"FAILED {name} on {shape}: {error}", file=sys.stderr)
    return failures, elapsed, readme


# --------------------------------------------------------------------------------------------
# The smoothness trade-off


def run_smoothness(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.lasa smoothness",
        formatter_class=HelpFormatter,
        description="The default map's jerk against its closeness to the demonstrations, with "
        f"its gain held at each of {', '.join(map(str, smoothness.GAINS))} and as chosen, "
        "beside the Cartesian, uniform and MCCB maps, in both protocols "
        "(experiments.protocols.smoothness).",
    )
    args, shapes = _parse_part(parser, argv)
    args.out = args.out or default_out(args, "smoothness")
    check_output_dir(args.out, "--out")
    with FolderLock(args.out, command_line("lasa", ["smoothness", *argv]), wait=args.wait):
        check_job_kind(args.out, "lasa")
        failures, elapsed, readme = _run_part(
            args.out, SMOOTHNESS_DIR, argv, shapes, smoothness.smoothness_shape,
            smoothness.COLUMNS, (plot_front, "front.png"), "variant",
        )  # fmt: skip
    print(f"smoothness trade-off of {len(shapes)} shapes in {elapsed:.1f} s; wrote "
          f"{args.out / SMOOTHNESS_DIR}/ and {readme}")  # fmt: skip
    return 1 if failures else 0


# --------------------------------------------------------------------------------------------
# Command line


def run_report(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.lasa report",
        formatter_class=HelpFormatter,
        description="Rebuild OUT/README.md from "
        "OUT/{paper,per-demo,mccb-check,smoothness}/results.csv.",
    )
    parser.add_argument("--out", type=Path, default=Path("reports/lasa"))
    args = parser.parse_args(argv)
    try:
        print(f"wrote {write_index(args.out)}")
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from exc
    return 0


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
    add_executor_arguments(parser)
    parser.add_argument("--quick", action="store_true",
                        help=f"only {', '.join(QUICK_SHAPES)} (for CI)")  # fmt: skip
    parser.add_argument(
        "--force", action="store_true", help="rerun results already in results.csv (default: skip)"
    )
    parser.add_argument("--drop-other-versions", action="store_true",
                        help="after the run, remove from results.csv the rows of other code "
                        "versions (kept otherwise)")  # fmt: skip
    add_wait_argument(parser)
    return parser


def add_wait_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--wait", action="store_true",
                        help="if another job is writing the --out folder, wait for it to "
                        "finish (default: stop with a message naming it)")  # fmt: skip


@job_main
def main(argv: list[str]) -> int:
    if argv[:1] == ["mccb-check"]:
        return run_mccb_check(argv[1:])
    if argv[:1] == ["smoothness"]:
        return run_smoothness(argv[1:])
    if argv[:1] == ["report"]:
        return run_report(argv[1:])
    args = build_parser().parse_args(argv)
    executor, _ = executor_from_args(args)
    args.argv = argv
    args.out = args.out or default_out(args, args.protocol)
    check_output_dir(args.out, "--out")
    return run_experiment(args, executor)


if __name__ == "__main__":
    raise SystemExit(main())
