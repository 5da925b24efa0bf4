"""Sweeps: a grid of RAIL runs written in one TOML file, run into one results table.

``python -m experiments.sweep SWEEP.toml [--executor local|ray] [--address HOST:PORT]
[--jobs N] [--out DIR] [--force]``; ``SWEEP`` may also name a file shipped in
``experiments/sweeps/``: ``benchmark`` is the whole RAIL benchmark (every skill and method,
both groupings, users 1-8).

The file (every key optional; unknown keys and bad values are one-line errors naming them)::

    skills = ["press", "push", "reach", "write"]   # default: the four built-in skills
    methods = ["mc-elmap", "cartesian:stretch_gain=0.1"]   # specs as --method takes; "all"
    groups = ["start", "placement"]                # training groupings (default ["start"])
    seeds = [0, 1]                                 # default [0]
    users = [1, 2, 3, 4, 5, 6, 7, 8]               # training users (default: all present)
    test_users = [1, 2, 3, 4, 5, 6, 7, 8]          # default: the training users
    mode = "dynamic"                               # or "kinematic"
    orientation = "down"                           # or "demo"
    smoke = false                                  # the RAIL job's --smoke, per skill
    out = "runs/sweep/mine"                        # default: runs/sweep/<file name>
    data_dir = "/data/rail"                        # default: $MCELMAP_RAIL_DIR or the download

    [grid.cartesian]                 # a parameter grid: one method spec per combination
    stretch_gain = [0.1, 1.0]
    bend_gain = [0.1, 1.0]

Every (skill, seed) is planned as the RAIL job plans it (:func:`experiments.rail.plan_episodes`:
the fits per training group, one episode per test demonstration), and every episode of the
sweep goes to one executor: the local process pool (``--executor local``, the default) or the
Ray cluster at ``--address`` (``--executor ray``; :mod:`experiments.running.ray_executor`),
which gives
the same rows.  Rows go to ``<out>/results.csv``, keyed and resumable as the RAIL job's
(:data:`experiments.running.episode_row.KEY_COLUMNS`): a rerun runs only what is missing or
crashed,
``--force`` reruns all, Ctrl-C keeps every finished row.  Each skill's report is rebuilt in
``<out>/<skill>/`` (:func:`experiments.reporting.rail.write_report`), and ``<out>/README.md``
gives the success of every method on every skill and grouping, and the sweep's wall time.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import logging
import os
import socket
import sys
import time
import tomllib
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from envs.skill import UnknownSkillError, get_skill, skill_names
from experiments.cli import (
    HelpFormatter,
    MethodSpec,
    expect_truncated_em,
    fail,
    format_value,
    parse_method_specs,
)
from experiments.data import rail as rail_data
from experiments.rail import GROUPINGS, MODES, ORIENTATIONS, JobOptions
from experiments.rail import plan_episodes as plan_rail_episodes
from experiments.rail import result_order as rail_result_order
from experiments.running.code_version import code_version
from experiments.running.episode_row import BASE_COLUMNS, KEY_COLUMNS
from experiments.running.episodes import EpisodeSpec, load_outcome, plot_data_path, run_episodes
from experiments.running.executor import (
    INTERRUPT_EXIT_STATUS,
    Executor,
    Interrupted,
    local_executor,
    run_tasks,
    single_blas_thread,
)
from experiments.running.files import write_text_atomically
from experiments.running.outputs import OutputError, check_output_dir
from experiments.running.provenance import command_line, write_run_info
from experiments.running.results import ResultsTable
from mcelmap.baselines import ALL_METHODS

log = logging.getLogger(__name__)

#: The keys of a sweep file and what each must be.
KEYS = {
    "skills": "a list of skill names",
    "methods": "a list of method specs (as --method takes them)",
    "groups": f"a list of groupings of {', '.join(GROUPINGS)}",
    "seeds": "a list of integers >= 0",
    "users": "a list of user ids (integers >= 1)",
    "test_users": "a list of user ids (integers >= 1)",
    "mode": f"one of {', '.join(MODES)}",
    "orientation": f"one of {', '.join(ORIENTATIONS)}",
    "smoke": "true or false",
    "out": "a folder",
    "data_dir": "a folder",
    "grid": "tables of parameter lists, one per method: [grid.<method>]",
}


#: The sweep files shipped with the package, by name (``benchmark``).
SHIPPED = Path(__file__).resolve().parent / "sweeps"


def sweep_file(text: str) -> Path:
    """The file ``text`` names: a path, or the name of a shipped sweep (``benchmark``)."""
    path = Path(text)
    shipped = SHIPPED / f"{text}.toml"
    return shipped if not path.exists() and shipped.is_file() else path


class SweepFileError(ValueError):
    """A sweep file that cannot be read or holds a bad key or value."""


class PlanningError(RuntimeError):
    """A (skill, seed) of a sweep could not be planned (its data, a fit)."""


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file (see the module docstring)."""

    path: Path
    skills: tuple[str, ...]
    methods: tuple[MethodSpec, ...]
    groups: tuple[str, ...]
    seeds: tuple[int, ...]
    users: tuple[int, ...] | None
    test_users: tuple[int, ...] | None
    mode: str
    orientation: str
    smoke: bool
    out: Path
    data_dir: Path | None


