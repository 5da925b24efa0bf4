"""The generalisation protocol as a value: how far from its demonstrations each method holds.

:class:`GeneraliseProtocol` is everything that decides a generalisation run's results: the
skill, the methods, the levels of each perturbation axis
(:mod:`experiments.protocols.perturbation`), the episodes per level, the seed, the
simulation mode. :func:`plan` turns it and the demonstrations into the fits and the episodes.

The models are those of the RAIL job's default grouping (one per object placement and start
pose: :func:`experiments.protocols.rail.training_groups`, ``"start"``; WRITING one over all its
demonstrations). Each level has ``episodes`` episodes, dealt round-robin over the training
groups: episode ``e`` is draw ``e // G`` of group ``e % G`` (``G`` groups), and each draw tests
one demonstration of its group (:func:`experiments.protocols.perturbation.tested_index`),
the same at every level. An unperturbed episode (axis ``none``) reproduces the tested
demonstration from its start to its end with the model of the whole group, as the RAIL job
does; a ``start`` episode from the moved start to the end; ``shift`` and ``yaw`` episodes from
the start to the end moved with the object, in the moved scene; a ``demos`` episode with a
model of ``k`` of the group's other demonstrations, to the scene's goal
(:func:`experiments.protocols.rail.scene_goal`), as for an unseen user. Every method runs the
same episodes (the perturbations do not depend on the method), so methods are compared pair
by pair on them.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import envs
from envs import get_skill
from envs.config import MODES
from experiments.cli import MethodSpec
from experiments.data.rail import Demonstration
from experiments.protocols import perturbation
from experiments.protocols.perturbation import AXES, NONE, Perturbation
from experiments.protocols.rail import (
    FitOutcome,
    FitTask,
    ProtocolError,
    run_fits,
    scene_goal,
    training_groups,
)
from experiments.running.code_version import code_version, plugin_modules
from experiments.running.episodes import EpisodeSpec
from experiments.running.executor import Executor
from mcelmap import Constraint

log = logging.getLogger(__name__)

#: The training grouping of the generalisation models (the RAIL job's default).
GROUPING = "start"
#: The methods of the default suite: one of each family (the paper's faces of MC-Elmap and
#: the per-node weightings run with ``--method``).
DEFAULT_METHODS = "mc-elmap,cartesian,uniform,mccb,lte,dmp,promp,promp/default"
#: Episodes per level and method in the default suite: the four skills' suites (2912
#: episodes) run within 20 minutes on 2 cores.
EPISODES_PER_LEVEL = 8
#: The default levels of each axis (in its unit: cm, deg, demonstrations), chosen on a pilot
#: (users 1-8, 6 episodes per level and method, start 10-40 cm, shift 2-20 cm, yaw 5-60 deg,
#: demos 4-1; press, push and reach): no method falls below 50% on press or push from starts
#: up to 40 cm off (DMP and MCCB 6/6) and beyond that most drawn starts are out of the arm's
#: reach (40 cm: 35 redraws for 42 push starts, 91 for 42 reach starts); DMP pushes 5/6 with
#: the block moved 20 cm, and on press and push every method falls below 50% by a 60 deg turn
#: (press already at 30: DMP 0/6). With one demonstration every method keeps 60-100%.
#: Reach's target moves with its goal, so only ProMP's curves fall there (0/6 from 10 cm).
DEFAULT_LEVELS = {
    "start": (10.0, 25.0, 40.0),
    "shift": (2.0, 5.0, 20.0),
    "yaw": (10.0, 30.0, 60.0),
    "demos": (4.0, 2.0, 1.0),
}
#: A smoke run: the first training group, this many episodes per level, the first level of
#: each axis.
SMOKE_EPISODES = 2


@dataclass(frozen=True)
class GeneraliseProtocol:
    """What a generalisation run reproduces (see the module doc). ``levels``: (axis, levels)
    pairs, each axis of :data:`experiments.protocols.perturbation.AXES` at most once."""

    skill: str
    methods: tuple[MethodSpec, ...]
    levels: tuple[tuple[str, tuple[float, ...]], ...] = tuple(DEFAULT_LEVELS.items())
    episodes: int = EPISODES_PER_LEVEL
    seed: int = 0
    mode: str = "dynamic"
    smoke: bool = False

    def __post_init__(self) -> None:
        axes = [axis for axis, _ in self.levels]
        unknown = sorted(set(axes) - set(AXES))
        if unknown or len(set(axes)) != len(axes):
            raise ProtocolError(f"levels: axes {unknown or axes} are not distinct axes of "
                                f"{', '.join(AXES)}")  # fmt: skip
        for axis, levels in self.levels:
            if not levels or any(not np.isfinite(v) or v <= 0 for v in levels):
                raise ProtocolError(f"levels of {axis}: every level must be a number > 0, got "
                                    f"{levels}")  # fmt: skip
            if axis == "demos" and any(v != int(v) for v in levels):
                raise ProtocolError(f"levels of demos: counts of demonstrations, got {levels}")
        if self.episodes < 1:
            raise ProtocolError(f"episodes per level must be >= 1, got {self.episodes}")
        if self.mode not in MODES:
            raise ProtocolError(f"mode: {self.mode!r} is not one of {', '.join(MODES)}")

    @property
    def code_version(self) -> str:
        """The code version of this protocol's rows (this package's and its plug-ins')."""
        return code_version(plugin_modules([m.name for m in self.methods], get_skill(self.skill)))

    @property
    def run_levels(self) -> tuple[tuple[str, tuple[float, ...]], ...]:
        """The levels run: all of them, or in a smoke run the first of each axis."""
        return tuple((a, v[:1]) for a, v in self.levels) if self.smoke else self.levels

    @property
    def run_episodes(self) -> int:
        """Episodes per level and method (fewer in a smoke run)."""
        return min(self.episodes, SMOKE_EPISODES) if self.smoke else self.episodes

    def describe(self) -> str:
        """The options that decide the results, as text (names a run folder)."""
        parts = [self.skill, "method=" + "+".join(m.spec for m in self.methods)]
        if self.levels != tuple(DEFAULT_LEVELS.items()):
            parts += [f"{a}={'+'.join(f'{v:g}' for v in levels)}" for a, levels in self.levels]
        parts += [f"{k}={getattr(self, k)}" for k in ("episodes", "seed", "mode")
                  if getattr(self, k) != DEFAULTS[k]]  # fmt: skip
        return " ".join(parts + ["smoke"] * self.smoke)


