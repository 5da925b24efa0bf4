"""Sweeps: RAIL runs written in one TOML file, run into one results table.

``python -m experiments.sweep SWEEP.toml [--executor local|ray] [--address HOST:PORT]
[--jobs N] [--out DIR] [--force]``; ``SWEEP`` may also name a file shipped in
``experiments/sweeps/``: ``benchmark`` is the full benchmark
(:mod:`experiments.protocols.benchmark`). The file's keys: :mod:`experiments.protocols.sweep`.

Every RAIL protocol of the file (one per run, skill and seed) is planned as the RAIL job plans
it (:func:`experiments.protocols.rail.plan`: every fit of the sweep in a local worker process,
with the time limit ``--fit-timeout``; a method that fails is its own crash rows), and every
episode of the sweep goes to one executor: the local process pool (``--executor local``, the
default) or the Ray cluster at ``--address`` (``--executor ray``;
:mod:`experiments.running.ray_executor`), which gives the same rows. Rows go to
``<out>/results.csv`` through the run layer (:class:`experiments.running.run.Run`): keyed and
resumable as the RAIL job's, a rerun runs only what is missing or crashed, ``--force`` reruns
all, Ctrl-C keeps every finished row. Each run's report per skill is rebuilt in
``<out>/<skill>[_<run name>]/`` (:func:`experiments.reporting.rail.write_report`), a letter
run in ``<out>/write_<letter>/`` (its own table, as the RAIL job writes it), the file's
generalisation suites (its ``generalise`` skills) in ``<out>/generalise/<skill>/`` (as
:mod:`experiments.generalise` writes them, their episodes on the same executor), and
``<out>/README.md`` gives the success of every method on every skill and grouping, and the
sweep's wall time.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import time
from collections import defaultdict
from pathlib import Path

from envs import get_skill
from experiments import generalise
from experiments.cli import (
    HelpFormatter,
    UsageError,
    add_executor_arguments,
    add_timeout_arguments,
    executor_from_args,
    job_main,
    timeouts_from_args,
)
from experiments.data import rail as rail_data
from experiments.data.rail import RailDataError
from experiments.errors import DataError
from experiments.protocols import benchmark
from experiments.protocols import rail as protocol_rail
from experiments.protocols.letters import LetterProtocol, run_letter
from experiments.protocols.rail import ProtocolError, RailProtocol
from experiments.protocols.sweep import SHIPPED, Sweep, SweepFileError, load_sweep, sweep_file
from experiments.running.episode_row import BASE_COLUMNS, KEY_COLUMNS
from experiments.running.episodes import (
    load_outcome,
    pending_episodes,
    plot_data_path,
    run_episodes,
)
from experiments.running.executor import (
    EPISODE_TIMEOUT,
    FIT_TIMEOUT,
    Executor,
    local_executor,
    run_tasks,
)
from experiments.running.files import write_text_atomically
from experiments.running.outputs import check_output_dir
from experiments.running.provenance import command_line
from experiments.running.results import ResultsTable
from experiments.running.run import Run, RunOptions, is_crash

log = logging.getLogger(__name__)

__all__ = ["KEY_COLUMNS", "SweepFileError", "load_sweep", "main", "run_sweep"]


class PlanningError(UsageError):
    """A protocol of a sweep could not be planned (its data, a fit)."""


def sweep_columns(protocols) -> tuple[str, ...]:
    """One table's columns: the record's, then each skill's own, in skill order."""
    own = dict.fromkeys(c for p in protocols for c in get_skill(p.skill).summary_columns)
    return (*BASE_COLUMNS, *own)


def sweep_order(row: dict) -> tuple:
    """Rows in skill order, then as the RAIL job orders them."""
    return (row["skill"], row["seed"], *protocol_rail.result_order(row))


