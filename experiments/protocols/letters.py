"""Letters on the whiteboard: the paper's real-robot experiment, in simulation.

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
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.data.rail import REFERENCE_OBJECT_POSITIONS  # noqa: E402
from experiments.recording import selection as capture  # noqa: E402
from experiments.running.code_version import code_version  # noqa: E402
from experiments.running.episode_row import KEY_COLUMNS, result_columns  # noqa: E402
from experiments.running.episodes import (  # noqa: E402
    EpisodeOutcome,
    EpisodeSpec,
    crash_row,
    load_outcome,
    plot_data_path,
    run_episodes,
)
from experiments.running.executor import INTERRUPT_EXIT_STATUS, Interrupted, local_executor  # noqa: E402
from experiments.running.files import write_text_atomically  # noqa: E402
from experiments.running.outputs import free_path  # noqa: E402
from experiments.running.provenance import command_line, write_run_info  # noqa: E402
from experiments.running.results import ResultsTable  # noqa: E402
from mcelmap.baselines import make_method  # noqa: E402
from mcelmap.lasa import load_shape, paper_constraints  # noqa: E402
from mcelmap.metrics import angular_similarity, frechet, jerk, resample  # noqa: E402

log = logging.getLogger(__name__)

LETTER_SIZE = 0.15
LETTER_CENTRE = np.array([0.63, -0.18])
PEN_HEIGHT = 0.005
LETTER_DURATION = 8.0
BOARD_POSE = np.array([*REFERENCE_OBJECT_POSITIONS["WRITING"][0], 0.0, 0.0, 0.0, 1.0])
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


def letter_view(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Board points (K, >=2) m -> (horizontal, vertical) mm as the letter reads (-y, x)."""
    return -1e3 * points[:, 1], 1e3 * points[:, 0]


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


#: The columns that identify a letter episode.
LETTER_KEY_COLUMNS = ("letter", *KEY_COLUMNS)


def run_letter(options) -> int:
    """Fit, draw and score the letter for each method; write the report in ``options.out``.
    Episodes already in its results.csv (same code) are skipped unless ``options.force``."""
    demos = place_on_board(load_shape(options.letter))
    times = np.linspace(0.0, LETTER_DURATION, len(demos[0]))
    constraints = paper_constraints(demos)
    specs = []
    for method in options.methods:
        started = time.perf_counter()
        model = make_method(method.name, n_nodes=100, seed=options.seed, params=method.kwargs)
        model.fit(demos)
        path = model.reproduce(constraints)
        specs.append(
            EpisodeSpec(
                skill="write", config=0, method=method.spec, params=method.params_json,
                train_users=(), test_user=0, demo=0,
                start_pose=0, path=path, obj=BOARD_POSE, demo_times=(times,), quats=None,
                demonstration=demos[0], mode=options.mode, short=options.smoke,
                record=options.record is not None,
                fit_seconds=time.perf_counter() - started, seed=options.seed,
                code_version=code_version(),
            )
        )  # fmt: skip
    specs = capture.select(options, specs)  # --record-episodes, --video
    columns = ("letter", *METRIC_COLUMNS[:3], *result_columns("write"))
    table = ResultsTable(options.out / "results.csv", columns, LETTER_KEY_COLUMNS)
    keys = [table.key({"letter": options.letter, **spec.identity()}) for spec in specs]
    todo = [i for i, key in enumerate(keys) if options.force or not table.done(key)]
    recordings = []

    def scored(outcome: EpisodeOutcome) -> dict:
        ink = np.asarray(outcome.series.get("ink", np.zeros((0, 3))))
        return {**outcome.row, "letter": options.letter, **ink_scores(ink, demos)}

    def kept(outcome: EpisodeOutcome) -> None:
        if outcome.recording is not None:
            recordings.append(outcome.recording)

    try:
        run_episodes([specs[i] for i in todo], [keys[i] for i in todo], table, options.out,
                     local_executor(options.jobs), f"{options.letter} on the board",
                     on_outcome=kept, row_of=scored,
                     crash_of=lambda spec, reason: {**crash_row(spec, reason),
                                                    "letter": options.letter})  # fmt: skip
    except Interrupted as stop:
        table.save()
        print(f"interrupted ({stop.signal_name}): {stop.finished} of {stop.total} episodes "
              f"kept in {table.path}", file=sys.stderr)  # fmt: skip
        return INTERRUPT_EXIT_STATUS
    if options.drop_other_versions:
        table.drop_other_versions(code_version())
    table.save()
    if options.record is not None and recordings:
        from experiments.recording.recorder import RunRecorder

        with RunRecorder(free_path(options.record), application_id="mcelmap-letters") as recorder:
            for recording in recordings:
                recorder.log_episode(recording)
    rows = [table.get(key) for key in keys]
    outcomes = [load_outcome(table.get(key), plot_data_path(options.out, key)) for key in keys]
    write_letter_report(options.out, options.letter, command_line("rail", options.argv), rows,
                        outcomes, demos)  # fmt: skip
    write_run_info(options.out, "rail", options.argv, letter=options.letter,
                   methods=[r["method"] for r in rows])  # fmt: skip
    for row in rows:
        print(
            f"{row['method']:<10} success {row['success']:<5} pen on "
            f"{_number(row['pen_on_fraction']):.2f}  Fréchet {_number(row['ink_frechet_mm']):.2f} "
            f"mm  angular {_number(row['ink_angular']):.3f} rad  jerk "
            f"{_number(row['ink_jerk']):.3g}" + (f"  ({row['reason']})" if row["reason"] else "")
        )
    print(f"wrote {options.out}/")
    return 0


