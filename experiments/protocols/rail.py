"""The RAIL protocol as a value: what a run learns from, what it reproduces, how it is run.

:class:`RailProtocol` is everything that decides a RAIL run's results (the skill, methods,
training groupings, users, test users, object placements, seed, simulation mode, tool
orientation, smoke); :func:`plan` turns it and the demonstrations into the fitted models
(:class:`FitRecord`) and the episodes to run (:class:`experiments.running.episodes.EpisodeSpec`).
The command line (:mod:`experiments.rail`) only parses into it.

Training groups (``groupings``): each user demonstrates every skill but WRITING from three
start poses (``start_pose = demo // 2``) at two object placements (``placement = demo % 2``).

* ``start`` (the paper's protocol): one model per placement and start pose, fitted to the
  users' demonstrations from that start at that placement.
* ``placement``: one model per placement over all three start poses (a harder generalisation:
  one path shape has to serve starts 20 cm or more apart).

WRITING has one placement, and each of its demonstrations starts at its own point, 3-4 cm from
the others on the board: a model per start would learn from one demonstration per user, so
both groupings fit one model over all its demonstrations (start group :data:`ALL_STARTS`).

Each method is fitted per group; then for every demonstration of the test users in that group
it reproduces the skill with the initial node at the demonstration's start and the final node
at its end (as the paper does). Each (group, method) is fitted and reproduced in a worker
process (:func:`run_fits`, with a time limit), never in the job's own: a method that raises,
returns None or a path that is not finite or not (M, 3), hangs or kills its process gives that
group's episodes crash rows with the reason (``fit raised ValueError: ...``, ``reproduce
returned None``, ``path has NaN``, ``fit timed out after 600 s``...) and the job goes on. A
test user whose demonstrations were not learned from is reproduced by the model of its own
placement and start pose; its goal comes from the scene (:func:`scene_goal`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from envs import get_skill
from envs.config import MODES
from experiments.cli import MethodSpec
from experiments.data.rail import Demonstration
from experiments.errors import UsageError
from experiments.protocols.paths import path_problem
from experiments.running.code_version import code_version, plugin_modules
from experiments.running.episodes import EpisodeSpec
from experiments.running.executor import FIT_TIMEOUT, Executor, Interrupted, local_executor
from mcelmap import Constraint
from mcelmap.baselines import PathMethod, make_method

#: The map size every method is fitted with (a method's own ``n_nodes`` parameter wins).
N_NODES = 100
#: Test demonstrations per training group in a smoke run.
SMOKE_EPISODES = 2
#: The training groupings, in report order.
GROUPINGS = ("start", "placement")
#: The tool orientations (the simulation modes are envs': :data:`envs.config.MODES`).
ORIENTATIONS = ("down", "demo")
#: The ``start_group`` of a model fitted over every start pose.
ALL_STARTS = "all"


class ProtocolError(UsageError, ValueError):
    """A protocol that cannot be planned on the data it was given (a placement or user the
    data does not have); the message names the option."""


@dataclass(frozen=True)
class RailProtocol:
    """What a RAIL run learns from and reproduces (see the module doc).

    ``users`` learn (None: every user in the data), ``test_users`` are reproduced (None: the
    ``users``), ``placements`` are run (None: every one; a smoke run the first).
    """

    skill: str
    methods: tuple[MethodSpec, ...]
    groupings: tuple[str, ...] = ("start",)
    users: tuple[int, ...] | None = None
    test_users: tuple[int, ...] | None = None
    placements: tuple[int, ...] | None = None
    seed: int = 0
    mode: str = "dynamic"
    orientation: str = "down"
    smoke: bool = False

    def __post_init__(self) -> None:
        checks = (("groupings", self.groupings, GROUPINGS), ("mode", (self.mode,), MODES),
                  ("orientation", (self.orientation,), ORIENTATIONS))  # fmt: skip
        for name, value, allowed in checks:
            bad = [v for v in value if v not in allowed]
            if bad or not value:
                raise ValueError(f"{name}: {bad or value!r} not of {', '.join(allowed)}")

    @property
    def code_version(self) -> str:
        """The code version of this protocol's rows: this package's and its plug-ins'
        (:func:`experiments.running.code_version.code_version`)."""
        return code_version(plugin_modules([m.name for m in self.methods], get_skill(self.skill)))

    @property
    def loaded_users(self) -> list[int] | None:
        """The users whose data the plan needs (None: every user present)."""
        if self.users is None:
            return None
        return sorted({*self.users, *(self.test_users or ())})

    def describe(self) -> str:
        """The options that decide the results, as text (names a run folder)."""
        parts = [self.skill, "group=" + "+".join(self.groupings),
                 "method=" + "+".join(m.spec for m in self.methods)]  # fmt: skip
        for name in ("users", "test_users", "placements"):
            value = getattr(self, name)
            if value is not None:
                parts.append(f"{name}={'+'.join(map(str, value))}")
        parts += [f"{k}={getattr(self, k)}" for k in ("seed", "mode", "orientation")
                  if getattr(self, k) != DEFAULTS[k]]  # fmt: skip
        return " ".join(parts + ["smoke"] * self.smoke)


#: The protocol's defaults, by field: the one place the command line and sweep files take
#: theirs from.
DEFAULTS = {f.name: f.default for f in dataclasses.fields(RailProtocol)
            if f.default is not dataclasses.MISSING}  # fmt: skip
#: The method a run fits when none is given.
DEFAULT_METHOD = "mc-elmap"


@dataclass(frozen=True)
class FitRecord:
    """One fitted model: its training group, method, the demonstrations it learned from and
    the fit's wall time (s)."""

    grouping: str
    placement: int
    start_group: str
    method: MethodSpec
    model: PathMethod
    train: tuple[Demonstration, ...]
    seconds: float

    @property
    def key(self) -> tuple[str, int, str, str]:
        """(grouping, placement, start group, method spec): how a run's fits are keyed."""
        return self.grouping, self.placement, self.start_group, self.method.spec