#: The protocol's defaults, by field.
DEFAULTS = {f.name: f.default for f in dataclasses.fields(GeneraliseProtocol)
            if f.default is not dataclasses.MISSING}  # fmt: skip


@dataclass(frozen=True)
class Trial:
    """One perturbed reproduction of a group's tested demonstration: what the method is asked
    (start and goal, m) and in which scene (``obj`` (7,), moved)."""

    perturbation: Perturbation
    test: Demonstration
    start: np.ndarray
    goal: np.ndarray
    obj: np.ndarray


@dataclass(frozen=True)
class PlannedFit:
    """A fit of the plan: its group, method, learned demonstrations and its trials."""

    placement: int
    start_group: str
    method: MethodSpec
    train: tuple[Demonstration, ...]
    trials: tuple[Trial, ...]


@dataclass
class SamplerReport:
    """What the start sampler redrew, per (axis, level): counts and the reasons."""

    redrawn: dict[tuple[str, float], list[str]] = dataclasses.field(default_factory=dict)

    def add(self, axis: str, level: float, reasons: list[str]) -> None:
        self.redrawn.setdefault((axis, level), []).extend(reasons)


def _groups(protocol: GeneraliseProtocol, demos: Sequence[Demonstration]) -> list:
    groups = list(training_groups(protocol.skill, demos, GROUPING).items())
    if not groups:
        raise ProtocolError(f"no {protocol.skill} demonstrations to learn from")
    return groups[:1] if protocol.smoke else groups


def trials(
    protocol: GeneraliseProtocol, demos: Sequence[Demonstration], sampler: SamplerReport
) -> dict[tuple[int, str], dict[tuple[str, float] | None, list[tuple[Trial, tuple[int, ...]]]]]:
    """Every group's trials: per group key (placement, start group), per (axis, level) (None:
    the group's own model's trials) the trials and, for ``demos``, the indices of the
    demonstrations learned (else the whole group)."""
    groups = _groups(protocol, demos)
    planned: dict = {}
    for index, ((placement, start_group), group) in enumerate(groups):
        key = (protocol.skill, GROUPING, placement, start_group, protocol.seed)
        draws = range(len(range(index, protocol.run_episodes, len(groups))))
        per_group: dict = {None: []}
        everyone = tuple(range(len(group)))
        for draw in draws:
            test = group[perturbation.tested_index(len(group), key, draw)]
            obj, start, end = test.obj, test.pos[0], test.pos[-1]
            per_group[None].append((Trial(perturbation.unperturbed(draw), test, start, end, obj),
                                    everyone))  # fmt: skip
            for axis, levels in protocol.run_levels:
                for level in levels:
                    if axis == "demos":
                        learned, tested = perturbation.training_subset(len(group), int(level),
                                                                       key, draw)  # fmt: skip
                        goal = scene_goal([group[i] for i in learned], test)
                        p = Perturbation(axis, level, draw, np.zeros(3), np.zeros(3))
                        per_group.setdefault((axis, level), []).append(
                            (Trial(p, group[tested], start, goal, obj), tuple(learned)))
                        continue
                    problem = functools.partial(envs.start_problem, protocol.skill, obj)
                    p, redrawn = perturbation.perturb(axis, level, draw, key, start, problem)
                    sampler.add(axis, level, redrawn)
                    moved = p.move_object(obj)
                    goal = p.move_with_object(end, obj)
                    per_group[None].append((Trial(p, test, start + p.offset, goal, moved),
                                            everyone))  # fmt: skip
        planned[placement, start_group] = (group, per_group)
    return planned


