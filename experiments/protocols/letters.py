"""Letters on the whiteboard: the paper's real-robot experiment, in simulation, as a protocol.

``python -m experiments.rail --skill write --letter RShape [--method mc-elmap,cartesian]``

The seven LASA demonstrations of the shape (mm) are scaled so that the shape's larger extent
is :data:`LETTER_SIZE` (15 cm) and laid on the whiteboard of the RAIL WRITING scene, centred
at :data:`LETTER_CENTRE`, in the middle of the region the RAIL writing demonstrations cover.
Seen from above with the robot at the bottom of the page (+x up the page), the letter reads
upright: LASA x goes to world -y and LASA y to world +x. The tracked pen point runs
:data:`PEN_HEIGHT` (5 mm) above the board's surface, inside the -1..13 mm band of the RAIL
writing strokes: the spring-loaded nib reaches past that point and presses on the board.
Each method is fitted to the seven demonstrations,
reproduces the letter from the mean start to the first demonstration's end (the paper's
constraints), and draws it in :data:`LETTER_DURATION` seconds. The ink trace (the points where
the pen touched the board) is scored against every demonstration on the board plane, in mm:
Fréchet distance, angular similarity, and the jerk of the trace resampled to 100 points over a
duration of 1 (the LASA experiment's convention); plus the pen-on-board fraction.

:class:`LetterProtocol` is what decides the results (letter, methods, seed, mode, smoke);
:func:`plan` fits and reproduces; :func:`run_letter` runs the episodes through the run layer
(:class:`experiments.running.run.Run`) and writes the report
(:mod:`experiments.reporting.letters`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from envs import get_skill
from experiments.cli import MethodSpec
from experiments.errors import UsageError
from experiments.protocols.rail import DEFAULTS, MODES, FitTask, run_fits
from experiments.recording import selection
from experiments.recording.capture import RunCapture
from experiments.reporting.letters import number, write_letter_report
from experiments.running.code_version import code_version, plugin_modules
from experiments.running.episode_row import KEY_COLUMNS, result_columns
from experiments.running.episodes import (
    EpisodeOutcome,
    EpisodeSpec,
    crash_row,
    load_outcome,
    pending_episodes,
    plot_data_path,
    run_episodes,
)
from experiments.running.executor import Executor, local_executor
from experiments.running.provenance import command_line
from experiments.running.results import ResultsTable
from experiments.running.run import Run, RunOptions, capture_note, is_crash, tag_path
from mcelmap.lasa import UnknownShapeError, load_shape, paper_constraints
from mcelmap.metrics import angular_similarity, frechet, jerk, resample

log = logging.getLogger(__name__)

LETTER_SIZE = 0.15
LETTER_CENTRE = np.array([0.63, -0.18])
PEN_HEIGHT = 0.005
LETTER_DURATION = 8.0
BOARD_POSE = np.array(get_skill("write").placements[0])
METRIC_COLUMNS = ("ink_frechet_mm", "ink_angular", "ink_jerk", "pen_on_fraction")


def place_on_board(demos: list[np.ndarray]) -> list[np.ndarray]:
    """LASA demonstrations (T, 2) mm -> pen paths (T, 3) m on the board (see module doc)."""
    stacked = np.vstack(demos)
    low, high = stacked.min(axis=0), stacked.max(axis=0)
    scale = LETTER_SIZE / float((high - low).max())
    middle = (low + high) / 2
    top = BOARD_POSE[2] + PEN_HEIGHT
    placed = []
    for demo in demos:
        local = (demo - middle) * scale
        world_xy = LETTER_CENTRE + np.column_stack([local[:, 1], -local[:, 0]])
        placed.append(np.column_stack([world_xy, np.full(len(demo), top)]))
    return placed


def ink_scores(ink: np.ndarray, demos: list[np.ndarray]) -> dict:
    """Scores of an ink trace (K, 3) m against the demonstrations (T, 3) m, on the board plane."""
    if len(ink) < 4:
        return {"ink_frechet_mm": np.nan, "ink_angular": np.nan, "ink_jerk": np.nan}
    trace = 1e3 * ink[:, :2]
    references = [1e3 * d[:, :2] for d in demos]
    return {
        "ink_frechet_mm": float(np.mean([frechet(trace, r) for r in references])),
        "ink_angular": float(np.mean([angular_similarity(trace, r) for r in references])),
        "ink_jerk": jerk(resample(trace, 100)),
    }


#: The methods a letter run compares when none are given.
LETTER_METHODS = "mc-elmap,cartesian"
#: The columns that identify a letter episode.
LETTER_KEY_COLUMNS = ("letter", *KEY_COLUMNS)
#: The columns of a letter's results.csv.
LETTER_COLUMNS = ("letter", *METRIC_COLUMNS[:3], *result_columns("write"))


@dataclass(frozen=True)
class LetterProtocol:
    """What a letter run computes: the LASA ``letter``, the methods, the seed of the
    randomised methods, the simulation mode, and whether it is a smoke run."""

    letter: str
    methods: tuple[MethodSpec, ...]
    seed: int = DEFAULTS["seed"]
    mode: str = DEFAULTS["mode"]
    smoke: bool = DEFAULTS["smoke"]

    @classmethod
    def checked(cls, letter: str, methods, seed: int = DEFAULTS["seed"],
                mode: str = DEFAULTS["mode"], smoke: bool = DEFAULTS["smoke"]) -> LetterProtocol:
        """The protocol, its letter checked against the LASA shapes (a :class:`UsageError`
        naming ``--letter`` if it is not one)."""
        try:
            load_shape(letter)
        except UnknownShapeError as exc:
            raise UsageError(f"--letter: {exc}") from None
        if mode not in MODES:
            raise UsageError(f"--mode: {mode!r} is not one of {', '.join(MODES)}")
        return cls(letter, tuple(methods), seed, mode, smoke)

    @property
    def code_version(self) -> str:
        """The code version of this protocol's rows (its plug-in methods included)."""
        return code_version(plugin_modules([m.name for m in self.methods]))

    @property
    def skill(self) -> str:
        return "write"

    def describe(self) -> str:
        """The options that decide the results, as text (names a run folder)."""
        parts = [f"write letter={self.letter}", "method=" + "+".join(m.spec for m in self.methods)]
        parts += [f"{k}={getattr(self, k)}" for k in ("seed", "mode")
                  if getattr(self, k) != DEFAULTS[k]]  # fmt: skip
        return " ".join(parts + ["smoke"] * self.smoke)