def training_groups(
    skill: str, demos: Sequence[Demonstration], grouping: str
) -> dict[tuple[int, str], list[Demonstration]]:
    """The demonstrations each model learns from (and is tested on), keyed by (placement,
    start group), keys ascending, order kept. ``grouping="start"``: start group
    ``str(start_pose)``, except for skills with ``pooled_starts``; ``"placement"`` (and the
    pooled skills): :data:`ALL_STARTS`."""
    if grouping not in GROUPINGS:
        raise ValueError(f"grouping must be one of {GROUPINGS}, got {grouping!r}")
    per_start = grouping == "start" and not get_skill(skill).pooled_starts
    groups: dict[tuple[int, str], list[Demonstration]] = {}
    for demo in demos:
        start = str(demo.start_pose) if per_start else ALL_STARTS
        groups.setdefault((demo.placement, start), []).append(demo)
    return dict(sorted(groups.items()))


def scene_goal(train: Sequence[Demonstration], demo: Demonstration) -> np.ndarray:
    """The goal (3,) m for an unseen user: the learned demonstrations' mean end point relative
    to their object, placed at ``demo``'s object (positions only; objects stand upright)."""
    offsets = np.array([d.pos[-1] - d.obj_position for d in train])
    return demo.obj_position + offsets.mean(axis=0)


def _placements(protocol: RailProtocol, demos: Sequence[Demonstration]) -> list[int]:
    present = sorted({d.placement for d in demos})
    if protocol.placements is None:
        return present[:1] if protocol.smoke else present
    missing = sorted(set(protocol.placements) - set(present))
    if missing:
        raise ProtocolError(f"--placement {missing}: {protocol.skill} has placements {present}")
    return sorted(protocol.placements)


def _groups(protocol: RailProtocol, demos: Sequence[Demonstration], grouping: str) -> dict:
    placements = _placements(protocol, demos)
    groups = {key: group for key, group in training_groups(protocol.skill, demos, grouping).items()
              if key[0] in placements}  # fmt: skip
    return dict(list(groups.items())[:1]) if protocol.smoke else groups


def fit(method: MethodSpec, train: Sequence[Demonstration], seed: int) -> tuple[PathMethod, float]:
    """``method`` fitted to the positions of ``train``; the model and the fit's wall time, s."""
    start = time.perf_counter()
    model = make_method(method.name, n_nodes=N_NODES, seed=seed, params=method.kwargs)
    model.fit([d.pos for d in train])
    return model, time.perf_counter() - start