def _list_of(value, key: str, kind, check=lambda item: True) -> tuple:
    if not isinstance(value, list) or not value:
        raise SweepFileError(f"{key}: expected {KEYS[key]}, got {value!r}")
    for item in value:
        if not isinstance(item, kind) or isinstance(item, bool) and kind is int or not check(item):
            raise SweepFileError(f"{key}: {item!r} is not {KEYS[key].removeprefix('a list of ')}")
    return tuple(value)


def _grid_specs(grid) -> list[str]:
    """One method spec per combination of each ``[grid.<method>]`` table's parameter lists."""
    if not isinstance(grid, dict):
        raise SweepFileError(f"grid: expected {KEYS['grid']}, got {grid!r}")
    specs = []
    for method, params in grid.items():
        if not isinstance(params, dict) or not params:
            raise SweepFileError(f"grid.{method}: expected parameter = [values, ...] lines")
        for name, values in params.items():
            if not isinstance(values, list) or not values:
                raise SweepFileError(f"grid.{method}.{name}: expected a list of values, got "
                                     f"{values!r}")  # fmt: skip
        names = sorted(params)
        for combination in itertools.product(*(params[n] for n in names)):
            values = zip(names, combination, strict=True)
            cells = ",".join(f"{n}={format_value(v)}" for n, v in values)
            specs.append(f"{method}:{cells}")
    return specs


