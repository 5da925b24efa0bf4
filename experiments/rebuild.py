"""Rebuild everything under ``reports/``: every full run, in order.

``python -m experiments.rebuild [--data-dir DIR] [--mccb-dir DIR] [--jobs N]
[--only rail,generalise,lasa,bench,quickstart] [--force]``

The data every step needs are found first, as absolute paths, and given to each step: the
RAIL demonstrations (``--data-dir``, else ``$MCELMAP_RAIL_DIR``, else the download cache,
fetched if empty) and MCCB's published results (``--mccb-dir``, else ``$MCELMAP_MCCB_DIR``,
else ``../shared/data/mccb``); a missing one is one line before any step runs. From a fresh
clone the RAIL episodes are run again even though their rows are committed: the figures need
their plot data, which git does not keep. What a rebuild reproduces of each committed file:
``tests/test_experiments/test_rebuild.py``.

Only full runs write to ``reports/`` (:mod:`experiments.running.outputs`); this is the one command
that runs them all. Each step is resumable like the job it runs: a step interrupted or
rerun skips what the same code already finished there (``--force`` reruns everything). A step
that fails is reported and the others still run; Ctrl-C stops the whole rebuild (exit 130)
after the running step keeps what it finished. Measured on 2 cores: the RAIL part 27
minutes, the generalisation suites 15.5, LASA 10, the benchmarks 3.5 (56 in all; the tuned
baselines' fits doubled it).
"""

from __future__ import annotations

import argparse
import logging
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

from experiments.cli import HelpFormatter
from experiments.data import mccb_reference
from experiments.data import rail as rail_data
from experiments.protocols import benchmark
from experiments.running.executor import INTERRUPT_EXIT_STATUS

log = logging.getLogger(__name__)

def rail_steps(common: list[str]) -> list[list[str]]:
    """The full benchmark's runs (:func:`experiments.protocols.benchmark.full_runs`), as
    argument lists of ``python -m experiments.rail``, then its summary."""
    steps = [[*benchmark.job_arguments(protocol), *common, "--out", str(folder)]
             for protocol, folder in benchmark.full_runs()]  # fmt: skip
    return [*steps, ["summary"]]


def plan(args: argparse.Namespace) -> list[tuple[str, list[str]]]:
    """(part, command) for every step of the parts asked for."""
    jobs = ["--jobs", str(args.jobs)]
    # A rebuild makes reports/ the current code's: rows of older code are dropped (git has them).
    force = ["--force"] * args.force + ["--drop-other-versions"]
    data = ["--data-dir", str(args.data_dir)] if args.data_dir else []
    mccb = ["--mccb-dir", str(args.mccb_dir)] if args.mccb_dir else []
    # -P: the installed package runs even from a source checkout (no cwd on sys.path).
    python = [sys.executable, "-P", "-m"]
    steps = [
        ("rail", [*python, "experiments.rail", *a]) for a in rail_steps([*jobs, *data, *force])
    ]
    steps += [("generalise", [*python, "experiments.generalise", "--skill", protocol.skill,
                              *jobs, *data, *force, "--out", str(folder)])
              for protocol, folder in benchmark.generalise_runs()]  # fmt: skip
    steps += [
        ("generalise", [*python, "experiments.generalise", "summary"]),
        ("lasa", [*python, "experiments.lasa", *jobs, *force]),
        ("lasa", [*python, "experiments.lasa", "--protocol", "per-demo", *jobs, *force]),
        ("lasa", [*python, "experiments.lasa", "mccb-check", *mccb]),
        ("lasa", [*python, "experiments.lasa", "smoothness"]),
        ("bench", [*python, "experiments.bench", "fit"]),
        ("bench", [*python, "experiments.bench", "sim", *data]),
        ("quickstart", [*python, "experiments.quickstart"]),
    ]
    return [step for step in steps if step[0] in args.only]


def find_data(args: argparse.Namespace) -> None:
    """Find every data set the parts asked for need, before any step runs, as absolute paths
    (each step gets them, whatever folder it runs in): the RAIL demonstrations (the RAIL jobs
    and the simulator benchmark; fetched if none is given or cached) and MCCB's published
    results (the MCCB check). Raises the data's own one-line errors."""
    if {"rail", "generalise", "bench"} & set(args.only):
        args.data_dir = rail_data.find_or_download(args.data_dir).resolve()
    if "lasa" in args.only:
        args.mccb_dir = mccb_reference.resolve_reference_dir(args.mccb_dir).resolve()


def run_step(command: list[str]) -> int:
    """Run one job as its own process (it handles its own interrupts); a SIGTERM sent to the
    rebuild is passed on to it. Its exit status."""
    process = subprocess.Popen(command)
    previous = signal.signal(signal.SIGTERM, lambda *_: process.send_signal(signal.SIGTERM))
    try:
        while True:
            try:
                return process.wait()
            except KeyboardInterrupt:  # the job got the terminal's Ctrl-C too: let it finish
                continue
    finally:
        signal.signal(signal.SIGTERM, previous)


PARTS = ("rail", "generalise", "lasa", "bench", "quickstart")


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    parser = argparse.ArgumentParser(
        prog="python -m experiments.rebuild",
        description=__doc__,
        formatter_class=HelpFormatter,
    )
    rail_data.add_data_dir_argument(parser)
    parser.add_argument("--jobs", type=int, default=2, help="processes per job (default 2)")
    parser.add_argument(
        "--only", default=",".join(PARTS), help=f"comma-separated of: {', '.join(PARTS)}"
    )
    parser.add_argument("--mccb-dir", type=Path, help="MCCB's published LASA results, for the "
                        f"MCCB check (default ${mccb_reference.ENV_VAR}, else "
                        f"{mccb_reference.DEFAULT_DIR})")  # fmt: skip
    parser.add_argument("--force", action="store_true", help="rerun what is already done")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    args.only = tuple(p.strip() for p in args.only.split(",") if p.strip())
    unknown = sorted(set(args.only) - set(PARTS))
    if unknown or not args.only:
        parser.error(f"--only: unknown or empty {unknown or args.only}; choose from "
                     f"{', '.join(PARTS)}")  # fmt: skip
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    try:
        find_data(args)
    except (rail_data.RailDataError, mccb_reference.ReferenceNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    failed = []
    for _part, command in plan(args):
        shown = shlex.join(["python", *command[2:]])
        print(f"== {shown}", flush=True)
        started = time.perf_counter()
        code = run_step(command)
        if code == INTERRUPT_EXIT_STATUS:
            print("rebuild interrupted: rerun the same command to resume", file=sys.stderr)
            return INTERRUPT_EXIT_STATUS
        if code:
            failed.append(shown)
        print(f"== exit {code} after {time.perf_counter() - started:.0f} s", flush=True)
    for command in failed:
        print(f"FAILED: {command}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
