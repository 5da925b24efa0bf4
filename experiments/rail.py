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

Episodes run in parallel processes; each finished episode is appended to ``results.csv`` at
once, so an interrupted run keeps what it finished. ``README.md`` and the figures are written
at the end; ``--record PATH.rrd`` writes a Rerun recording of every episode.
"""

from __future__ import annotations

import argparse
import csv
import logging
import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from experiments.cli import MethodSpec, parse_method_specs
from experiments.data import rail as rail_data
from experiments.episodes import EpisodeOutcome, EpisodeSpec, result_columns, run_spec
from mcelmap import Constraint
from mcelmap.baselines import ALL_METHODS, make_method
from mcelmap.errors import ConfigurationError

log = logging.getLogger(__name__)

SKILLS = {"press": "PRESSING", "push": "PUSHING", "reach": "REACHING", "write": "WRITING"}
N_NODES = 100
SMOKE_EPISODES = 2
#: The training groupings (``--group``), in report order.
GROUPINGS = ("start", "placement")
#: Skills whose start poses are pooled in the ``start`` grouping (see the module doc).
POOLED_START_SKILLS = frozenset({"write"})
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
    ``str(start_pose)``, except for :data:`POOLED_START_SKILLS`; ``"placement"`` (and the
    pooled skills): :data:`ALL_STARTS`."""
    if grouping not in GROUPINGS:
        raise ValueError(f"grouping must be one of {GROUPINGS}, got {grouping!r}")
    per_start = grouping == "start" and skill not in POOLED_START_SKILLS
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
                f"error: --config {missing}: {SKILLS[options.skill]} has configurations {configs}"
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
                        )
                    )
    return specs, fits


def run_job(options: JobOptions) -> int:
    data_dir = resolve_or_download(options.data_dir)
    # Without --users the job learns from every user present, so it loads them all.
    users = sorted({*options.users, *(options.test_users or ())}) if options.users else None
    demos = rail_data.load_skill(data_dir, SKILLS[options.skill], users=users)
    specs, fits = plan_episodes(options, demos)
    options.out.mkdir(parents=True, exist_ok=True)
    csv_path = options.out / "results.csv"
    columns = result_columns(options.skill)
    outcomes: list[EpisodeOutcome] = []
    recorder = None
    if options.record is not None:
        from experiments.recording import RunRecorder

        recorder = RunRecorder(options.record, application_id=f"mcelmap-rail-{options.skill}")
    started = time.perf_counter()
    with open(csv_path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        handle.flush()
        with ProcessPoolExecutor(max_workers=options.jobs) as pool:
            futures = [pool.submit(run_spec, spec) for spec in specs]
            for future in tqdm(as_completed(futures), total=len(futures),
                               desc=f"{options.skill} episodes", file=sys.stderr):  # fmt: skip
                outcome = future.result()
                writer.writerow(outcome.row)
                handle.flush()
                if recorder is not None and outcome.recording is not None:
                    recorder.log_episode(outcome.recording)
                outcomes.append(outcome)
    if recorder is not None:
        recorder.close()
    elapsed = time.perf_counter() - started
    from experiments.rail_report import summary_table, write_report

    write_report(options, outcomes, fits, elapsed)
    print(summary_table(outcomes))
    print(f"{len(outcomes)} episodes in {elapsed:.1f} s; wrote {options.out}/"
          + (f" and {options.record}" if options.record else ""))  # fmt: skip
    return 0


def resolve_or_download(flag: Path | None) -> Path:
    """The data directory; with none given and nothing cached, download it first."""
    try:
        return rail_data.resolve_data_dir(flag)
    except rail_data.RailDataNotFoundError:
        if flag is not None or os.environ.get(rail_data.ENV_VAR):
            raise
    log.warning("no RAIL data given or cached: downloading it (python -m experiments.rail "
                "download)")  # fmt: skip
    return rail_data.download()


def summarise(argv: list[str]) -> int:
    """``summary [--reports DIR]``: rebuild DIR/README.md from DIR/<skill>/results.csv."""
    from experiments.rail_report import write_index

    parser = argparse.ArgumentParser(prog="python -m experiments.rail summary",
                                     description=summarise.__doc__)  # fmt: skip
    parser.add_argument("--reports", type=Path, default=Path("reports/rail"))
    args = parser.parse_args(argv)
    try:
        print(f"wrote {write_index(args.reports)}")
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.rail",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--skill", required=True, choices=sorted(SKILLS))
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
        help="training groups: start (default, the paper's protocol): one model per object "
        "placement and start pose; placement: one model per placement over all three starts; "
        "both: the two side by side (WRITING: one model over all its demonstrations)",
    )
    parser.add_argument("--config", default="all",
                        help="task configuration: 0, 1 or all (default)")  # fmt: skip
    parser.add_argument("--users", help="users to learn from, e.g. 1,2,3 (default: all)")
    parser.add_argument("--test-users", help="users whose start poses are reproduced "
                        "(default: the --users)")  # fmt: skip
    rail_data.add_data_dir_argument(parser)
    parser.add_argument("--out", type=Path, help="output directory (default reports/rail/<skill>)")
    parser.add_argument("--record", type=Path, metavar="PATH.rrd", help="write a Rerun recording")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="processes")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the randomised methods (MCCB's mixture initialisation); "
                        "the simulation is deterministic")  # fmt: skip
    parser.add_argument(
        "--smoke",
        action="store_true",
        help=f"the first training group only, {SMOKE_EPISODES} of its demonstrations, short "
        "(for CI)",
    )
    parser.add_argument("--mode", default="dynamic", choices=("dynamic", "kinematic"))
    parser.add_argument("--orientation", default="down", choices=("down", "demo"),
                        help="tool orientation: straight down, or the demonstration's "
                        "(slerp of its raw end-effector quaternions)")  # fmt: skip
    parser.add_argument("--letter", help="with --skill write: a LASA shape drawn on the board")
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if argv[:1] == ["download"]:
        return rail_data.main_download(argv[1:])
    if argv[:1] == ["summary"]:
        return summarise(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    if args.letter and args.skill != "write":
        parser.error("--letter needs --skill write")
    if args.record is not None and args.record.suffix != ".rrd":
        parser.error(f"--record {args.record}: the file name must end in .rrd")
    configs = None if args.config == "all" else parse_ids(args.config, "--config")
    out = args.out or Path("reports/rail") / (f"write_{args.letter}" if args.letter else args.skill)
    options = JobOptions(
        skill=args.skill,
        methods=parse_methods("mc-elmap" if args.method is None else args.method),
        groupings=GROUPINGS if args.group == "both" else (args.group,),
        methods_given=args.method is not None,
        configs=configs,
        users=parse_ids(args.users, "--users"),
        test_users=parse_ids(args.test_users, "--test-users"),
        data_dir=args.data_dir,
        out=out,
        record=args.record,
        jobs=args.jobs,
        seed=args.seed,
        smoke=args.smoke,
        mode=args.mode,
        orientation=args.orientation,
        letter=args.letter,
    )
    try:
        if options.letter:
            from experiments.letters import run_letter

            return run_letter(options)
        return run_job(options)
    except ConfigurationError as exc:  # a parameter value only the fit could check
        print(f"error: --method: {exc}", file=sys.stderr)
        return 2
    except rail_data.RailDataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
