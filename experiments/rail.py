"""The RAIL benchmark: learn a skill, reproduce it from every start pose, run it on the UR5e.

``python -m experiments.rail --skill {press,push,reach,write} [options]``
``python -m experiments.rail --skill write --letter RShape``  (a LASA letter on the board)
``python -m experiments.rail download [--dest DIR]``            (fetch the data, verified)
``python -m experiments.rail summary``                          (reports/rail/README.md)

Training groups (``--group``): each user demonstrates every skill but WRITING from three start
poses (``start_pose = demo // 2``) at two object placements (task configurations,
``configuration = demo % 2``).

* ``start`` (default, the paper's protocol): one model per placement and start pose, fitted
  to the ``--users``' demonstrations from that start at that placement.
* ``placement``: one model per placement over all three start poses (a harder
  generalisation: one path shape has to serve starts 20 cm or more apart).
* ``both``: the two, side by side in one results.csv and report.

WRITING has one placement, and each of its demonstrations starts at its own point, 3-4 cm from
the others on the board: a model per start would learn from one demonstration per user, so
both groupings fit one model over all its demonstrations (``start_group`` ``all``).

Each method is fitted per group; then for every demonstration of the ``--test-users`` in that
group it reproduces the skill with the initial node at the demonstration's start and the final
node at its end (as the paper does). A test user whose demonstrations were not learned from
(not in ``--users``) is reproduced by the model of its own placement and start pose; its goal
comes from the scene: the learned demonstrations' mean end point relative to their object,
placed at this scene's object. Each reproduction is time-parametrised (duration and speed
profile of the learned demonstrations), tracked on the simulated UR5e in the scene built from
that demonstration's object pose, and scored.

Methods (``--method``): comma-separated names, each optionally with constructor parameters,
e.g. ``--method 'mc-elmap:stretch_gain=1,n_nodes=150,cartesian,mccb:n_components=3'`` (an
item ``key=value`` belongs to the method before it; grammar in :mod:`experiments.cli`); an
``n_nodes`` parameter overrides the job's :data:`N_NODES`. results.csv gives each row's
canonical spec (``method``, sorted keys) and its parameters as JSON (``params``).

Where it writes (:mod:`experiments.running.outputs`): the full run (``--method all --group both``,
every user and placement, default settings) to ``reports/rail/<skill>``, any other to a run
folder under ``runs/rail/``, unless ``--out``. Episodes run in worker processes
(:mod:`experiments.running.executor`); each finished episode is appended to ``results.csv``
at once, keyed by its identity (:data:`experiments.running.episode_row.KEY_COLUMNS`, code
version included), and
a rerun of the same command skips the episodes the same code finished there (``--force``
reruns them). A crashed episode is its own row and is rerun on resume; Ctrl-C or SIGTERM
keeps every finished row, prints the command that resumes and exits 130. ``README.md`` and
the figures are rebuilt at the end from every row of the current code in the folder;
``--record PATH.rrd`` writes a Rerun recording of the episodes run (to ``PATH-2.rrd``... if
``PATH`` exists: an earlier run's recording is never overwritten); ``--video DIR`` renders them
to MP4s (:mod:`experiments.recording.video`); ``--record-episodes`` chooses which
(:mod:`experiments.recording.selection`).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from envs.skill import UnknownSkillError, get_skill, skill_names
from experiments.cli import (
    HelpFormatter,
    MethodSpec,
    expect_truncated_em,
    fail,
    parse_method_specs,
)
from experiments.data import rail as rail_data
from experiments.recording import selection as capture
from experiments.running.code_version import code_version
from experiments.running.episode_row import KEY_COLUMNS, result_columns
from experiments.running.episodes import (
    EpisodeOutcome,
    EpisodeSpec,
    load_outcome,
    plot_data_path,
    run_episodes,
)
from experiments.running.executor import (
    INTERRUPT_EXIT_STATUS,
    Interrupted,
    local_executor,
    single_blas_thread,
)
from experiments.running.outputs import (
    OutputError,
    check_output_dir,
    check_output_file,
    free_path,
    run_folder,
)
from experiments.running.provenance import command_line, write_run_info
from experiments.running.results import ResultsTable
from mcelmap import Constraint
from mcelmap.baselines import ALL_METHODS, make_method
from mcelmap.errors import ConfigurationError

log = logging.getLogger(__name__)

N_NODES = 100
SMOKE_EPISODES = 2
#: The training groupings (``--group``), in report order.
GROUPINGS = ("start", "placement")
#: The simulation modes (``--mode``) and tool orientations (``--orientation``).
MODES = ("dynamic", "kinematic")
ORIENTATIONS = ("down", "demo")
#: The ``start_group`` of a model fitted over every start pose.
ALL_STARTS = "all"


@dataclass(frozen=True)
class JobOptions:
    """What one invocation of the job runs (parsed from the command line)."""

    skill: str
    methods: tuple[MethodSpec, ...]
    configs: tuple[int, ...] | None
    users: tuple[int, ...] | None
    test_users: tuple[int, ...] | None
    data_dir: Path | None
    out: Path
    record: Path | None
    jobs: int
    seed: int
    smoke: bool
    mode: str
    orientation: str
    letter: str | None = None
    methods_given: bool = True
    groupings: tuple[str, ...] = ("start",)
    force: bool = False
    drop_other_versions: bool = False
    #: The command-line arguments, for the resume command and the report.
    argv: tuple[str, ...] = ()
    #: ``--video DIR``: render the captured episodes to MP4s there.
    video: Path | None = None
    #: ``--record-episodes``: the episodes ``--record`` and ``--video`` capture (None: all).
    record_episodes: capture.EpisodeSelection | None = None


def parse_ids(text: str | None, flag: str) -> tuple[int, ...] | None:
    """``"1,2,3"`` -> (1, 2, 3); None stays None; anything else is a clear CLI error."""
    if text is None:
        return None
    try:
        ids = tuple(int(item) for item in text.split(",") if item.strip())
    except ValueError:
        raise SystemExit(f"error: {flag} takes comma-separated integers, got {text!r}") from None
    if not ids:
        raise SystemExit(f"error: {flag} is empty")
    return ids


def parse_methods(text: str) -> tuple[MethodSpec, ...]:
    """``--method`` text -> method specs (``all`` is every method); bad input exits (code 2)."""
    return parse_method_specs(text, "--method", ALL_METHODS)


def training_groups(
    skill: str, demos: Sequence[rail_data.Demonstration], grouping: str
) -> dict[tuple[int, str], list[rail_data.Demonstration]]:
    """The demonstrations each model learns from (and is tested on), keyed by (configuration,
    start group), keys ascending, order kept. ``grouping="start"``: start group
    ``str(start_pose)``, except for skills with ``pooled_starts``; ``"placement"`` (and the
    pooled skills): :data:`ALL_STARTS`."""
    if grouping not in GROUPINGS:
        raise ValueError(f"grouping must be one of {GROUPINGS}, got {grouping!r}")
    per_start = grouping == "start" and not get_skill(skill).pooled_starts
    groups: dict[tuple[int, str], list[rail_data.Demonstration]] = {}
    for demo in demos:
        start = str(demo.start_pose) if per_start else ALL_STARTS
        groups.setdefault((demo.configuration, start), []).append(demo)
    return dict(sorted(groups.items()))


def scene_goal(train: Sequence[rail_data.Demonstration], demo: rail_data.Demonstration):
    """The goal for an unseen user: the learned demonstrations' mean end point relative to
    their object, placed at ``demo``'s object (positions only; objects stand upright)."""
    offsets = np.array([d.pos[-1] - d.obj_position for d in train])
    return demo.obj_position + offsets.mean(axis=0)