def fit_plan(
    protocol: GeneraliseProtocol, demos: Sequence[Demonstration], sampler: SamplerReport
) -> list[PlannedFit]:
    """The fits of ``protocol``: per group and method the whole group's model with its
    trials, then per ``demos`` level and draw a model of the drawn demonstrations with its
    one trial."""
    fits = []
    for (placement, start_group), (group, per_group) in trials(protocol, demos, sampler).items():
        for method in protocol.methods:
            own = tuple(trial for trial, _ in per_group[None])
            fits.append(PlannedFit(placement, start_group, method, tuple(group), own))
            for level_key, members in per_group.items():
                if level_key is None:
                    continue
                for trial, learned in members:
                    train = tuple(group[i] for i in learned)
                    fits.append(PlannedFit(placement, start_group, method, train, (trial,)))
    return fits


def check_demos_levels(protocol: GeneraliseProtocol, demos: Sequence[Demonstration]) -> None:
    """A :class:`ProtocolError` naming the level when a ``demos`` level is not below the
    smallest group's size (one demonstration is left out to be tested)."""
    smallest = min(len(g) for _, g in _groups(protocol, demos))
    for axis, levels in protocol.run_levels:
        too_many = [v for v in levels if axis == "demos" and v >= smallest]
        if too_many:
            raise ProtocolError(f"levels of demos: {too_many} not below {smallest}, the "
                                f"demonstrations of the smallest {protocol.skill} group"
                                )  # fmt: skip


def plan(
    protocol: GeneraliseProtocol, demos: Sequence[Demonstration], executor: Executor | None = None
) -> tuple[list[EpisodeSpec], list[dict], list[tuple[PlannedFit, FitOutcome]], SamplerReport]:
    """The episodes of ``protocol`` (with each one's perturbation columns) and the fits with
    their outcomes, fitted on ``executor``; and what the start sampler redrew."""
    check_demos_levels(protocol, demos)
    sampler = SamplerReport()
    planned = fit_plan(protocol, demos, sampler)
    tasks = [FitTask(f.method, tuple(d.pos for d in f.train), protocol.seed,
                     tuple((Constraint(0, t.start), Constraint(-1, t.goal)) for t in f.trials))
             for f in planned]  # fmt: skip
    outcomes = run_fits(tasks, executor)
    specs, cells = [], []
    version = protocol.code_version
    for fit, outcome in zip(planned, outcomes, strict=True):
        for index, trial in enumerate(fit.trials):
            specs.append(_episode(protocol, fit, trial, outcome, outcome.path(index), version))
            cells.append(trial.perturbation.cells())
    return specs, cells, list(zip(planned, outcomes, strict=True)), sampler


def _episode(
    protocol: GeneraliseProtocol, fit: PlannedFit, trial: Trial, outcome: FitOutcome,
    path: np.ndarray | str, version: str,
) -> EpisodeSpec:
    fault = path if isinstance(path, str) else ""
    return EpisodeSpec(
        skill=protocol.skill,
        placement=fit.placement,
        method=fit.method.spec,
        train_users=tuple(sorted(d.user for d in fit.train)),
        test_user=trial.test.user,
        demo=trial.test.demo,
        start_pose=trial.test.start_pose,
        path=np.zeros((0, 3)) if fault else path,
        obj=trial.obj,
        demo_times=tuple(d.time for d in fit.train),
        quats=None,
        demonstration=trial.test.pos,
        mode=protocol.mode,
        smoke=protocol.smoke,
        record=False,
        fit_seconds=outcome.seconds,
        seed=protocol.seed,
        group=GROUPING,
        start_group=fit.start_group,
        params=fit.method.params_json,
        code_version=version,
        fault=fault,
        variant=trial.perturbation.variant,
    )


def result_order(row: dict) -> tuple:
    """The order of a generalisation results.csv: method, axis, level, placement, start group,
    draw, code version."""
    axes = (NONE, *AXES)
    return (row["method"], axes.index(row["axis"]) if row["axis"] in axes else len(axes),
            float(row["level"] or 0), row["placement"], row["start_group"],
            int(row["draw"] or 0), row["code_version"])  # fmt: skip
