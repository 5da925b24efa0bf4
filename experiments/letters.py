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
from concurrent.futures import ProcessPoolExecutor

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.cli import MethodSpec  # noqa: E402
from experiments.data.lasa import load_shape, paper_constraints  # noqa: E402
from experiments.data.rail import REFERENCE_OBJECT_POSITIONS  # noqa: E402
from experiments.episodes import EpisodeOutcome, EpisodeSpec, result_columns, run_spec  # noqa: E402
from experiments.files import write_csv_atomically  # noqa: E402
from mcelmap.baselines import make_method  # noqa: E402
from mcelmap.metrics import angular_similarity, frechet, jerk, resample  # noqa: E402

log = logging.getLogger(__name__)

LETTER_SIZE = 0.15
LETTER_CENTRE = np.array([0.63, -0.18])
PEN_HEIGHT = 0.005
LETTER_DURATION = 8.0
BOARD_POSE = np.array([*REFERENCE_OBJECT_POSITIONS["WRITING"][0], 0.0, 0.0, 0.0, 1.0])
DEFAULT_METHODS = (MethodSpec("mc-elmap"), MethodSpec("cartesian"))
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


def run_letter(options) -> int:
    """Fit, draw and score the letter for each method; write the report in ``options.out``."""
    demos = place_on_board(load_shape(options.letter))
    methods = options.methods if options.methods_given else DEFAULT_METHODS
    times = np.linspace(0.0, LETTER_DURATION, len(demos[0]))
    constraints = paper_constraints(demos)
    specs = []
    for method in methods:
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
            )
        )  # fmt: skip
    with ProcessPoolExecutor(max_workers=min(options.jobs, len(specs))) as pool:
        outcomes = list(pool.map(run_spec, specs))
    rows = []
    for outcome in outcomes:
        ink = outcome.series.get("ink", np.zeros((0, 3)))
        row = {**outcome.row, "letter": options.letter, **ink_scores(np.asarray(ink), demos)}
        rows.append(row)
    write_letter_report(options, rows, outcomes, demos)
    if options.record is not None:
        from experiments.recording import RunRecorder

        with RunRecorder(options.record, application_id="mcelmap-letters") as recorder:
            for outcome in outcomes:
                if outcome.recording is not None:
                    recorder.log_episode(outcome.recording)
    for row in rows:
        print(
            f"{row['method']:<10} success {row['success']!s:<5} pen on "
            f"{float(row['pen_on_fraction']):.2f}  Fréchet {row['ink_frechet_mm']:.2f} mm  "
            f"angular {row['ink_angular']:.3f} rad  jerk {row['ink_jerk']:.3g}"
            + (f"  ({row['reason']})" if row["reason"] else "")
        )
    print(f"wrote {options.out}/")
    return 0


def write_letter_report(options, rows: list[dict], outcomes: list[EpisodeOutcome], demos) -> None:
    out = options.out
    out.mkdir(parents=True, exist_ok=True)
    columns = ("letter", *METRIC_COLUMNS[:3], *result_columns("write"))
    write_csv_atomically(out / "results.csv", columns, rows)

    fig, axes = plt.subplots(1, len(outcomes), figsize=(5 * len(outcomes), 5), squeeze=False)
    for ax, outcome, row in zip(axes[0], outcomes, rows, strict=True):
        for demo in demos:
            ax.plot(*letter_view(demo), color="0.8", lw=1)
        ax.plot(*letter_view(outcome.path), color="tab:blue", lw=1, alpha=0.6, label="path")
        ink = np.asarray(outcome.series.get("ink", np.zeros((0, 3))))
        if len(ink):
            ax.plot(*letter_view(ink), ".", color="tab:red", ms=1.5, label="ink")
        ax.set_title(f"{row['method']}: Fréchet {row['ink_frechet_mm']:.1f} mm, "
                     f"pen on {float(row['pen_on_fraction']):.0%}")  # fmt: skip
        ax.set_aspect("equal")
        ax.set_xlabel("-y (mm)")
        ax.set_ylabel("x (mm)")
        ax.legend(fontsize=8)
    fig.suptitle(f"LASA {options.letter} written on the board (demonstrations in grey)")
    fig.tight_layout()
    fig.savefig(out / "ink.png", dpi=110)
    plt.close(fig)

    header = ["method", "success", "pen on board", "Fréchet (mm)", "angular (rad)", "jerk",
              "tracking RMS (mm)", "failure"]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        cells = [r["method"], str(r["success"]), f"{float(r['pen_on_fraction']):.2f}",
                 f"{r['ink_frechet_mm']:.2f}", f"{r['ink_angular']:.3f}", f"{r['ink_jerk']:.3g}",
                 f"{1e3 * float(r['tracking_rms']):.2f}", r["reason"] or ""]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    command = "python -m experiments.rail " + " ".join(sys.argv[1:])
    (out / "README.md").write_text(
        f"# {options.letter} on the whiteboard\n\nRebuilt by `{command}`. The LASA "
        f"demonstrations are scaled to {100 * LETTER_SIZE:.0f} cm and laid on the board; each "
        f"method's path is drawn with the spring-loaded pen on the simulated UR5e in "
        f"{LETTER_DURATION:.0f} s, and its ink trace is scored against the demonstrations (mm, "
        f"on the board plane; see `experiments/letters.py`).\n\n"
        + "\n".join(lines)
        + "\n\n![ink](ink.png)\n"
    )