def plan_episodes(
    options: JobOptions, demos: list[rail_data.Demonstration]
) -> tuple[list[EpisodeSpec], dict]:
    """Fit each method per training group and reproduce from each test demonstration's start.

    Returns the episodes and the fits, keyed by (grouping, configuration, start group, method
    spec): ``{"model", "train", "seconds", "params"}``.
    """
    train_users = set(options.users) if options.users else {d.user for d in demos}
    test_users = set(options.test_users) if options.test_users else train_users
    configs = sorted({d.configuration for d in demos})
    if options.configs is not None:
        missing = sorted(set(options.configs) - set(configs))
        if missing:
            raise SystemExit(
                f"error: --config {missing}: {options.skill} has configurations {configs}"
            )
        configs = sorted(options.configs)
    elif options.smoke:
        configs = configs[:1]
    specs, fits = [], {}
    for grouping in options.groupings:
        groups = {
            key: group
            for key, group in training_groups(options.skill, demos, grouping).items()
            if key[0] in configs
        }
        if options.smoke:
            groups = dict(list(groups.items())[:1])
        for (config, start_group), group in groups.items():
            train = [d for d in group if d.user in train_users]
            tests = [d for d in group if d.user in test_users]
            if not train:
                where = "" if start_group == ALL_STARTS else f", start pose {start_group}"
                raise SystemExit(f"error: no demonstrations of users {sorted(train_users)} in "
                                 f"configuration {config}{where}")  # fmt: skip
            if options.smoke:
                tests = tests[:SMOKE_EPISODES]
            for method in options.methods:
                start = time.perf_counter()
                model = make_method(
                    method.name, n_nodes=N_NODES, seed=options.seed, params=method.kwargs
                ).fit([d.pos for d in train])
                fit_seconds = time.perf_counter() - start
                fits[grouping, config, start_group, method.spec] = {
                    "model": model, "train": train, "seconds": fit_seconds,
                    "params": method.kwargs,
                }  # fmt: skip
                for demo in tests:
                    goal = demo.pos[-1] if demo.user in train_users else scene_goal(train, demo)
                    path = model.reproduce([Constraint(0, demo.pos[0]), Constraint(-1, goal)])
                    specs.append(
                        EpisodeSpec(
                            skill=options.skill,
                            config=config,
                            method=method.spec,
                            train_users=tuple(sorted(train_users)),
                            test_user=demo.user,
                            demo=demo.demo,
                            start_pose=demo.start_pose,
                            path=path,
                            obj=demo.obj,
                            demo_times=tuple(d.time for d in train),
                            quats=demo.raw_quat if options.orientation == "demo" else None,
                            demonstration=demo.pos,
                            mode=options.mode,
                            short=options.smoke,
                            record=options.record is not None,
                            fit_seconds=fit_seconds,
                            seed=options.seed,
                            group=grouping,
                            start_group=start_group,
                            params=method.params_json,
                            orientation=options.orientation,
                            code_version=code_version(),
                        )
                    )
    return capture.select(options, specs), fits