def plan(protocols: list[RailProtocol], data_dir: Path,
         executor: Executor) -> list[tuple[list, dict]]:  # fmt: skip
    """Each protocol's episodes and fits: every fit of the sweep on ``executor`` (the local
    process pool with the fit time limit: :func:`experiments.protocols.rail.run_fits`); a
    method that fails gives its episodes with the reason. Each skill's data is read once per
    set of users; a protocol the data cannot plan is a :class:`PlanningError`."""
    data: dict[tuple, list] = {}
    planned = []
    for protocol in protocols:
        users = protocol.loaded_users
        key = (protocol.skill, None if users is None else tuple(users))
        try:
            if key not in data:
                data[key] = rail_data.load_skill(data_dir, get_skill(protocol.skill).data,
                                                 users=users)  # fmt: skip
            planned.append(protocol_rail.fit_plan(protocol, data[key]))
        except (RailDataError, ProtocolError) as exc:
            raise PlanningError(f"planning {protocol.skill}, seed {protocol.seed} failed: {exc}"
                                ) from None  # fmt: skip
    tasks = [protocol_rail.fit_tasks(p, fits) for p, fits in zip(protocols, planned, strict=True)]
    outcomes = iter(protocol_rail.run_fits([t for ts in tasks for t in ts], executor))
    return [protocol_rail.assemble(p, fits, [next(outcomes) for _ in fits])
            for p, fits in zip(protocols, planned, strict=True)]  # fmt: skip


def run_sweep(sweep: Sweep, executor: Executor, executor_name: str, force: bool, argv,
              jobs: int, wait: bool = False, fit_timeout: float | None = FIT_TIMEOUT,
              episode_timeout: float | None = EPISODE_TIMEOUT) -> int:  # fmt: skip
    """Plan, run the episodes not yet in ``<out>/results.csv``, write the reports (fits and
    reports on ``jobs`` local processes, each fit stopped after ``fit_timeout`` s); then each
    letter run into its own folder. Each distinct protocol and episode runs once. The folder is
    the sweep's from the planning to the reports (:class:`Run`; ``wait``: wait for another job
    writing there)."""
    rail_protocols = list(dict.fromkeys(p for p in sweep.protocols if isinstance(p, RailProtocol)))
    table = ResultsTable(sweep.out / "results.csv", sweep_columns(rail_protocols), KEY_COLUMNS,
                         is_crash=is_crash)  # fmt: skip
    run = Run(table, sweep_order, command_line("sweep", argv), "episodes", force,
              versions={p.code_version for p in rail_protocols}, kind="sweep",
              wait=wait)  # fmt: skip
    with run:
        return _run_sweep(sweep, executor, executor_name, force, argv, jobs, run, rail_protocols,
                          fit_timeout, episode_timeout)  # fmt: skip


