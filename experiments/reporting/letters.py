"""The report of a letter on the whiteboard (:mod:`experiments.protocols.letters`): README.md
and ink.png."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.reporting.statistics import successes_text  # noqa: E402
from experiments.running.episodes import EpisodeOutcome  # noqa: E402
from experiments.running.files import write_text_atomically  # noqa: E402


def letter_view(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Board points (K, >=2) m -> (horizontal, vertical) mm as the letter reads (-y, x)."""
    return -1e3 * points[:, 1], 1e3 * points[:, 0]


def number(cell: str) -> float:
    """A results cell as a number (NaN when empty: a crashed episode has no scores)."""
    return float(cell) if cell not in ("", None) else float("nan")


def write_letter_report(
    out: Path, letter: str, command: str, rows: list[dict], outcomes: list[EpisodeOutcome], demos,
    size_m: float, duration_s: float,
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
        ax.set_title(f"{row['method']}: Fréchet {number(row['ink_frechet_mm']):.1f} mm, "
                     f"pen on {number(row['pen_on_fraction']):.0%}")  # fmt: skip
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
        cells = [r["method"], successes_text([r["success"] == "True"]),
                 f"{number(r['pen_on_fraction']):.2f}",
                 f"{number(r['ink_frechet_mm']):.2f}", f"{number(r['ink_angular']):.3f}",
                 f"{number(r['ink_jerk']):.3g}", f"{1e3 * number(r['tracking_rms']):.2f}",
                 "; ".join(t for t in (r["reason"], r["invalid_reason"]) if t)]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    write_text_atomically(
        out / "README.md",
        f"# {letter} on the whiteboard\n\nRebuilt by `{command}`. The LASA "
        f"demonstrations are scaled to {100 * size_m:.0f} cm and laid on the board; each "
        f"method's path is drawn with the spring-loaded pen on the simulated UR5e in "
        f"{duration_s:.0f} s, and its ink trace is scored against the demonstrations (mm, "
        f"on the board plane; see `experiments/protocols/letters.py`). Each method draws the "
        "letter once: its success is 1/1 or 0/1, with the 95% Wilson interval of one "
        "episode.\n\n"
        + "\n".join(lines)
        + "\n\n![ink](ink.png)\n",
    )