def result_order(row: dict) -> tuple:
    """The order of results.csv: grouping, method, placement, start group, user, demonstration."""
    return (GROUPINGS.index(row["group"]) if row["group"] in GROUPINGS else len(GROUPINGS),
            row["method"], row["config"], row["start_group"], int(row["test_user"] or 0),
            int(row["demo"] or 0), row["code_version"])  # fmt: skip


def resume_command(options: JobOptions) -> str:
    """The command that resumes this run (its own arguments, with its output folder)."""
    argv = list(options.argv)
    if "--out" not in argv and not any(a.startswith("--out=") for a in argv):
        argv += ["--out", str(options.out)]
    return command_line("rail", argv)


def run_job(options: JobOptions) -> int:
    """Fit, plan, run the episodes not yet in ``options.out/results.csv``, write the report."""
    data_dir = rail_data.find_or_download(options.data_dir)
    # Without --users the job learns from every user present, so it loads them all.
    users = sorted({*options.users, *(options.test_users or ())}) if options.users else None
    demos = rail_data.load_skill(data_dir, get_skill(options.skill).data, users=users)
    specs, fits = plan_episodes(options, demos)
    columns = result_columns(options.skill)
    table = ResultsTable(options.out / "results.csv", columns, KEY_COLUMNS)
    keys = [table.key(spec.identity()) for spec in specs]
    todo = [i for i, key in enumerate(keys) if options.force or not table.done(key)]
    if len(todo) < len(specs):
        log.warning("%d of %d episodes are already in %s (same code, %s): skipped (--force "
                    "reruns them)", len(specs) - len(todo), len(specs), table.path,
                    code_version())  # fmt: skip
    recorder = None
    if options.record is not None and any(specs[i].record for i in todo):
        from experiments.recording.recorder import RunRecorder

        record = free_path(options.record)
        if record != options.record:
            log.warning("--record %s exists: recording to %s", options.record, record)
        recorder = RunRecorder(record, application_id=f"mcelmap-rail-{options.skill}")
    fresh: list[EpisodeOutcome] = []

    def finished(outcome: EpisodeOutcome) -> None:
        if recorder is not None and outcome.recording is not None:
            recorder.log_episode(outcome.recording)
        fresh.append(outcome)

    started = time.perf_counter()
    try:
        run_episodes([specs[i] for i in todo], [keys[i] for i in todo], table, options.out,
                     local_executor(options.jobs), f"{options.skill} episodes",
                     on_outcome=finished)  # fmt: skip
    except Interrupted as stop:
        table.save(result_order)
        print(f"interrupted ({stop.signal_name}): {stop.finished} of {stop.total} episodes "
              f"finished and kept in {table.path}; the report was not rebuilt. Resume with:\n"
              f"  {resume_command(options)}", file=sys.stderr)  # fmt: skip
        return INTERRUPT_EXIT_STATUS
    finally:
        if recorder is not None:
            recorder.close()
    if options.drop_other_versions:
        dropped = table.drop_other_versions(code_version())
        log.warning("dropped %d rows of other code versions from %s", dropped, table.path)
    table.save(result_order)
    elapsed = time.perf_counter() - started
    from experiments.reporting.rail import RunFacts, summary_table, write_report

    # The report is of every row the current code made here, this run's and earlier ones'.
    current = sorted((r for r in table.rows if r["code_version"] == code_version()),
                     key=result_order)  # fmt: skip
    outcomes = [load_outcome(r, plot_data_path(options.out, table.key(r))) for r in current]
    facts = RunFacts(command=command_line("rail", options.argv), groupings=options.groupings,
                     jobs=options.jobs, mode=options.mode, elapsed=elapsed, ran=len(todo),
                     other_versions=len(table.rows) - len(current),
                     record=recorder.path if recorder else None)  # fmt: skip
    write_report(options.out, options.skill, outcomes, fits, facts)
    write_run_info(options.out, "rail", options.argv, elapsed_seconds=round(elapsed, 1),
                   jobs=options.jobs, episodes=len(outcomes), ran=len(todo),
                   other_versions=len(table.rows) - len(current),
                   recording=str(recorder.path) if recorder else None)  # fmt: skip
    print(summary_table(outcomes, get_skill(options.skill)))
    videos = sum(bool(outcome.video) for outcome in fresh)
    print(f"{len(todo)} episodes run in {elapsed:.1f} s, {len(specs) - len(todo)} already done; "
          f"wrote {options.out}/" + (f" and {recorder.path}" if recorder else "")
          + (f" and {videos} videos in {options.video}/" if options.video else ""))  # fmt: skip
    return 0