def _run_sweep(sweep: Sweep, executor: Executor, executor_name: str, force: bool, argv,
               jobs: int, run: Run, rail_protocols: list[RailProtocol],
               fit_timeout: float | None, episode_timeout: float | None) -> int:  # fmt: skip
    started = time.perf_counter()
    if sweep.data_dir is not None and not sweep.data_dir.is_dir():
        raise SweepFileError(f"{sweep.path}: data_dir {sweep.data_dir}: no such directory "
                             "(a relative data_dir is relative to the file's folder)")  # fmt: skip
    try:
        data_dir = rail_data.find_or_download(sweep.data_dir)
    except RailDataError as exc:
        if sweep.data_dir is None:
            raise
        text = str(exc).replace(" (from --data-dir)", "")
        raise DataError(f"{sweep.path}: data_dir: {text}") from None
    print(f"planning {len(rail_protocols)} RAIL protocols: fitting each method per training "
          f"group on {jobs} local processes", file=sys.stderr)  # fmt: skip
    fitted = plan(rail_protocols, data_dir, local_executor(jobs, fit_timeout))
    plans = dict(zip(rail_protocols, fitted, strict=True))
    table = run.table
    unique = {}  # an episode two protocols share runs once
    for protocol_specs, _ in plans.values():
        for spec in protocol_specs:
            unique.setdefault(table.key(spec.identity()), spec)
    keys, specs = list(unique), list(unique.values())
    planned = time.perf_counter() - started
    todo = pending_episodes(run, keys, sweep.out)
    print(f"{len(specs)} episodes planned in {planned:.1f} s ({len(specs) - len(todo)} already "
          f"done); running {len(todo)} on {executor_name}", file=sys.stderr)  # fmt: skip
    run_episodes(run, [specs[i] for i in todo], [keys[i] for i in todo], sweep.out, executor,
                 "sweep episodes")  # fmt: skip
    current = run.finish()
    for protocol in (p for p in sweep.protocols if isinstance(p, LetterProtocol)):
        folder = sweep.out / f"write_{protocol.letter}"
        run_letter(protocol, RunOptions(out=folder, jobs=jobs, force=force, argv=tuple(argv),
                                        fit_timeout=fit_timeout, episode_timeout=episode_timeout),
                   executor)  # fmt: skip
    for skill in sweep.generalise:  # the file's generalisation suites, each in its own folder
        suite = benchmark.default_suite(skill)
        options = RunOptions(out=sweep.out / "generalise" / skill, data_dir=data_dir, jobs=jobs,
                             force=force, argv=("--skill", skill, "--jobs", str(jobs)),
                             fit_timeout=fit_timeout, episode_timeout=episode_timeout)  # fmt: skip
        generalise.run_job(suite, options, local_executor(jobs, fit_timeout), executor,
                           executor_name)  # fmt: skip
    times = {"planning and fits": planned, "episodes": run.seconds}
    total = write_reports(sweep, run, current, plans, started, times, executor_name, argv, jobs)
    print(f"{run.ran} episodes run; the whole sweep took {total:.1f} s wall time (planning and "
          f"fits {planned:.1f} s, episodes {times['episodes']:.1f} s, reports "
          f"{total - planned - times['episodes']:.1f} s); wrote {sweep.out}/")  # fmt: skip
    return 0


def _report_one(job: tuple) -> None:
    """One skill's report (run in a worker process)."""
    from experiments.reporting.rail import write_report

    folder, skill, outcomes, fits, facts = job
    folder.mkdir(parents=True, exist_ok=True)
    write_report(folder, skill, outcomes, fits, facts)


