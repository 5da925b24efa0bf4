"""``mcelmap COMMAND ...`` (or ``python -m experiments COMMAND ...``): every job of the project.

Each command is the job's own command line, as ``python -m experiments.<command>`` runs it:
``mcelmap rail --skill press`` is ``python -m experiments.rail --skill press``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from experiments.cli import dispatch_parser

#: Command -> (module whose ``main(argv)`` runs it, what it does).
COMMANDS = {
    "rail": ("experiments.rail", "the RAIL benchmark on the simulated UR5e (run, download, "
             "summary)"),
    "lasa": ("experiments.lasa", "the paper's LASA experiment, the MCCB check, the report"),
    "generalise": ("experiments.generalise", "each method's success as the start, the object or "
                   "the demonstrations move: curves with intervals (run, summary)"),
    "bench": ("experiments.bench.__main__", "speed benchmarks (fit, sim)"),
    "sweep": ("experiments.sweep", "a grid of RAIL runs from a TOML file, locally or on Ray"),
    "rebuild": ("experiments.rebuild", "rerun every full run into reports/"),
    "quickstart": ("experiments.quickstart", "one LASA shape, the three faces of MC-Elmap"),
}  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    return dispatch_parser(
        "mcelmap",
        "Multi-Coordinate Elastic Maps: the jobs. 'mcelmap COMMAND --help' gives a command's "
        "options.",
        {name: text for name, (_, text) in COMMANDS.items()},
        dest="command",
        metavar="COMMAND",
    )


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args, _ = build_parser().parse_known_args(argv[:1])
    module = importlib.import_module(COMMANDS[args.command][0])
    return module.main(argv[1:])


if __name__ == "__main__":
    raise SystemExit(main())