def summarise(args: argparse.Namespace) -> int:
    """``summary``: rebuild REPORTS/README.md from REPORTS/<skill>/results.csv."""
    from experiments.reporting.rail import write_index

    try:
        print(f"wrote {write_index(args.reports)}")
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


RUN_TEXT = (
    "Fit each method per training group, reproduce from every test demonstration's start, run "
    "the episodes on the simulated UR5e, write the report (python -m experiments.rail --help "
    "says more)."
)
#: The job's subcommands; ``run`` is the default (``python -m experiments.rail --skill press``).
COMMANDS = ("run", "download", "summary")


def build_parser() -> argparse.ArgumentParser:
    """The job's command line: ``run`` (the default), ``download`` and ``summary``."""
    parser = argparse.ArgumentParser(
        prog="python -m experiments.rail",
        description=__doc__,
        formatter_class=HelpFormatter,
        epilog="run is the default command: python -m experiments.rail --skill press is "
        "python -m experiments.rail run --skill press; 'run --help' lists its options.",
    )
    commands = parser.add_subparsers(dest="command", metavar="{run,download,summary}")
    add_run_arguments(
        commands.add_parser(
            "run",
            help="fit, reproduce from every start, run the episodes on the UR5e, report",
            description=RUN_TEXT,
            formatter_class=HelpFormatter,
        )
    )
    rail_data.add_download_arguments(
        commands.add_parser(
            "download",
            help="fetch the RAIL demonstrations, verified by SHA-256, into the cache",
            description="Fetch the RAIL demonstrations, verified by SHA-256, into a cache "
            "directory (resumable).",
            formatter_class=HelpFormatter,
        )
    )
    summary = commands.add_parser(
        "summary",
        help="rebuild reports/rail/README.md: every method's success on every skill",
        description=summarise.__doc__,
        formatter_class=HelpFormatter,
    )
    summary.add_argument("--reports", type=Path, default=Path("reports/rail"),
                         help="the folder of the per-skill runs")  # fmt: skip
    return parser