def plan(
    protocol: LetterProtocol, executor: Executor | None = None
) -> tuple[list[EpisodeSpec], list[np.ndarray]]:
    """One episode per method: fitted to the letter's demonstrations on the board, reproduced
    with the paper's constraints (each in a worker process on ``executor``:
    :func:`experiments.protocols.rail.run_fits`; a method that fails gives an episode with the
    reason, :attr:`EpisodeSpec.fault`); and the demonstrations (the scores' references)."""
    demos = place_on_board(load_shape(protocol.letter))
    times = np.linspace(0.0, LETTER_DURATION, len(demos[0]))
    constraints = tuple(paper_constraints(demos))
    tasks = [FitTask(method, tuple(demos), protocol.seed, (constraints,))
             for method in protocol.methods]  # fmt: skip
    specs = []
    for method, outcome in zip(protocol.methods, run_fits(tasks, executor), strict=True):
        path = outcome.path(0)
        fault = path if isinstance(path, str) else ""
        specs.append(
            EpisodeSpec(
                skill="write", placement=0, method=method.spec, params=method.params_json,
                train_users=(), test_user=0, demo=0,
                start_pose=0, path=np.zeros((0, 3)) if fault else path, obj=BOARD_POSE,
                demo_times=(times,), quats=None,
                demonstration=demos[0], mode=protocol.mode, smoke=protocol.smoke,
                record=False, fit_seconds=outcome.seconds, seed=protocol.seed,
                code_version=protocol.code_version, fault=fault,
            )
        )  # fmt: skip
    return specs, demos


def run_letter(
    protocol: LetterProtocol, options: RunOptions, executor: Executor | None = None
) -> int:
    """Fit, draw and score the letter for each method; write the report in ``options.out``.
    Episodes already in its results.csv (same code) are skipped unless ``options.force``; they
    run on ``executor`` (default: ``options.jobs`` local processes)."""
    table = ResultsTable(options.out / "results.csv", LETTER_COLUMNS, LETTER_KEY_COLUMNS,
                         is_crash=is_crash)  # fmt: skip
    argv = [*options.argv, *(["--out", str(options.out)] * ("--out" not in options.argv))]
    ranks = {method.spec: i for i, method in enumerate(protocol.methods)}

    def order(row: dict) -> tuple:  # the protocol's methods first, in its order
        return ranks.get(row["method"], len(ranks)), row["method"], row["code_version"]

    run = Run(table, order, command_line("rail", argv), "episodes", options.force,
              options.drop_other_versions, (protocol.code_version,), kind="letter",
              wait=options.wait)  # fmt: skip
    with run:
        return _run_letter(protocol, options, executor, run)


def _run_letter(protocol: LetterProtocol, options: RunOptions, executor: Executor | None,
                run: Run) -> int:  # fmt: skip
    table = run.table
    specs, demos = plan(protocol)
    specs = selection.select(options, specs)  # --record-episodes, --video
    keys = [table.key({"letter": protocol.letter, **spec.identity()}) for spec in specs]
    todo = pending_episodes(run, keys, options.out)
    capture_note(options, specs, todo, options.out)

    def scored(outcome: EpisodeOutcome) -> dict:
        ink = np.asarray(outcome.series.get("ink", np.zeros((0, 3))))
        return {**outcome.row, "letter": protocol.letter, **ink_scores(ink, demos)}

    with RunCapture(options, "mcelmap-letters", any(specs[i].record for i in todo)) as capture:
        run_episodes(run, [specs[i] for i in todo], [keys[i] for i in todo], options.out,
                     executor or local_executor(options.jobs, options.episode_timeout),
                     f"{protocol.letter} on the board",
                     on_outcome=tag_path(capture.log, capture.path), row_of=scored,
                     crash_of=lambda spec, reason: {**crash_row(spec, reason),
                                                    "letter": protocol.letter})  # fmt: skip
    run.finish()
    rows = [table.get(key) for key in keys]
    outcomes = [load_outcome(row, plot_data_path(options.out, key))
                for row, key in zip(rows, keys, strict=True)]  # fmt: skip
    write_letter_report(options.out, protocol.letter, command_line("rail", options.argv), rows,
                        outcomes, demos, LETTER_SIZE, LETTER_DURATION)  # fmt: skip
    run.write_info(options.out, "rail", options.argv, letter=protocol.letter,
                   methods=[r["method"] for r in rows])  # fmt: skip
    for row in rows:
        print(
            f"{row['method']:<10} success {row['success']:<5} pen on "
            f"{number(row['pen_on_fraction']):.2f}  Fréchet {number(row['ink_frechet_mm']):.2f} "
            f"mm  angular {number(row['ink_angular']):.3f} rad  jerk "
            f"{number(row['ink_jerk']):.3g}" + (f"  ({row['reason']})" if row["reason"] else "")
        )
    print(f"wrote {options.out}/")
    return 0