def load_sweep(path: Path) -> Sweep:
    """Read and check a sweep file; raises :class:`SweepFileError` naming the key at fault."""
    try:
        raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise SweepFileError(f"{path}: cannot read it ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepFileError(f"{path}: not valid TOML ({exc})") from None
    unknown = sorted(set(raw) - set(KEYS))
    if unknown:
        raise SweepFileError(f"{path}: unknown key {unknown[0]!r}; the keys are "
                             f"{', '.join(KEYS)}")  # fmt: skip
    try:
        return _parse(Path(path), raw)
    except SweepFileError as exc:
        raise SweepFileError(f"{path}: {exc}") from None


def _parse(path: Path, raw: dict) -> Sweep:
    skills = _list_of(raw.get("skills", list(skill_names()[:4])), "skills", str)
    try:
        skills = tuple(get_skill(s).name for s in skills)
    except UnknownSkillError as exc:
        raise SweepFileError(f"skills: {exc}") from None
    method_texts = list(_list_of(raw.get("methods", ["mc-elmap"]), "methods", str))
    method_texts += _grid_specs(raw.get("grid", {}))
    methods = _methods(method_texts, f"{path}: methods")
    users = _list_of(raw["users"], "users", int, lambda u: u >= 1) if "users" in raw else None
    test_users = raw.get("test_users")
    if test_users is not None:
        test_users = _list_of(test_users, "test_users", int, lambda u: u >= 1)
    for key, allowed in (("mode", MODES), ("orientation", ORIENTATIONS)):
        if key in raw and raw[key] not in allowed:
            raise SweepFileError(f"{key}: expected {KEYS[key]}, got {raw[key]!r}")
    if not isinstance(raw.get("smoke", False), bool):
        raise SweepFileError(f"smoke: expected true or false, got {raw['smoke']!r}")
    for key in ("out", "data_dir"):
        if key in raw and not isinstance(raw[key], str):
            raise SweepFileError(f"{key}: expected {KEYS[key]} (a string), got {raw[key]!r}")
    return Sweep(
        path=path,
        skills=skills,
        methods=methods,
        groups=_list_of(raw.get("groups", ["start"]), "groups", str, lambda g: g in GROUPINGS),
        seeds=_list_of(raw.get("seeds", [0]), "seeds", int, lambda s: 0 <= s < 2**32),
        users=users,
        test_users=test_users,
        mode=raw.get("mode", "dynamic"),
        orientation=raw.get("orientation", "down"),
        smoke=raw.get("smoke", False),
        out=Path(raw.get("out", Path("runs/sweep") / path.stem)),
        data_dir=Path(raw["data_dir"]) if "data_dir" in raw else None,
    )


def _methods(texts: list[str], flag: str) -> tuple[MethodSpec, ...]:
    """The method specs of ``texts``, each once; each checked as ``--method`` checks it (a bad
    one exits with one line naming ``flag``)."""
    found: dict[str, MethodSpec] = {}
    for text in texts:
        for spec in parse_method_specs(text, flag, ALL_METHODS):
            found.setdefault(spec.spec, spec)
    return tuple(found.values())


def sweep_columns(skills: tuple[str, ...]) -> tuple[str, ...]:
    """One table's columns: the record's, then each skill's own, in skill order."""
    own = dict.fromkeys(c for s in skills for c in get_skill(s).summary_columns)
    return (*BASE_COLUMNS, *own)


def sweep_order(row: dict) -> tuple:
    """Rows in skill order, then as the RAIL job orders them."""
    return (row["skill"], row["seed"], *rail_result_order(row))


def _plan_one(job: tuple[Sweep, str, int, Path]) -> tuple[list[EpisodeSpec], dict]:
    """The episodes and fits of one (skill, seed) of a sweep (run in a worker process)."""
    sweep, skill, seed, data_dir = job
    expect_truncated_em()
    loaded = sorted({*sweep.users, *(sweep.test_users or ())}) if sweep.users else None
    demos = rail_data.load_skill(data_dir, get_skill(skill).data, users=loaded)
    options = JobOptions(
        skill=skill, methods=sweep.methods, configs=None, users=sweep.users,
        test_users=sweep.test_users, data_dir=data_dir, out=sweep.out, record=None, jobs=1,
        seed=seed, smoke=sweep.smoke, mode=sweep.mode, orientation=sweep.orientation,
        groupings=sweep.groups,
    )  # fmt: skip
    return plan_rail_episodes(options, demos)


def plan(sweep: Sweep, data_dir: Path, jobs: int) -> tuple[list[EpisodeSpec], dict]:
    """Every episode of the sweep and the fits, keyed by (skill, seed) then as the RAIL job
    keys them; each (skill, seed) fitted and planned in one of ``jobs`` local processes."""
    work = [(sweep, skill, seed, data_dir) for skill in sweep.skills for seed in sweep.seeds]
    planned: dict[int, tuple[list[EpisodeSpec], dict]] = {}
    failures: dict[int, str] = {}
    run_tasks(_plan_one, work, jobs, planned.__setitem__, failures.__setitem__,
              desc="planning (fits)")  # fmt: skip
    if failures:
        index, reason = min(failures.items())
        raise PlanningError(f"planning {work[index][1]}, seed {work[index][2]} failed: {reason}")
    specs = [spec for i in range(len(work)) for spec in planned[i][0]]
    fits = {(skill, seed): planned[i][1] for i, (_, skill, seed, _) in enumerate(work)}
    return specs, fits


def run_sweep(
    sweep: Sweep, executor: Executor, executor_name: str, force: bool, argv, jobs: int
) -> int:
    """Plan, run the episodes not yet in ``<out>/results.csv``, write the reports (planning
    and reports on ``jobs`` local processes)."""
    started = time.perf_counter()
    data_dir = rail_data.find_or_download(sweep.data_dir)
    try:
        specs, fits = plan(sweep, data_dir, jobs)
    except Interrupted as stop:
        print(f"interrupted ({stop.signal_name}) while planning: no episode ran",
              file=sys.stderr)  # fmt: skip
        return INTERRUPT_EXIT_STATUS
    planned = time.perf_counter() - started
    table = ResultsTable(sweep.out / "results.csv", sweep_columns(sweep.skills), KEY_COLUMNS)
    keys = [table.key(spec.identity()) for spec in specs]
    todo = [i for i, key in enumerate(keys) if force or not table.done(key)]
    print(f"{len(specs)} episodes planned in {planned:.1f} s ({len(specs) - len(todo)} already "
          f"done); running {len(todo)} on {executor_name}", file=sys.stderr)  # fmt: skip
    try:
        run_episodes([specs[i] for i in todo], [keys[i] for i in todo], table, sweep.out,
                     executor, "sweep episodes")  # fmt: skip
    except Interrupted as stop:
        table.save(sweep_order)
        print(f"interrupted ({stop.signal_name}): {stop.finished} of {stop.total} episodes "
              f"finished and kept in {table.path}. Resume with:\n  "
              f"{command_line('sweep', argv)}", file=sys.stderr)  # fmt: skip
        return INTERRUPT_EXIT_STATUS
    table.save(sweep_order)
    times = {"planning and fits": planned, "episodes": time.perf_counter() - started - planned}
    total = write_reports(sweep, table, fits, started, times, len(todo), executor_name, argv,
                          jobs)  # fmt: skip
    print(f"{len(todo)} episodes run; the whole sweep took {total:.1f} s wall time (planning and "
          f"fits {planned:.1f} s, episodes {times['episodes']:.1f} s, reports "
          f"{total - planned - times['episodes']:.1f} s); wrote {sweep.out}/")  # fmt: skip
    return 0


def _report_one(job: tuple) -> None:
    """One skill's report (run in a worker process)."""
    from experiments.reporting.rail import write_report

    out, skill, outcomes, fits, facts = job
    (out / skill).mkdir(parents=True, exist_ok=True)
    write_report(out / skill, skill, outcomes, fits, facts)


def write_reports(sweep: Sweep, table: ResultsTable, fits: dict, started: float,
                  times: dict[str, float], ran: int, executor_name: str, argv,
                  jobs: int) -> float:  # fmt: skip
    """Each skill's report in ``<out>/<skill>/`` (``jobs`` at a time) and the index
    ``<out>/README.md``; ``started`` is the sweep's ``time.perf_counter()`` at its start and
    ``times`` the seconds of its phases so far.  Returns the whole sweep's wall time, s."""
    from experiments.reporting.rail import RunFacts, markdown_table, success_rows

    command = command_line("sweep", argv)
    current = [r for r in table.rows if r["code_version"] == code_version()]
    facts = RunFacts(command=command, groupings=sweep.groups, jobs=jobs, mode=sweep.mode,
                     elapsed=times["episodes"], ran=ran, other_versions=0)  # fmt: skip
    work, sections = [], []
    for skill in sweep.skills:
        rows = sorted((r for r in current if r["skill"] == skill), key=sweep_order)
        if not rows:
            continue
        skill_fits = {}
        for seed in sweep.seeds:
            skill_fits |= fits.get((skill, seed), {})
        outcomes = [load_outcome(r, plot_data_path(sweep.out, table.key(r))) for r in rows]
        work.append((sweep.out, skill, outcomes, skill_fits, facts))
        sections.append(f"## {skill}\n\n{markdown_table(success_rows(rows))}\n\n"
                        f"[report]({skill}/README.md)")  # fmt: skip
    failures: dict[int, str] = {}
    run_tasks(_report_one, work, jobs, lambda i, r: None, failures.__setitem__, desc="reports")
    for index, reason in failures.items():
        log.error("the %s report failed: %s", work[index][1], reason)
    counts = defaultdict(int)
    for row in current:
        counts[row["skill"]] += 1
    total = time.perf_counter() - started
    phases = ", ".join(f"{name} {seconds:.0f} s" for name, seconds in times.items())
    text = (
        f"# Sweep `{sweep.path.name}`\n\nRebuilt by `{command}`: "
        f"{sum(counts.values())} episodes ({', '.join(f'{s} {n}' for s, n in counts.items())}), "
        f"{ran} run now on {executor_name}; the whole sweep took {total:.0f} s wall time "
        f"({phases}, the rest reports). Rows in `results.csv`.\n\n"
        + "\n\n".join(sections)
        + "\n"
    )
    write_text_atomically(sweep.out / "README.md", text)
    write_run_info(sweep.out, "sweep", argv, elapsed_seconds=round(total, 1), ran=ran,
                   executor=executor_name, episodes=sum(counts.values()),
                   phases_seconds={k: round(v, 1) for k, v in times.items()})  # fmt: skip
    return total


def _check_reachable(address: str) -> None:
    """Exit with one line unless something listens at ``HOST:PORT`` (before any fit: Ray
    itself connects after the planning, which forks worker processes)."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise fail(f"--address {address!r}: expected HOST:PORT, e.g. 10.0.0.5:6379")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as exc:
        raise fail(f"--address {address}: no Ray head answers there ({exc.strerror or exc})"
                   "; start one with: ray start --head --port " + port) from None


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
    parser.add_argument("--executor", choices=("local", "ray"), default="local",
                        help="local: this machine's process pool; ray: a Ray cluster")
    parser.add_argument("--address", default=None,
                        help="with --executor ray: the cluster's head, HOST:PORT (default: "
                        "start a private Ray on this machine with --jobs CPUs)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="local worker processes (or CPUs of a private Ray)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: the "
                        "file's out, else runs/sweep/<file name>)")
    parser.add_argument("--force", action="store_true", help="rerun episodes already done")
    return parser  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    if args.address is not None and args.executor != "ray":
        parser.error("--address needs --executor ray")
    try:
        sweep = load_sweep(args.sweep)
    except SweepFileError as exc:
        raise fail(str(exc)) from None
    if args.out is not None:
        sweep = dataclasses.replace(sweep, out=args.out)
    try:
        check_output_dir(sweep.out, "--out" if args.out is not None else f"{sweep.path}: out")
    except OutputError as exc:
        raise fail(str(exc)) from None
    if args.executor == "ray":
        from experiments.running.ray_executor import RayUnavailable, import_ray, ray_executor

        address = args.address or "local"
        try:
            import_ray()
        except RayUnavailable as exc:
            raise fail(f"--executor ray: {exc}") from None
        if address != "local":
            _check_reachable(address)
        cpus = f"{args.jobs} CPUs" if address == "local" else "its CPUs"
        executor, name = ray_executor(address, args.jobs), f"Ray at {address} ({cpus})"
    else:
        executor, name = local_executor(args.jobs), f"{args.jobs} local processes"
    expect_truncated_em()
    single_blas_thread()
    try:
        return run_sweep(sweep, executor, name, args.force, argv, args.jobs)
    except ConnectionError as exc:  # the Ray cluster refused or dropped the connection
        raise fail(f"--executor ray: {str(exc).splitlines()[0]} (a cluster with token "
                   "authentication needs RAY_AUTH_MODE=token and its token here too)") from None
    except PlanningError as exc:
        raise fail(str(exc)) from None


if __name__ == "__main__":
    sys.exit(main())
