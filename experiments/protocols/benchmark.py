"""The full benchmark, defined once: the runs of ``experiments/sweeps/benchmark.toml``.

Each protocol of that file is a *full run*: its report lives in ``reports/rail/<folder>``
(:meth:`experiments.protocols.sweep.SweepRun.folder`: ``press``, ``press_new_users``,
``write_RShape``...). The RAIL job writes a run there by default exactly when its protocol is
one of them (:func:`report_folder`); ``python -m experiments.rebuild`` runs them all
(:func:`full_runs`); ``python -m experiments.sweep benchmark`` runs the same protocols into a
sweep folder; and the README's table of the benchmark is :func:`markdown_table`.
"""

from __future__ import annotations

import functools
from pathlib import Path

from experiments.cli import parse_method_specs
from experiments.protocols.generalise import DEFAULT_METHODS, GeneraliseProtocol
from experiments.protocols.letters import LetterProtocol
from experiments.protocols.rail import GROUPINGS, RailProtocol
from experiments.protocols.sweep import SHIPPED, Sweep, load_sweep
from mcelmap.baselines import ALL_METHODS

#: The benchmark's file and the folder its reports live in.
BENCHMARK_FILE = SHIPPED / "benchmark.toml"
REPORTS = Path("reports/rail")
#: The folder of the generalisation suites' reports (one folder per skill).
GENERALISE_REPORTS = Path("reports/generalise")


@functools.cache
def benchmark() -> Sweep:
    """The benchmark file, parsed."""
    return load_sweep(BENCHMARK_FILE)


def full_runs() -> list[tuple[RailProtocol | LetterProtocol, Path]]:
    """Every protocol of the full benchmark with its report folder, in the file's order."""
    return [(protocol, REPORTS / run.folder(protocol))
            for run in benchmark().runs for protocol in run.protocols]  # fmt: skip


def report_folder(protocol: RailProtocol | LetterProtocol) -> Path | None:
    """The report folder of ``protocol`` if it is a run of the full benchmark, else None."""
    return next((folder for full, folder in full_runs() if full == protocol), None)


def default_suite(skill: str) -> GeneraliseProtocol:
    """The default generalisation suite of ``skill``: every axis at its default levels, the
    default methods and episodes."""
    return GeneraliseProtocol(skill, parse_method_specs(DEFAULT_METHODS, "--method", ALL_METHODS))


def generalise_runs() -> list[tuple[GeneraliseProtocol, Path]]:
    """The generalisation suites of the full benchmark (its file's ``generalise`` skills)
    with their report folders."""
    return [(default_suite(s), GENERALISE_REPORTS / s) for s in benchmark().generalise]


def generalise_folder(protocol: GeneraliseProtocol) -> Path | None:
    """The report folder of ``protocol`` if it is a suite of the full benchmark, else None."""
    return next((folder for full, folder in generalise_runs() if full == protocol), None)


def job_arguments(protocol: RailProtocol | LetterProtocol) -> list[str]:
    """The RAIL job's arguments that give ``protocol`` (``python -m experiments.rail ...``)."""
    specs = [m.spec for m in protocol.methods]
    methods = "all" if tuple(specs) == ALL_METHODS else ",".join(specs)
    if isinstance(protocol, LetterProtocol):
        argv = ["--skill", "write", "--letter", protocol.letter, "--method", methods]
    else:
        groups = "both" if protocol.groupings == GROUPINGS else ",".join(protocol.groupings)
        argv = ["--skill", protocol.skill, "--method", methods, "--group", groups]
        for flag, ids in (("--users", protocol.users), ("--test-users", protocol.test_users),
                          ("--placement", protocol.placements)):  # fmt: skip
            if ids is not None:
                argv += [flag, ",".join(map(str, ids))]
        if protocol.orientation != "down":
            argv += ["--orientation", protocol.orientation]
    if protocol.seed:
        argv += ["--seed", str(protocol.seed)]
    if protocol.mode != "dynamic":
        argv += ["--mode", protocol.mode]
    return argv + ["--smoke"] * protocol.smoke


def markdown_table() -> str:
    """The full benchmark as a Markdown table: each run's (and generalisation suite's) command
    and report folder."""
    lines = ["| report | command |", "|---|---|"]
    for protocol, folder in full_runs():
        command = " ".join(["python -m experiments.rail", *job_arguments(protocol)])
        lines.append(f"| `{folder}/` | `{command}` |")
    for protocol, folder in generalise_runs():
        command = f"python -m experiments.generalise --skill {protocol.skill}"
        lines.append(f"| `{folder}/` | `{command}` |")
    return "\n".join(lines)
