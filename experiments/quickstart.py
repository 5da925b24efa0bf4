"""Fit the three faces of MC-Elmap and two fixed weightings (tuned) to one LASA shape, plot them.

``python -m experiments.quickstart [--shape NShape] [--out reports/quickstart.png]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.cli import HelpFormatter
from experiments.reporting.fit_summary import fitted_model
from experiments.running.executor import single_blas_thread
from mcelmap.baselines import make_method  # noqa: E402
from mcelmap.lasa import PAPER_SHAPES, load_shape, paper_constraints  # noqa: E402
from mcelmap.metrics import frechet  # noqa: E402

#: Method names (:mod:`mcelmap.baselines`) and line styles that keep coinciding paths visible.
METHODS = {
    "mc-elmap": "-",
    "mc-elmap/paper-alpha": "--",
    "authors": "-.",
    "uniform": ":",
    "cartesian": (0, (1, 3)),
}


def main(argv: list[str] | None = None) -> int:
    single_blas_thread()
    parser = argparse.ArgumentParser(prog="python -m experiments.quickstart",
                                     description=__doc__.splitlines()[0],
                                     formatter_class=HelpFormatter)  # fmt: skip
    parser.add_argument("--shape", default="NShape", choices=PAPER_SHAPES, metavar="SHAPE",
                        help="the LASA shape")  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("reports/quickstart.png"),
                        help="the figure")  # fmt: skip
    args = parser.parse_args(argv)

    demos = load_shape(args.shape)
    constraints = paper_constraints(demos)
    start, goal = (c.point for c in constraints)
    fig, ax = plt.subplots(figsize=(9, 5))
    for demo in demos:
        ax.plot(*demo.T, color="0.75", lw=1)
    print(f"{'method':<21} {'w_X':>6} {'w_T':>6} {'w_L':>6} {'gain':>6} {'Frechet (mm)':>12}")
    for name, style in METHODS.items():
        model = make_method(name, n_nodes=100).fit(demos)
        path = model.reproduce(constraints)
        distance = np.mean([frechet(path, d) for d in demos])
        fitted = fitted_model(model)  # the tuned maps: the model of the gain chosen
        weights = " ".join(f"{w:6.3f}" for w in fitted.weights_)
        print(f"{name:<21} {weights} {fitted.stretch_gain_:6.3g} {distance:12.2f}")
        ax.plot(*path.T, lw=2, ls=style, label=f"{name} ({distance:.2f} mm)")
    ax.plot(*start, "ko", label="start (pinned)")
    ax.plot(*goal, "kx", label="goal (pinned)")
    ax.set_title(f"LASA {args.shape}: 7 demonstrations (grey) and reproductions")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_aspect("equal")
    ax.legend(title="method (mean Fréchet distance)", fontsize=8, loc="upper left",
              bbox_to_anchor=(1.02, 1.0))  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120, bbox_inches="tight")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