def skill_argument(text: str) -> str:
    """``--skill``: a registered skill's name (a plug-in ``package.module:NAME`` is imported
    and registered); an unknown one is a one-line usage error."""
    try:
        return get_skill(text).name
    except UnknownSkillError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``run``."""
    parser.add_argument("--skill", required=True, type=skill_argument, metavar="SKILL",
                        help=f"one of {', '.join(skill_names())}, or package.module:NAME for a "
                        "skill defined elsewhere (an envs.skill.Skill)")  # fmt: skip
    parser.add_argument(
        "--method",
        metavar="SPEC",
        help=f"all, or comma-separated methods of: {', '.join(ALL_METHODS)}; each may take "
        "constructor parameters, e.g. 'mc-elmap:stretch_gain=1,n_nodes=150,cartesian' (an "
        "item key=value belongs to the method before it; values are Python literals) "
        "(default mc-elmap; with --letter mc-elmap,cartesian)",
    )
    parser.add_argument(
        "--group",
        default="start",
        choices=(*GROUPINGS, "both"),
        help="training groups: start (the paper's protocol): one model per object "
        "placement and start pose; placement: one model per placement over all three starts; "
        "both: the two side by side (WRITING: one model over all its demonstrations)",
    )
    parser.add_argument("--config", default="all",
                        help="task configuration (object placement): 0, 1 or all")  # fmt: skip
    parser.add_argument("--users", help="users to learn from, e.g. 1,2,3 (default: all)")
    parser.add_argument("--test-users", help="users whose start poses are reproduced "
                        "(default: the --users)")  # fmt: skip
    rail_data.add_data_dir_argument(parser)
    parser.add_argument("--out", type=Path,
                        help="output directory (default: reports/rail/<skill> for the full run, "
                        "--method all --group both with the default settings; else a folder "
                        "under runs/rail/ named after the options)")  # fmt: skip
    parser.add_argument("--record", type=Path, metavar="PATH.rrd", help="write a Rerun recording")
    parser.add_argument("--record-episodes", metavar="SELECTION", help=capture.SELECTION_HELP)
    parser.add_argument("--video", type=Path, metavar="DIR",
                        help="render each episode run (or each of --record-episodes) headless to "
                        "DIR/<entity path with / as __>.mp4, 30 fps; with --record the videos "
                        "are embedded in the recording too")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="worker processes (capped at the number of episodes)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the randomised methods (MCCB's mixture initialisation); "
                        "the simulation is deterministic")  # fmt: skip
    parser.add_argument(
        "--smoke",
        action="store_true",
        help=f"the first training group only, {SMOKE_EPISODES} of its demonstrations, short "
        "(for CI)",
    )
    parser.add_argument("--mode", default="dynamic", choices=MODES,
                        help="dynamic: position servos and contact physics move the arm and "
                        "the props; kinematic: the arm is placed on the IK solution, props do "
                        "not move (fast tracking checks)")  # fmt: skip
    parser.add_argument("--orientation", default="down", choices=ORIENTATIONS,
                        help="tool orientation: straight down, or the demonstration's "
                        "(slerp of its raw end-effector quaternions)")  # fmt: skip
    parser.add_argument("--letter", help="with --skill write: a LASA shape drawn on the board")
    parser.add_argument(
        "--force", action="store_true", help="rerun episodes already in results.csv (default: skip)"
    )
    parser.add_argument("--drop-other-versions", action="store_true",
                        help="after the run, remove from results.csv the rows of other code "
                        "versions (kept otherwise)")  # fmt: skip


def is_full_run(options: JobOptions) -> bool:
    """Whether the run is the documented full one, whose report lives in ``reports/rail``:
    every method, both groupings, every user and placement, the default settings."""
    return (
        options.letter is None
        and tuple(m.spec for m in options.methods) == ALL_METHODS
        and options.groupings == GROUPINGS
        and options.users is None
        and options.test_users is None
        and options.configs is None
        and not options.smoke
        and (options.seed, options.mode, options.orientation) == (0, "dynamic", "down")
    )


def describe_run(options: JobOptions) -> str:
    """The options that decide the results, as text (names the run folder)."""
    parts = [options.skill, *(f"letter={options.letter}",) * bool(options.letter),
             "group=" + "+".join(options.groupings),
             "method=" + "+".join(m.spec for m in options.methods)]  # fmt: skip
    for name in ("users", "test_users", "configs"):
        value = getattr(options, name)
        if value is not None:
            parts.append(f"{name}={'+'.join(map(str, value))}")
    defaults = {"seed": 0, "mode": "dynamic", "orientation": "down"}
    parts += [f"{k}={getattr(options, k)}" for k, v in defaults.items() if getattr(options, k) != v]
    return " ".join(parts + ["smoke"] * options.smoke)


def default_out(options: JobOptions) -> Path:
    """``reports/rail/<skill>`` (or ``write_<letter>``) for a full run, else a run folder."""
    name = f"write_{options.letter}" if options.letter else options.skill
    full = options.letter is not None and not options.methods_given and not options.smoke
    if is_full_run(options) or (full and (options.seed, options.mode) == (0, "dynamic")):
        return Path("reports/rail") / name
    return run_folder("rail", describe_run(options))


SEED_LIMIT = 2**32


def parse_options(argv: list[str]) -> JobOptions:
    """The job's options from the arguments of ``run``, every flag checked (output paths
    included) before any work; a bad one exits with one line naming it (status 2)."""
    parser = argparse.ArgumentParser(prog="python -m experiments.rail run", description=RUN_TEXT,
                                     formatter_class=HelpFormatter)  # fmt: skip
    add_run_arguments(parser)
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    if not 0 <= args.seed < SEED_LIMIT:
        parser.error(f"--seed must be in 0..{SEED_LIMIT - 1}, got {args.seed}")
    if args.letter and args.skill != "write":
        parser.error("--letter needs --skill write")
    if args.letter:
        from mcelmap.lasa import UnknownShapeError, load_shape

        try:
            load_shape(args.letter)
        except UnknownShapeError as exc:
            parser.error(f"--letter: {exc}")
    if args.record is not None and args.record.suffix != ".rrd":
        parser.error(f"--record {args.record}: the file name must end in .rrd")
    if args.record_episodes is not None and args.record is None and args.video is None:
        raise fail("--record-episodes needs --record or --video")
    configs = None if args.config == "all" else parse_ids(args.config, "--config")
    options = JobOptions(
        skill=args.skill,
        methods=parse_methods(
            args.method
            if args.method is not None
            else ("mc-elmap,cartesian" if args.letter else "mc-elmap")
        ),
        groupings=GROUPINGS if args.group == "both" else (args.group,),
        methods_given=args.method is not None,
        configs=configs,
        users=parse_ids(args.users, "--users"),
        test_users=parse_ids(args.test_users, "--test-users"),
        data_dir=args.data_dir,
        out=Path("."),
        record=args.record,
        jobs=args.jobs,
        seed=args.seed,
        smoke=args.smoke,
        mode=args.mode,
        orientation=args.orientation,
        letter=args.letter,
        force=args.force,
        drop_other_versions=args.drop_other_versions,
        argv=tuple(argv),
        video=args.video,
        record_episodes=capture.parse_selection(args.record_episodes, "--record-episodes"),
    )
    options = dataclasses.replace(options, out=args.out or default_out(options))
    try:
        check_output_dir(options.out, "--out")
        if options.record is not None:
            check_output_file(options.record, "--record")
        if options.video is not None:
            check_output_dir(options.video, "--video")
    except OutputError as exc:
        raise fail(str(exc)) from None
    return options


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    expect_truncated_em()
    single_blas_thread()
    if not argv or argv[0] not in (*COMMANDS, "-h", "--help"):
        argv = ["run", *argv]
    if argv[0] in ("download", "summary", "-h", "--help"):
        args = build_parser().parse_args(argv)
        return rail_data.run_download(args) if args.command == "download" else summarise(args)
    options = parse_options(argv[1:])
    try:
        if options.letter:
            from experiments.protocols.letters import run_letter

            return run_letter(options)
        return run_job(options)
    except ConfigurationError as exc:  # a parameter value only the fit could check
        print(f"error: --method: {exc}", file=sys.stderr)
        return 2
    except rail_data.RailDataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # before any episode ran (the episodes handle their own)
        print("interrupted before any episode ran: nothing was written", file=sys.stderr)
        return INTERRUPT_EXIT_STATUS


if __name__ == "__main__":
    raise SystemExit(main())