def write_reports(sweep: Sweep, run: Run, current: list[dict], plans: dict, started: float,
                  times: dict, executor_name: str, argv, jobs: int) -> float:  # fmt: skip
    """Each run's report per skill in ``<out>/<skill>[_<name>]/`` (``jobs`` at a time) and the
    index ``<out>/README.md``; ``plans`` are each RAIL protocol's (episodes, fits), ``started``
    the sweep's ``time.perf_counter()`` at its start and ``times`` the seconds of its phases so
    far. Returns the whole sweep's wall time, s."""
    from experiments.reporting.rail import RunFacts, computed_by_text, markdown_table, success_rows

    command = command_line("sweep", argv)
    computed = run.computing_run(sweep.out, {"phases_seconds": {
        k: round(v, 1) for k, v in times.items()}})  # fmt: skip
    work, sections, counts = [], [], defaultdict(int)
    for sweep_run in sweep.runs:
        by_folder = defaultdict(list)
        for protocol in sweep_run.protocols:
            if isinstance(protocol, RailProtocol):
                by_folder[sweep_run.folder(protocol)].append(protocol)
        for folder, protocols in by_folder.items():
            keys = {run.table.key(s.identity()) for p in protocols for s in plans[p][0]}
            rows = sorted((r for r in current if run.table.key(r) in keys), key=sweep_order)
            if not rows:
                continue
            counts[folder] = len(rows)
            facts = RunFacts(command=command, groupings=protocols[0].groupings, jobs=jobs,
                             mode=protocols[0].mode,
                             elapsed=computed.get("phases_seconds", {}).get("episodes", 0.0),
                             ran=computed["ran"], other_versions=0,
                             computed_by=None if computed["now"] else computed,
                             ran_now=run.ran)  # fmt: skip
            folder_fits = {k: v for p in protocols for k, v in plans[p][1].items()}
            outcomes = [load_outcome(r, plot_data_path(sweep.out, run.table.key(r))) for r in rows]
            work.append((sweep.out / folder, protocols[0].skill, outcomes, folder_fits, facts))
            sections.append(f"## {folder}\n\n{markdown_table(success_rows(rows))}\n\n"
                            f"[report]({folder}/README.md)")  # fmt: skip
    for protocol in (p for p in sweep.protocols if isinstance(p, LetterProtocol)):
        folder = f"write_{protocol.letter}"
        sections.append(f"## {folder}\n\nThe letter {protocol.letter} on the board, its own "
                        f"`results.csv`: [report]({folder}/README.md)")  # fmt: skip
    failures: dict[int, str] = {}
    run_tasks(_report_one, work, jobs, lambda i, r: None, failures.__setitem__, desc="reports")
    for index, reason in failures.items():
        log.error("the %s report failed: %s", work[index][0].name, reason)
    total = time.perf_counter() - started
    phases = ", ".join(f"{name} {seconds:.0f} s" for name, seconds in times.items())
    took = f"the whole sweep took {total:.0f} s wall time ({phases}, the rest reports)"
    if not computed["now"]:  # nothing ran: the timing of the run that computed the rows
        phases = ", ".join(f"{name} {seconds:.0f} s"
                           for name, seconds in computed.get("phases_seconds", {}).items())
        took = (f"the rows were computed by {computed_by_text(computed, command)}: "
                f"{computed['ran']} episodes run, {phases}")  # fmt: skip
    text = (
        f"# Sweep `{sweep.path.name}`\n\nRebuilt by `{command}`: "
        f"{sum(counts.values())} episodes ({', '.join(f'{s} {n}' for s, n in counts.items())}), "
        f"{run.ran} run now on {executor_name}; {took}. Rows in `results.csv`. Each success "
        "count k/n is followed by its 95% Wilson interval.\n\n"
        + "\n\n".join(sections)
        + "\n"
    )
    write_text_atomically(sweep.out / "README.md", text)
    run.write_info(sweep.out, "sweep", argv, executor=executor_name,
                   episodes=sum(counts.values()),
                   timing={"phases_seconds": {k: round(v, 1)
                                              for k, v in times.items()}})  # fmt: skip
    return total


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.sweep",
        description="Run a grid of RAIL runs written in a TOML file into one results table, "
        "on this machine's process pool or a Ray cluster (python -m experiments.sweep --help; "
        "the file's keys are in the module docstring of experiments/sweep.py).",
        formatter_class=HelpFormatter,
    )
    shipped = ", ".join(sorted(p.stem for p in SHIPPED.glob("*.toml")))
    parser.add_argument("sweep", type=sweep_file, help="the sweep file (TOML), or the name of "
                        f"one in experiments/sweeps/: {shipped}")  # fmt: skip
    add_executor_arguments(parser)
    add_timeout_arguments(parser)
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: the "
                        "file's out, else runs/sweep/<file name>)")
    parser.add_argument("--force", action="store_true", help="rerun episodes already done")
    parser.add_argument("--wait", action="store_true",
                        help="if another job is writing the --out folder, wait for it to "
                        "finish (default: stop with a message naming it)")  # fmt: skip
    return parser  # fmt: skip


@job_main
def main(argv: list[str]) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    sweep = load_sweep(args.sweep)
    if args.out is not None:
        sweep = dataclasses.replace(sweep, out=args.out)
    check_output_dir(sweep.out, "--out" if args.out is not None else f"{sweep.path}: out")
    fit_timeout, episode_timeout = timeouts_from_args(args)
    executor, name = executor_from_args(args, episode_timeout)
    try:
        return run_sweep(sweep, executor, name, args.force, argv, args.jobs, args.wait,
                         fit_timeout, episode_timeout)  # fmt: skip
    except ConnectionError as exc:  # the Ray cluster refused or dropped the connection
        raise UsageError(f"--executor ray: {str(exc).splitlines()[0]} (a cluster with token "
                         "authentication needs RAY_AUTH_MODE=token and its token here too)"
                         ) from None  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
