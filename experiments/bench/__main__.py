"""``python -m experiments.bench {fit,sim} [options]``: see :mod:`experiments.bench`."""

from __future__ import annotations

import os
import sys

# One core, one BLAS thread: set before numpy is imported anywhere.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402

from experiments.cli import dispatch_parser  # noqa: E402

#: The benchmarks and what each measures.
BENCHMARKS = {
    "fit": "fit, reproduce and fit + reproduce of every weighting on the LASA shapes, against "
    "the dense formulation (reports/bench/fit.json)",
    "sim": "the simulator's real-time factor on a RAIL press episode, per part of the control "
    "step (reports/bench/sim.json)",
}


def build_parser() -> argparse.ArgumentParser:
    return dispatch_parser(
        "python -m experiments.bench",
        "Benchmarks, on one core and one BLAS thread (the targets are per core); 'python -m "
        "experiments.bench NAME --help' gives a benchmark's options.",
        BENCHMARKS,
        dest="benchmark",
        metavar="{fit,sim}",
    )


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # The benchmark's own options (its --help too) go to its own parser.
    args, rest = build_parser().parse_known_args(argv[:1])
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    if args.benchmark == "fit":
        from experiments.bench import fit as bench
    else:
        from experiments.bench import sim as bench
    return bench.main([*rest, *argv[1:]])


if __name__ == "__main__":
    raise SystemExit(main())