@dataclass(frozen=True)
class FitTask:
    """One fit for a worker: ``method`` (``n_nodes`` nodes, ``seed``) fitted to ``demos``
    (each (T, D)), then one reproduction per constraint list of ``constraints``."""

    method: MethodSpec
    demos: tuple[np.ndarray, ...]
    seed: int
    constraints: tuple[tuple[Constraint, ...], ...]
    n_nodes: int = N_NODES


@dataclass(frozen=True)
class FitOutcome:
    """What a fit gives back: the model (None if the fit failed), the fit's wall time (s; NaN
    when the worker died or timed out), and per reproduction its path or, as a string, why
    there is none (``fault``, if set, is the whole fit's and there are no paths)."""

    model: PathMethod | None
    seconds: float
    paths: tuple[np.ndarray | str, ...] = ()
    fault: str = ""

    def path(self, index: int) -> np.ndarray | str:
        """Reproduction ``index``'s path, or the reason it has none."""
        return self.fault or self.paths[index]


def _raised(what: str, exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{what} raised {type(exc).__name__}" + (f": {text[0][:300]}" if text else "")


def fit_and_reproduce(task: FitTask) -> FitOutcome:
    """Fit ``task``'s method and reproduce each of its constraint lists (in a worker process:
    :func:`run_fits`); a failure is the outcome's reason, never an exception."""
    start = time.perf_counter()
    try:
        model = make_method(task.method.name, n_nodes=task.n_nodes, seed=task.seed,
                            params=task.method.kwargs)  # fmt: skip
        model.fit(list(task.demos))
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - a method's failure is its rows
        return FitOutcome(None, time.perf_counter() - start, fault=_raised("fit", exc))
    seconds = time.perf_counter() - start
    dims = np.asarray(task.demos[0]).shape[1]
    paths = []
    for constraints in task.constraints:
        try:
            path = model.reproduce(list(constraints))
        except (Exception, SystemExit) as exc:  # noqa: BLE001
            paths.append(_raised("reproduce", exc))
            continue
        problem = path_problem(path, dims)
        paths.append(problem or (path if isinstance(path, np.ndarray) else np.asarray(path, float)))
    return FitOutcome(model, seconds, tuple(paths))


def run_fits(tasks: Sequence[FitTask], executor: Executor | None = None) -> list[FitOutcome]:
    """Each task's :class:`FitOutcome`, fitted on ``executor`` (default: one local worker
    process with the limit :data:`FIT_TIMEOUT`); a worker that died or ran out of time is a
    fault of its fit (``fit: worker exited with status 3``, ``fit timed out after 600 s``).
    Ctrl-C or SIGTERM stops the fits and raises KeyboardInterrupt."""
    outcomes: dict[int, FitOutcome] = {}

    def crashed(index: int, reason: str) -> None:
        fault = f"fit {reason}" if reason.startswith("timed out") else f"fit: {reason}"
        outcomes[index] = FitOutcome(None, math.nan, fault=fault)

    executor = executor or local_executor(1, FIT_TIMEOUT)
    try:
        executor(fit_and_reproduce, list(tasks), outcomes.__setitem__, crashed, "fits")
    except Interrupted:  # before any row: the job says it was interrupted (status 130)
        raise KeyboardInterrupt from None
    return [outcomes[i] for i in range(len(tasks))]


@dataclass(frozen=True)
class _GroupFit:
    """A planned fit of a protocol: its training group, method, learned and tested
    demonstrations, and each test's goal."""

    grouping: str
    placement: int
    start_group: str
    method: MethodSpec
    train: tuple[Demonstration, ...]
    tests: tuple[Demonstration, ...]
    goals: tuple[np.ndarray, ...]
    train_users: tuple[int, ...]


def fit_plan(protocol: RailProtocol, demos: Sequence[Demonstration]) -> list[_GroupFit]:
    """The fits ``protocol`` needs, in plan order (grouping, placement, start group, method).
    Raises :class:`ProtocolError` for a placement or training group the data does not have."""
    train_users = set(protocol.users) if protocol.users else {d.user for d in demos}
    test_users = set(protocol.test_users) if protocol.test_users else train_users
    planned = []
    for grouping in protocol.groupings:
        for (placement, start_group), group in _groups(protocol, demos, grouping).items():
            train = tuple(d for d in group if d.user in train_users)
            tests = [d for d in group if d.user in test_users]
            if not train:
                where = "" if start_group == ALL_STARTS else f", start pose {start_group}"
                raise ProtocolError(f"no demonstrations of users {sorted(train_users)} at "
                                    f"placement {placement}{where}")  # fmt: skip
            if protocol.smoke:
                tests = tests[:SMOKE_EPISODES]
            goals = tuple(d.pos[-1] if d.user in train_users else scene_goal(train, d)
                          for d in tests)  # fmt: skip
            planned += [_GroupFit(grouping, placement, start_group, method, train, tuple(tests),
                                  goals, tuple(sorted(train_users)))
                        for method in protocol.methods]  # fmt: skip
    return planned


def fit_tasks(protocol: RailProtocol, planned: Sequence[_GroupFit]) -> list[FitTask]:
    """The worker tasks of :func:`fit_plan`'s fits: each reproduces from its tests' starts to
    their goals."""
    return [FitTask(g.method, tuple(d.pos for d in g.train), protocol.seed,
                    tuple((Constraint(0, d.pos[0]), Constraint(-1, goal))
                          for d, goal in zip(g.tests, g.goals, strict=True)))
            for g in planned]  # fmt: skip


def assemble(
    protocol: RailProtocol, planned: Sequence[_GroupFit], outcomes: Sequence[FitOutcome]
) -> tuple[list[EpisodeSpec], dict[tuple, FitRecord]]:
    """The episodes and the fits (the fitted ones) of :func:`fit_plan`'s fits and their
    outcomes; an episode without a path carries the reason (:attr:`EpisodeSpec.fault`)."""
    specs, fits = [], {}
    for g, outcome in zip(planned, outcomes, strict=True):
        record = FitRecord(g.grouping, g.placement, g.start_group, g.method, outcome.model,
                           g.train, outcome.seconds)  # fmt: skip
        if outcome.model is not None:
            fits[record.key] = record
        specs += [_episode(protocol, record, demo, g.train_users, outcome.path(i))
                  for i, demo in enumerate(g.tests)]  # fmt: skip
    return specs, fits


def plan(
    protocol: RailProtocol, demos: Sequence[Demonstration], executor: Executor | None = None
) -> tuple[list[EpisodeSpec], dict[tuple, FitRecord]]:
    """Fit each method per training group and reproduce from each test demonstration's start.

    Returns the episodes, in plan order (grouping, placement, start group, method,
    demonstration), and the fits keyed by :attr:`FitRecord.key` (a failed fit has none; its
    episodes carry the reason). The fits run on ``executor`` (:func:`run_fits`). Raises
    :class:`ProtocolError` for a placement or training group the data does not have.
    """
    planned = fit_plan(protocol, demos)
    return assemble(protocol, planned, run_fits(fit_tasks(protocol, planned), executor))


def _episode(
    protocol: RailProtocol, fit: FitRecord, demo: Demonstration, train_users: tuple[int, ...],
    path: np.ndarray | str,
) -> EpisodeSpec:
    """The episode reproducing ``demo``'s start with ``fit``'s model along ``path`` (to its own
    end if its user is one of ``train_users``, else to the scene's goal), or, ``path`` a
    string, the episode that failed for that reason."""
    fault = path if isinstance(path, str) else ""
    return EpisodeSpec(
        skill=protocol.skill,
        placement=fit.placement,
        method=fit.method.spec,
        train_users=tuple(sorted(train_users)),
        test_user=demo.user,
        demo=demo.demo,
        start_pose=demo.start_pose,
        path=np.zeros((0, 3)) if fault else path,
        obj=demo.obj,
        demo_times=tuple(d.time for d in fit.train),
        quats=demo.raw_quat if protocol.orientation == "demo" else None,
        demonstration=demo.pos,
        mode=protocol.mode,
        smoke=protocol.smoke,
        record=False,
        fit_seconds=fit.seconds,
        seed=protocol.seed,
        group=fit.grouping,
        start_group=fit.start_group,
        params=fit.method.params_json,
        orientation=protocol.orientation,
        code_version=protocol.code_version,
        fault=fault,
    )


def result_order(row: dict) -> tuple:
    """The order of a RAIL results.csv: grouping, method, placement, start group, user,
    demonstration, code version."""
    return (GROUPINGS.index(row["group"]) if row["group"] in GROUPINGS else len(GROUPINGS),
            row["method"], row["placement"], row["start_group"], int(row["test_user"] or 0),
            int(row["demo"] or 0), row["code_version"])  # fmt: skip