def _number(cell: str) -> float:
    """A results cell as a number (NaN when empty: a crashed episode has no scores)."""
    return float(cell) if cell not in ("", None) else float("nan")


def write_letter_report(
    out: Path, letter: str, command: str, rows: list[dict], outcomes: list[EpisodeOutcome], demos
) -> None:
    """README.md and ink.png of ``out``: the ink of every method (``rows``, their ``outcomes``)
    against the LASA ``letter``'s demonstrations ``demos``; ``command`` rebuilt it."""

    fig, axes = plt.subplots(1, len(outcomes), figsize=(5 * len(outcomes), 5), squeeze=False)
    for ax, outcome, row in zip(axes[0], outcomes, rows, strict=True):
        for demo in demos:
            ax.plot(*letter_view(demo), color="0.8", lw=1)
        ax.plot(*letter_view(outcome.path), color="tab:blue", lw=1, alpha=0.6, label="path")
        ink = np.asarray(outcome.series.get("ink", np.zeros((0, 3))))
        if len(ink):
            ax.plot(*letter_view(ink), ".", color="tab:red", ms=1.5, label="ink")
        ax.set_title(f"{row['method']}: Fréchet {_number(row['ink_frechet_mm']):.1f} mm, "
                     f"pen on {_number(row['pen_on_fraction']):.0%}")  # fmt: skip
        ax.set_aspect("equal")
        ax.set_xlabel("-y (mm)")
        ax.set_ylabel("x (mm)")
        ax.legend(fontsize=8)
    fig.suptitle(f"LASA {letter} written on the board (demonstrations in grey)")
    fig.tight_layout()
    fig.savefig(out / "ink.png", dpi=110)
    plt.close(fig)

    header = ["method", "success", "pen on board", "Fréchet (mm)", "angular (rad)", "jerk",
              "tracking RMS (mm)", "stopped or invalid"]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        cells = [r["method"], r["success"], f"{_number(r['pen_on_fraction']):.2f}",
                 f"{_number(r['ink_frechet_mm']):.2f}", f"{_number(r['ink_angular']):.3f}",
                 f"{_number(r['ink_jerk']):.3g}", f"{1e3 * _number(r['tracking_rms']):.2f}",
                 "; ".join(t for t in (r["reason"], r["invalid_reason"]) if t)]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    write_text_atomically(
        out / "README.md",
        f"# {letter} on the whiteboard\n\nRebuilt by `{command}`. The LASA "
        f"demonstrations are scaled to {100 * LETTER_SIZE:.0f} cm and laid on the board; each "
        f"method's path is drawn with the spring-loaded pen on the simulated UR5e in "
        f"{LETTER_DURATION:.0f} s, and its ink trace is scored against the demonstrations (mm, "
        f"on the board plane; see `experiments/protocols/letters.py`).\n\n"
        + "\n".join(lines)
        + "\n\n![ink](ink.png)\n",
    )
