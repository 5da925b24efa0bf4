"""Tables, figures and the README of the LASA experiment (:mod:`experiments.lasa`).

The README (:func:`write_index`) is assembled from the parts of ``--out`` that exist:
``paper/results.csv``, ``per-demo/results.csv`` and ``mccb-check/results.csv`` (with their
``run.json``); every number in it is computed from those files.
"""

from __future__ import annotations

import csv
import json
import math
from collections import Counter
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FormatStrFormatter, NullFormatter  # noqa: E402

from experiments.protocols import smoothness  # noqa: E402
from experiments.reporting.figures import method_colours  # noqa: E402
from experiments.reporting.fit_summary import FIT_COLUMNS, format_number, format_triple  # noqa: E402
from experiments.running.files import write_text_atomically  # noqa: E402
from mcelmap.lasa import load_shape  # noqa: E402

PROTOCOL_DIRS = ("paper", "per-demo")
MCCB_CHECK_DIR = "mccb-check"
SMOOTHNESS_DIR = "smoothness"
#: The issue's targets for the default map: jerk at most 2x the Cartesian map's (median over
#: the shapes) with Fréchet, SSE and angular distance at most 1.02x the best baseline's.
JERK_TARGET, CLOSENESS_TARGET = 2.0, 1.02
PAPER_METHODS = ("cartesian", "uniform", "mc-elmap", "mccb")
PAPER_METRICS = ("frechet", "sse", "angular", "jerk")
EXTRA_METRICS = ("dtw", "swept_area")
ALL_METRICS = (*PAPER_METRICS, *EXTRA_METRICS)
#: Names without units, for normalised (unitless) values.
METRIC_NAMES = {
    "frechet": "Fréchet", "sse": "SSE", "angular": "Angular", "jerk": "Jerk", "dtw": "DTW",
    "swept_area": "Swept area",
}  # fmt: skip
METRIC_UNITS = {
    "frechet": "mm", "sse": "mm²", "angular": "rad", "jerk": "mm²/s⁶", "dtw": "mm",
    "swept_area": "mm²",
}  # fmt: skip
#: Table I of the paper (mean over shapes, "normalized by the worst-performing result").
PAPER_TABLE = {
    "frechet": {"cartesian": 0.50, "uniform": 0.37, "mc-elmap": 0.35, "mccb": 0.35},
    "sse": {"cartesian": 0.20, "uniform": 0.13, "mc-elmap": 0.16, "mccb": 0.22},
    "angular": {"cartesian": 0.84, "uniform": 0.36, "mc-elmap": 0.22, "mccb": 0.20},
    "jerk": {"cartesian": 0.70, "uniform": 0.73, "mc-elmap": 0.56, "mccb": 0.61},
}
PAPER_NSHAPE_WEIGHTS = (0.01, 0.07, 0.92)
PROTOCOL_TEXT = {
    "paper": (
        "every method fits all seven demonstrations and reproduces once, the first node at "
        "the mean of the starts and the last at the first demonstration's end (as the paper's "
        "code does); each metric is the mean over the seven demonstrations of the metric "
        "between that reproduction and the demonstration"
    ),
    "per-demo": (
        "MCCB's protocol: every method fits all seven demonstrations once, then reproduces "
        "each demonstration i with the first node at its first sample and the last node at "
        "its last sample; reproduction i is scored against demonstration i alone and each "
        "metric is the mean over the seven"
    ),
}
#: The MCCB check's metrics (our column, the reference file's name, title with units).
CHECK_METRICS = (("sse", "SSE", "SSE (mm²)"), ("dtw", "DTWD", "DTW (mm)"),
                 ("frechet", "FD", "Fréchet (mm)"))  # fmt: skip
CHECK_VARIANTS = ("ours", "ours/no-preprocessing")


# --------------------------------------------------------------------------------------------
# Numbers


def metric_matrix(rows, shapes, methods, metric) -> np.ndarray:
    """(shapes, methods) values of one metric; NaN where a method failed."""
    table = {(r["shape"], r["method"]): r.get(metric) for r in rows}
    return np.array(
        [[_number(table.get((s, m))) for m in methods] for s in shapes], dtype=np.float64
    )


def _number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def normalised_by_worst_method(values: np.ndarray) -> np.ndarray:
    """Mean over shapes of each method, divided by the largest such mean (worst = 1)."""
    means = np.nanmean(values, axis=0)
    return means / np.nanmax(means)


def normalised_by_worst_result(values: np.ndarray) -> np.ndarray:
    """Mean over shapes of the values divided by the single largest value (over all shapes and
    methods). One candidate reading of the paper's divisor, checked in the report."""
    return np.nanmean(values / np.nanmax(values), axis=0)


#: The candidate normalisations of the Table I check: (label, function).
NORMALISATIONS = (
    ("worst of the four methods' means", normalised_by_worst_method),
    ("worst single result (any shape, any of the four)", normalised_by_worst_result),
)


def _ordering(methods, values) -> str:
    """``a < b = c``: the methods from best to worst (ties, to two decimals, with ``=``)."""
    order = np.argsort(values, kind="stable")
    text = methods[order[0]]
    for prev, k in zip(order[:-1], order[1:], strict=True):
        tie = round(float(values[k]), 2) == round(float(values[prev]), 2)
        text += (" = " if tie else " < ") + methods[k]
    return text


def _best(methods, values, decimals: int = 2) -> set[str]:
    rounded = np.round(values, decimals)
    return {m for m, v in zip(methods, rounded, strict=True) if v == np.nanmin(rounded)}


# --------------------------------------------------------------------------------------------
# Formatting


def _table(header: list[str], body: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines)


def _fmt(value: float) -> str:
    """Three significant figures or so, without exponents below 1e5."""
    if not np.isfinite(value):
        return "failed"
    size = abs(value)
    if size >= 1e5:
        return f"{value:.2e}"
    if size >= 100:
        return f"{value:.0f}"
    if size >= 10:
        return f"{value:.1f}"
    return f"{value:.2f}" if size >= 0.01 or size == 0 else f"{value:.1e}"


def _bold_min(values: np.ndarray, fmt=_fmt) -> list[str]:
    best = np.nanmin(values)
    return ["failed" if np.isnan(v) else (f"**{fmt(v)}**" if v == best else fmt(v)) for v in values]


def _format_weights(weights) -> str:
    return "(" + ", ".join(f"{w:.2f}" for w in weights) + ")"


# --------------------------------------------------------------------------------------------
# Figures


def plot_protocol(rows, shapes, methods, folder: Path, protocol: str) -> None:
    """``boxplots.png`` and ``shapes.png`` of one protocol's results, into ``folder``."""
    plot_boxplots(rows, shapes, methods, folder / "boxplots.png", protocol)
    plot_shapes(rows, shapes, methods, folder / "shapes.png", protocol)


def plot_boxplots(rows, shapes, methods, path: Path, protocol: str = "paper") -> None:
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    for ax, metric in zip(axes.ravel(), ALL_METRICS, strict=True):
        values = metric_matrix(rows, shapes, methods, metric)
        # Per shape, relative to the best method on that shape (shapes differ in size); a log
        # axis keeps a method that fails badly from flattening the others.
        best = np.nanmin(values, axis=1, keepdims=True)
        relative = values / np.where(best > 0, best, np.nan)
        data = [col[np.isfinite(col)] for col in relative.T]
        ax.boxplot(data, tick_labels=methods, showfliers=True)
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(FormatStrFormatter("%.3g"))
        ax.yaxis.set_minor_formatter(FormatStrFormatter("%.3g"))
        ax.tick_params(axis="y", which="both", labelsize=7)
        ax.set_title(METRIC_NAMES[metric])
        ax.set_ylabel("ratio to the shape's best method")
        ax.set_xlabel("method")
        ax.tick_params(axis="x", rotation=60, labelsize=8)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"LASA, {protocol} protocol, {len(shapes)} shapes: per-shape ratio to the "
                 "best method (lower is better, 1 = best)")  # fmt: skip
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_shapes(rows, shapes, methods, path: Path, protocol: str = "paper") -> None:
    paths = {
        (r["shape"], r["method"]): np.column_stack(
            [np.array(r["node_x"].split(), float), np.array(r["node_y"].split(), float)]
        )
        for r in rows
        if not r["error"]
    }
    cols = min(5, len(shapes))
    n_rows = math.ceil(len(shapes) / cols)
    fig, axes = plt.subplots(n_rows, cols, figsize=(3.4 * cols, 3.2 * n_rows), squeeze=False)
    colours = method_colours(methods)
    for ax, shape in zip(axes.ravel(), shapes, strict=False):
        demos = load_shape(shape)
        for k, demo in enumerate(demos):
            own = protocol == "per-demo" and k == 0
            ax.plot(*demo.T, color="0.35" if own else "0.8", lw=1.6 if own else 1)
        for method in methods:
            if (shape, method) in paths:
                ax.plot(*paths[shape, method].T, color=colours[method], lw=1.2, label=method)
        ax.set_title(shape, fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)", fontsize=7)
        ax.set_ylabel("y (mm)", fontsize=7)
        ax.tick_params(labelsize=6)
    for ax in axes.ravel()[len(shapes) :]:
        ax.axis("off")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(methods), 6), fontsize=9)
    title = "LASA: demonstrations (grey) and reproductions"
    if protocol == "per-demo":
        title = ("LASA: demonstrations (grey) and the reproductions of demonstration 1 (dark "
                 "grey),\npinned to its first and last samples")  # fmt: skip
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.1 if n_rows == 1 else 0.05, 1, 0.88 if n_rows == 1 else 0.95))
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_ratios(rows, path: Path) -> None:
    """Per shape, our MCCB's mean over the demonstrations divided by the published one."""
    summary = mccb_summary(rows)
    shapes = summary["shapes"]
    fig, ax = plt.subplots(figsize=(max(6.5, 0.45 * len(shapes) + 2), 4.5))
    x = np.arange(len(shapes))
    for k, ((metric, _, title), marker) in enumerate(zip(CHECK_METRICS, "os^", strict=True)):
        ratio = summary["ratio"]["ours"][metric]
        ax.plot(x + (k - 1) * 0.2, ratio, marker, ls="none", label=title.split(" (")[0])
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xticks(x, shapes, rotation=60, ha="right", fontsize=8)
    ax.set_xlabel("LASA shape")
    ax.set_ylabel("our MCCB / published MCCB (ratio)")
    ax.set_title("MCCB in its authors' protocol: ours / theirs,\nmean over the 7 demonstrations "
                 "(below 1: ours closer)", fontsize=10)  # fmt: skip
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_front(rows, path: Path) -> None:
    """The default map's trade-off per protocol: closeness ratio against jerk ratio, one line
    per closeness metric over the held gains, the chosen gain starred."""
    fronts = smoothness.front(rows)
    fig, axes = plt.subplots(1, len(fronts), figsize=(5.2 * len(fronts), 4.4), squeeze=False)
    for ax, (protocol, points) in zip(axes[0], fronts.items(), strict=True):
        held = sorted((p for v, p in points.items() if v != smoothness.DEFAULT),
                      key=lambda p: p["gain"])  # fmt: skip
        chosen = points[smoothness.DEFAULT]
        for metric, marker in zip(smoothness.CLOSENESS, "os^", strict=True):
            line, = ax.plot([p["jerk"] for p in held], [p[metric] for p in held], marker=marker,
                            label=f"{metric}, gain held")  # fmt: skip
            ax.plot(chosen["jerk"], chosen[metric], "*", ms=14, color=line.get_color(),
                    markeredgecolor="k", label=f"{metric}, gain chosen")  # fmt: skip
        for p in held:
            ax.annotate(f"g={p['gain']:g}", (p["jerk"], p["frechet"]), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")  # fmt: skip
        ax.axvline(JERK_TARGET, color="k", lw=0.8, ls="--")
        ax.axhline(CLOSENESS_TARGET, color="k", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("median jerk / Cartesian map's (ratio; dashed: 2)")
        ax.set_ylabel("mean metric / best baseline's (ratio; dotted: 1.02)")
        ax.set_title(f"protocol {protocol}: mc-elmap's smoothness trade-off", fontsize=10)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def smoothness_section(folder: Path) -> str:
    """The README section of ``python -m experiments.lasa smoothness``."""
    rows = read_rows(folder / "results.csv")
    info = _run_info(folder)
    fronts = smoothness.front(rows)
    tables, verdicts = [], []
    for protocol, points in fronts.items():
        table = []
        for variant, p in points.items():
            meets = p["jerk"] <= JERK_TARGET and all(
                p[m] <= CLOSENESS_TARGET for m in smoothness.CLOSENESS
            )
            closeness = [f"{p[m]:.3f}" for m in smoothness.CLOSENESS]
            table.append([variant, f"{p['gain']:.3g}", *closeness, f"{p['jerk']:.2f}",
                          "yes" if meets else "no"])  # fmt: skip
        tables.append(f"Protocol `{protocol}`:\n\n" + _table(
            ["variant", "gain (median)", "Fréchet ratio", "SSE ratio", "angular ratio",
             "jerk ratio", "both targets"], table))  # fmt: skip
        both = [v for v, p in points.items() if p["jerk"] <= JERK_TARGET
                and all(p[m] <= CLOSENESS_TARGET for m in smoothness.CLOSENESS)]  # fmt: skip
        verdicts.append(f"`{protocol}`: " + (", ".join(f"`{v}`" for v in both) if both
                                            else "no variant meets both"))  # fmt: skip
    failures = sorted({(r["variant"], r["shape"], r["error"]) for r in rows if r.get("error")})
    failure_text = "".join(f"- FAILED {v} on {sh}: {e}\n" for v, sh, e in failures)
    gains = ", ".join(f"{g:g}" for g in smoothness.GAINS)
    return f"""## Smoothness: the default map's jerk against its closeness

`python -m experiments.lasa smoothness` → `{SMOOTHNESS_DIR}/` ({len(info.get("shapes", []))}
shapes, {info.get("elapsed_seconds", "?")} s). The default map (`mc-elmap`) with its gain
lambda_0 = mu_0 held at each of {gains} (alpha and the node power still chosen by the held-out
criterion), and as the criterion chose it, in both protocols. Ratios: each metric's mean over
the shapes divided by the best of the Cartesian, uniform and MCCB maps' means; jerk: the
median over the shapes divided by the Cartesian map's (targets: jerk ratio at most
{JERK_TARGET:g}, every closeness ratio at most {CLOSENESS_TARGET}). Per shape:
[`{SMOOTHNESS_DIR}/results.csv`]({SMOOTHNESS_DIR}/results.csv).

{(chr(10) * 2).join(tables)}

Both targets at once: {"; ".join(verdicts)}. The jerk falls with the gain and the closeness
rises: a smoother map is a map further from the demonstrations. The default keeps the gain the
held-out criterion chooses from the training demonstrations alone, the one that reproduces
left-out demonstrations best, rather than one chosen for a jerk target, and reports its jerk
as it is. A held gain can score better on these metrics than the chosen one (the criterion
prefers small gains, whose held-out scores differ little); picking it here would be a choice
made by looking at the test metrics, which no default of this package does. Most of its jerk
is tangential
(node spacing, the demonstrations' own speed profile carried by the tangent coordinates), not
a wiggle of the path: the demonstrations themselves, resampled to 100 points by sample index,
have a median jerk {smoothness.demonstration_jerk_ratio(rows):.1f} times the Cartesian map's,
whose stretching evens the spacing.
{failure_text}
![front]({SMOOTHNESS_DIR}/front.png)
"""


# --------------------------------------------------------------------------------------------
# Reading the parts back


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _run_info(folder: Path) -> dict:
    try:
        return json.loads((folder / "run.json").read_text())
    except (OSError, ValueError):
        return {}


def _in_order(rows, key: str) -> list[str]:
    return list(dict.fromkeys(r[key] for r in rows))


# --------------------------------------------------------------------------------------------
# Sections


def table_one_section(rows, shapes, methods) -> str:
    """The paper's Table I: its four methods normalised among themselves, beside its numbers,
    and a computed check of which normalisation comes closer to the paper's values."""
    present = [m for m in PAPER_METHODS if m in methods]
    if not present:
        return "None of the paper's four methods was run."
    lines = []
    if len(present) < len(PAPER_METHODS):
        missing = ", ".join(m for m in PAPER_METHODS if m not in present)
        lines.append(f"Not run: {missing}; the normalisation is over the present ones only.\n")
    paper = {k: np.array([PAPER_TABLE[k][m] for m in present]) for k in PAPER_METRICS}
    values = {k: metric_matrix(rows, shapes, present, k) for k in PAPER_METRICS}
    ours = {k: normalised_by_worst_method(values[k]) for k in PAPER_METRICS}
    body = [
        [METRIC_NAMES[k], *(f"{o:.2f} ({p:.2f})" for o, p in zip(ours[k], paper[k], strict=True))]
        for k in PAPER_METRICS
    ]
    lines.append(
        "Mean over shapes of each of the paper's four methods, divided by the worst of the "
        "four methods' means (so the worst is 1.00; no units); the paper's Table I in brackets:"
        "\n\n" + _table(["metric", *present], body) + "\n"
    )
    for k in PAPER_METRICS:
        agree = "agrees" if _best(present, ours[k]) & _best(present, paper[k]) else "differs"
        lines.append(
            f"- {METRIC_NAMES[k]}: here {_ordering(present, ours[k])}; paper "
            f"{_ordering(present, paper[k])} (best method {agree})."
        )
    # The check: does any candidate normalisation reproduce the paper's numbers?
    largest = ", ".join(f"{METRIC_NAMES[k]} {paper[k].max():.2f}" for k in PAPER_METRICS)
    check = []
    for label, fn in NORMALISATIONS:
        diffs = np.concatenate([np.abs(fn(values[k]) - paper[k]) for k in PAPER_METRICS])
        agree = sum(
            bool(_best(present, fn(values[k])) & _best(present, paper[k])) for k in PAPER_METRICS
        )
        check.append((label, float(np.nanmean(diffs)), float(np.nanmax(diffs)), agree))
    table = _table(
        [
            "normalisation (ours)",
            "mean abs. difference",
            "largest abs. difference",
            "metrics with the paper's best method",
        ],  # fmt: skip
        [[c[0], f"{c[1]:.2f}", f"{c[2]:.2f}", f"{c[3]} of {len(PAPER_METRICS)}"] for c in check],
    )
    closest = min(check, key=lambda c: c[1])
    if closest[2] <= 0.02:
        verdict = (f"Dividing by the {closest[0]} reproduces the paper's values to within "
                   f"{closest[2]:.2f}.")  # fmt: skip
    else:
        verdict = (
            f"Neither reproduces the paper's values (the closer, by the {closest[0]}, is off "
            f"by {closest[1]:.2f} on average and up to {closest[2]:.2f}), so the comparison "
            f"with the paper is of the methods' ordering, not of the values."
        )
    lines.append(
        f"\n**Normalisation check.** The paper's largest entry per metric is {largest}: none is "
        f"1.00, so its divisor is not the worst of its four methods' means, and the paper does "
        f"not say what it is. Our values under two candidate divisors, against the paper's 16 "
        f"numbers:\n\n{table}\n\n{verdict}"
    )
    return "\n".join(lines)


def _methods_with(settings: dict, weighting: str, scale: str | None = None) -> list[str]:
    return [
        name
        for name, s in settings.items()
        if s.get("weighting") == weighting and (scale is None or s.get("coordinate_scale") == scale)
    ]


def _mean_weights(rows, method: str) -> np.ndarray | None:
    weights = [
        [float(r[k]) for k in ("w_x", "w_t", "w_l")]
        for r in rows
        if r["method"] == method and r.get("w_x") not in (None, "")
    ]
    return np.mean(weights, axis=0) if weights else None


def reading_section(rows, shapes, methods, settings: dict) -> str:
    """Plain-words reading of where and why the results differ from the paper's; each bullet
    appears only for methods run with the settings it is about (``settings``: run.json's
    method settings) and its claims are computed."""
    parts = []
    cartesian = next(iter(_methods_with(settings, "cartesian")), None)
    for name in _methods_with(settings, "auto", "as-printed"):
        auto = [r for r in rows if r["method"] == name and r.get("w_x") not in (None, "")]
        if not auto:
            continue
        cartesian_like = sum(float(r["w_x"]) > 0.99 for r in auto)
        text = (
            f"- **`{name}` (weighting auto, as-printed coordinates):** w_X > 0.99 on "
            f"{cartesian_like} of {len(auto)} shapes (mean weights "
            f"{_format_weights(_mean_weights(rows, name))})"
        )
        if cartesian_like > len(auto) / 2:
            text += (
                ". Eq. (alphas) picks alpha to minimise the Cartesian residual sum_j J_X(D_j) of "
                "the new map, and the weighting that minimises a Cartesian residual is, up to "
                "smoothing, the Cartesian one"
                + (f", so `{name}` and `{cartesian}` nearly coincide" if cartesian else "")
                + f". The paper's NShape weights {_format_weights(PAPER_NSHAPE_WEIGHTS)} cannot "
                "come from this search."
            )
        else:
            text += "."
        parts.append(text)
    frechet = metric_matrix(rows, shapes, methods, "frechet")
    for name in _methods_with(settings, "beta-only", "as-printed"):
        beta = _mean_weights(rows, name)
        if beta is None:
            continue
        worst = int(np.sum(np.nanargmax(frechet, axis=1) == methods.index(name)))
        parts.append(
            f"- **`{name}` (alpha fixed at 1/3, beta scaling, as-printed coordinates):** mean "
            f"weights {_format_weights(beta)}; the worst Fréchet distance on {worst} of "
            f"{len(shapes)} shapes. With the paper's differential coordinates a 1000-sample "
            f"demonstration's tangent is about 10 times, and its Laplacian about 100 times, "
            f"smaller than a 100-node map's, so beta_L is small and w_L = alpha_L / beta_L "
            f"large, pulling the map towards zero Laplacian (straight segments)."
        )
    means = np.nanmean(frechet, axis=0)
    for name in _methods_with(settings, "beta-only", "per-node"):
        nshape = [r for r in rows if r["method"] == name and r["shape"] == "NShape"]
        if not nshape or nshape[0].get("w_x") in (None, ""):
            continue
        w = [float(nshape[0][k]) for k in ("w_x", "w_t", "w_l")]
        text = (
            f"- **`{name}` (beta scaling on per-node coordinates):** NShape weights "
            f"{_format_weights(w)} (the paper's: {_format_weights(PAPER_NSHAPE_WEIGHTS)}); mean "
            f"Fréchet distance {means[methods.index(name)]:.2f} mm"
        )
        if cartesian:
            text += f" against {means[methods.index(cartesian)]:.2f} mm for `{cartesian}`"
        parts.append(text + ".")
    return "\n".join(parts) or "No method with the settings these notes are about was run."


def _mean_tables(rows: list[dict], shapes: list[str], methods: list[str]) -> tuple[str, str]:
    """The mean of each metric over the shapes, per method: absolute (with units) and
    normalised by the worst method's mean (no units); the best of each row in bold."""
    absolute = _table(["metric", *methods], [
        [f"{METRIC_NAMES[k]} ({METRIC_UNITS[k]})",
         *_bold_min(np.nanmean(metric_matrix(rows, shapes, methods, k), axis=0))]
        for k in ALL_METRICS
    ])  # fmt: skip
    normalised = _table(["metric", *methods], [
        [METRIC_NAMES[k],
         *_bold_min(normalised_by_worst_method(metric_matrix(rows, shapes, methods, k)),
                    lambda v: f"{v:.2f}")]
        for k in ALL_METRICS
    ])  # fmt: skip
    return absolute, normalised


def protocol_section(folder: Path, protocol: str) -> tuple[str, list[dict], dict]:
    """The README section of one protocol; also its rows and run info."""
    rows = read_rows(folder / "results.csv")
    info = _run_info(folder)
    shapes, methods = _in_order(rows, "shape"), _in_order(rows, "method")
    absolute, normalised = _mean_tables(rows, shapes, methods)
    hyperparameters = fitted_hyperparameters_table(rows, methods)
    tuned = tuned_settings_table(rows, methods)
    failures = [r for r in rows if r["error"]]
    failure_text = (
        "\n".join(f"- {r['method']} on {r['shape']}: {r['error']}" for r in failures)
        if failures
        else "None: every method produced every path on every shape."
    )
    flag = "" if protocol == "paper" else f" --protocol {protocol}"
    run = (
        f"{info['elapsed_seconds']:.0f} s wall time with {info['jobs']} processes"
        if "elapsed_seconds" in info
        else "run details not recorded"
    )
    computed_by = info.get("computed_by")
    if "this_run" in info and isinstance(computed_by, dict):  # the last run computed nothing
        date = str(computed_by.get("date_utc", "")).replace("T", " ").replace("+00:00", " UTC")
        run += (f" (of the run that computed the rows, on {date}; the last run, which ran none, "
                "only rebuilt the report)")  # fmt: skip
    text = f"""## Protocol `{protocol}`

`{info.get("command", f"python -m experiments.lasa{flag}")}` → `{protocol}/` ({len(shapes)}
shapes, {len(methods)} methods, {run}; provenance in `{protocol}/run.json`):
{PROTOCOL_TEXT[protocol]}. Jerk is of each reproduction alone (uniform in time over a
duration of 1), averaged over the reproductions. Lower is better everywhere. Per-shape values:
[`{protocol}/results.csv`]({protocol}/results.csv).

### Mean over shapes

{absolute}

### Mean over shapes, normalised by the worst method (no units)

{normalised}

### Against the paper's Table I

{table_one_section(rows, shapes, methods)}

### Fitted hyperparameters

Median over the shapes of each fitted value: w (normalised to sum 1), alpha, beta, lambda
and mu (as fitted: they scale with the cluster sizes and the data's units), the gains
lambda_0, mu_0, the held-out RMS distance of the validated choice (mm), the exponent p of its
node factors (0: constant weights along the map), the EM's M-steps (median and largest over
the shapes) and how many fits met its stopping rule; and NShape's weights
(the paper reports (0.01, 0.07, 0.92) for its auto weighting).

{hyperparameters}

### Tuned baselines

The baselines run under their plain names are tuned at every fit by the held-out criterion
that chooses mc-elmap's own parameters (`mcelmap.tuner`: leave one demonstration out, each
held-out demonstration reproduced from its own ends and scored by its samples' distance to
the reproduction, on the training demonstrations only; the Cartesian and uniform maps in
mc-elmap's own batched form, `MCElmap(tune_gain=True)`, so they differ from mc-elmap only in
the weights); `<name>/default` is the same method untuned. The settings chosen, and on how
many shapes:

{tuned}

### Failures

{failure_text}

![boxplots]({protocol}/boxplots.png)

![shapes]({protocol}/shapes.png)
"""
    return text, rows, info


NUMERIC_FIT_COLUMNS = tuple(c for c in FIT_COLUMNS if c != "tuned")


def tuned_settings_table(rows, methods) -> str:
    """Per tuned method: the settings its tuner chose, with on how many shapes each."""
    table = []
    for method in methods:
        chosen = [r["tuned"] for r in rows if r["method"] == method and r.get("tuned")]
        if not chosen:
            continue
        counts = sorted(Counter(chosen).items(), key=lambda kv: (-kv[1], kv[0]))
        rms = [float(r["validation_rms"]) for r in rows
               if r["method"] == method and r.get("validation_rms") not in ("", None)]  # fmt: skip
        table.append([method, "; ".join(f"{s} ({n})" for s, n in counts),
                      format_number(float(np.median(rms))) if rms else ""])  # fmt: skip
    header = ["method", "chosen setting (shapes)", "held-out RMS (mm), median"]
    return _table(header, table) if table else "No tuned method was run."


def fitted_hyperparameters_table(rows, methods) -> str:
    """Per method with fitted hyperparameters: their medians over the shapes, NShape's w."""
    table = []
    for method in methods:
        fitted = [r for r in rows if r["method"] == method and r.get("w_x") not in ("", None)]
        if not fitted:
            continue
        median = {
            column: float(np.median([float(r[column]) for r in fitted]))
            for column in NUMERIC_FIT_COLUMNS
            if all(r.get(column) not in ("", None) for r in fitted)
        }
        nshape = next((r for r in fitted if r["shape"] == "NShape"), {})
        iterations = [int(float(r["n_iter"])) for r in fitted if r.get("n_iter") not in ("", None)]
        converged = sum(r.get("converged") == "True" for r in fitted)
        table.append(
            [
                method,
                format_triple(median, "w"),
                format_triple(median, "alpha"),
                format_triple(median, "beta"),
                *(format_number(median.get(k, "")) for k in NUMERIC_FIT_COLUMNS[9:]),
                f"{np.median(iterations):g}, {max(iterations)}" if iterations else "",
                f"{converged}/{len(fitted)}",
                format_triple(nshape, "w"),
            ]
        )
    header = ["method", "w", "alpha", "beta", "lambda", "mu", "lambda_0", "mu_0",
              "held-out RMS (mm)", "node power p", "EM iterations (median, max)", "converged",
              "NShape w"]  # fmt: skip
    return _table(header, table) if table else "No method with fitted weights was run."


def mccb_summary(rows) -> dict:
    """Per shape: the mean over demonstrations of each source's metrics, and ours / published.

    Returns ``{"shapes": [...], "mean": {source: {metric: (S,)}}, "ratio": {variant:
    {metric: (S,)}}, "weights": {source: (S, 3)}, "recomputed": {metric: largest relative
    difference between the published values and ours recomputed on their reproductions}}``.
    """
    shapes = _in_order(rows, "shape")
    sources = _in_order(rows, "source")
    mean: dict = {}
    weights: dict = {}
    for source in sources:
        mean[source] = {}
        for metric, _, _ in CHECK_METRICS:
            mean[source][metric] = np.array([
                np.mean([_number(r.get(metric)) for r in rows
                         if r["shape"] == s and r["source"] == source])
                for s in shapes
            ])  # fmt: skip
        weights[source] = np.array([
            next(([_number(r.get(k)) for k in ("w_pos", "w_grad", "w_lap")] for r in rows
                  if r["shape"] == s and r["source"] == source), [math.nan] * 3)
            for s in shapes
        ])  # fmt: skip
    ratio = {
        v: {m: mean[v][m] / mean["published"][m] for m, _, _ in CHECK_METRICS}
        for v in CHECK_VARIANTS
        if v in mean
    }
    recomputed = {}
    for metric, _, _ in CHECK_METRICS:
        pub = {(r["shape"], r["demo"]): _number(r.get(metric)) for r in rows
               if r["source"] == "published"}  # fmt: skip
        rec = [(_number(r.get(metric)), pub.get((r["shape"], r["demo"]), math.nan))
               for r in rows if r["source"] == "published/recomputed"]  # fmt: skip
        recomputed[metric] = max((abs(a / b - 1) for a, b in rec if b), default=math.nan)
    return {"shapes": shapes, "mean": mean, "ratio": ratio, "weights": weights,
            "recomputed": recomputed}  # fmt: skip


def _mccb_table(summary: dict) -> str:
    """Ours against theirs per shape and metric (means over the demonstrations, the ratio),
    the weights of each, and the median and overall ratios."""
    shapes, mean, ratio = summary["shapes"], summary["mean"], summary["ratio"]["ours"]
    header = ["shape"]
    for _, _, title in CHECK_METRICS:
        name, unit = title.split(" (")
        header += [f"{name} ours ({unit}", f"{name} theirs ({unit}", f"{name} ratio"]
    header += ["w ours (pos, grad, lap)", "w theirs"]
    body = []
    for j, shape in enumerate(shapes):
        cells = [shape]
        for metric, _, _ in CHECK_METRICS:
            ours, theirs = mean["ours"][metric][j], mean["published"][metric][j]
            cells += [_fmt(ours), _fmt(theirs), f"{ratio[metric][j]:.2f}"]
        cells += [_format_weights(summary["weights"][s][j]) for s in ("ours", "published")]
        body.append(cells)
    median = ["**median ratio over shapes**"]
    overall = ["mean over shapes (ratio of the means)"]
    for metric, _, _ in CHECK_METRICS:
        median += ["", "", f"**{np.nanmedian(ratio[metric]):.2f}**"]
        ours, theirs = np.nanmean(mean["ours"][metric]), np.nanmean(mean["published"][metric])
        overall += [_fmt(ours), _fmt(theirs), f"{ours / theirs:.2f}"]
    body += [median + ["", ""], overall + ["", ""]]
    return _table(header, body)


def mccb_section(folder: Path) -> str:
    rows = read_rows(folder / "results.csv")
    info = _run_info(folder)
    summary = mccb_summary(rows)
    shapes = summary["shapes"]
    recomputed = ", ".join(
        f"{title.split(' (')[0]} {summary['recomputed'][m]:.1g}" for m, _, title in CHECK_METRICS
    )
    worst = max(summary["recomputed"].values())
    agreement = (
        ": the definitions are theirs"
        if worst < 1e-9
        else ": the definitions differ, so the ratios below are not like for like"
    )
    variant = ""
    if "ours/no-preprocessing" in summary["ratio"]:
        plain = summary["ratio"]["ours/no-preprocessing"]
        medians = ", ".join(
            f"{title.split(' (')[0]} {np.nanmedian(plain[m]):.2f}" for m, _, title in CHECK_METRICS
        )
        variant = (
            f"- Our MCCB aligns (DTW) and smooths (5-sample moving average) its input, and "
            f"these demonstrations are already aligned and smoothed, so `ours` preprocesses "
            f"them twice. With its preprocessing off (`ours/no-preprocessing` in the CSV) the "
            f"median ratios are {medians}.\n"
        )
    failures = sorted({(r["source"], r["shape"], r["error"]) for r in rows if r["error"]})
    failure_text = "".join(f"- FAILED {s} on {sh}: {e}\n" for s, sh, e in failures)
    return f"""## Our MCCB against MCCB's published numbers

`python -m experiments.lasa mccb-check` → `{MCCB_CHECK_DIR}/` ({len(shapes)} shapes; reference
`{info.get("reference_dir", "?")}`, seed {info.get("seed", "?")}). In MCCB's own protocol and on
its authors' own data: their 7 preprocessed demonstrations per shape (DTW-aligned to the first,
every 10th sample, 5-sample moving average: 100 samples, mm, from `lasa_curves.npz`). Our `mccb`
(`make_method("mccb", n_nodes=100)`) is fitted to those seven, reproduces each from its own
first and last sample, and is scored against that same demonstration; "theirs" is the
`optimal weighting` rows of their `lasa_metrics.csv`. Each cell is the mean over the seven
demonstrations; ratio = ours / theirs (below 1: ours is closer to the demonstrations). SSE is the
sum over the 100 samples of the squared distance (`mcelmap.metrics.sse`, which does not resample
two curves of equal length), DTW the classic one (Euclidean, steps (1,0), (0,1), (1,1), no
window), Fréchet the discrete one. Our metrics applied to their stored reproductions give their
published values to a largest relative difference of {recomputed}{agreement}.
Per-demonstration values: [`{MCCB_CHECK_DIR}/results.csv`]({MCCB_CHECK_DIR}/results.csv).

{_mccb_table(summary)}

Caveats:

- Their weight search (SQP) starts from a random point of the simplex, so their weights and
  numbers are one draw; ours starts from the uniform weights and is deterministic for a seed
  (the seed only initialises the mixtures' k-means++). Part of any ratio is that draw.
- Swept error area is left out: the SEA values they stored are not what their published
  `swept_error_area.m` computes (about 14 times smaller; they match a polygon over a crossed
  vertex order), so there is no one definition to compare against. Hausdorff distance (also in
  their file) is left out as well: `mcelmap.metrics` has none.
- Their numbers come from their MATLAB implementation (its GMM initialisation and covariance
  regularisation); ours from `mcelmap.baselines.mccb`, which documents where it differs.
{variant}{failure_text}
![ratios]({MCCB_CHECK_DIR}/ratios.png)
"""


def _methods_text(settings: dict) -> str:
    if not settings:
        return "Method settings not recorded (see `mcelmap.baselines`)."
    return (
        "Methods, as `mcelmap.baselines.make_method` built them for the run: "
        + "; ".join(f"`{name}` = {s.get('description', '?')}" for name, s in settings.items())
        + "."
    )


def _weights_and_timing(rows, methods) -> str:
    nshape = [r for r in rows if r["shape"] == "NShape" and r.get("w_x") not in (None, "")]
    weights = _table(
        ["method", "w_X", "w_T", "w_L"],
        [[r["method"], *(f"{float(r[k]):.3f}" for k in ("w_x", "w_t", "w_l"))] for r in nshape]
        + [["paper (MC-Elmap)", *(f"{w:.2f}" for w in PAPER_NSHAPE_WEIGHTS)]],
    )
    shapes = _in_order(rows, "shape")
    fit = np.nanmedian(metric_matrix(rows, shapes, methods, "fit_seconds"), axis=0)
    per_path = metric_matrix(rows, shapes, methods, "reproduce_seconds") / metric_matrix(
        rows, shapes, methods, "n_paths"
    )
    timing = _table(
        ["", *methods],
        [["median fit (s)", *(f"{v:.3f}" for v in fit)],
         ["median reproduction (s)", *(f"{v:.4f}" for v in np.nanmedian(per_path, axis=0))]],
    )  # fmt: skip
    nshape_text = f"## NShape weights\n\n{weights}\n\n" if nshape else ""
    return f"{nshape_text}## Fit and reproduction time\n\n{timing}\n"


def write_index(out: Path) -> Path:
    """Write ``out/README.md`` from the parts present; returns its path.

    Raises FileNotFoundError if ``out`` holds none of ``paper/``, ``per-demo/`` and
    ``mccb-check/`` results.
    """
    present = [p for p in PROTOCOL_DIRS if (out / p / "results.csv").is_file()]
    has_check = (out / MCCB_CHECK_DIR / "results.csv").is_file()
    has_smoothness = (out / SMOOTHNESS_DIR / "results.csv").is_file()
    if not present and not has_check and not has_smoothness:
        raise FileNotFoundError(
            f"{out} has no paper/, per-demo/ or {MCCB_CHECK_DIR}/ results.csv: run "
            f"python -m experiments.lasa [--protocol ...] or mccb-check first"
        )
    sections, first = [], None
    for protocol in present:
        text, rows, info = protocol_section(out / protocol, protocol)
        sections.append(text)
        first = first or (rows, info)
    if has_check:
        sections.append(mccb_section(out / MCCB_CHECK_DIR))
    if has_smoothness:
        sections.append(smoothness_section(out / SMOOTHNESS_DIR))
    common = ""
    if first:
        rows, info = first
        methods = _in_order(rows, "method")
        settings = info.get("method_settings", {})
        common = (
            f"{_methods_text(settings)}\n\n## Reading\n\n"
            f"{reading_section(rows, _in_order(rows, 'shape'), methods, settings)}\n\n"
            f"{_weights_and_timing(rows, methods)}\n"
            f"(Weights and fit times from the `{present[0]}` run; both protocols fit the same "
            f"models, they differ only in the reproductions and what they are scored against.)"
        )
    parts = ", ".join(f"[`{p}`](#protocol-{p})" for p in present) or "none"
    text = f"""# LASA experiment

LASA handwriting shapes (7 demonstrations of 1000 points per shape, mm), every method fitted to
the seven demonstrations and reproducing with 100 nodes. Two protocols (protocols run here:
{parts}), each with its own sub-folder, `results.csv` (a `protocol` column says which), figures
and `run.json`:

- `paper/` (`python -m experiments.lasa`): {PROTOCOL_TEXT["paper"]};
- `per-demo/` (`python -m experiments.lasa --protocol per-demo`): {PROTOCOL_TEXT["per-demo"]}.

`{MCCB_CHECK_DIR}/` (`python -m experiments.lasa mccb-check`) compares our MCCB with the numbers
its authors published, on their data and in their protocol; `{SMOOTHNESS_DIR}/` (`python -m
experiments.lasa smoothness`) the default map's jerk against its closeness over the gain. This
README is rebuilt from those files after every run (or by `python -m experiments.lasa report`).

{common}

{chr(10).join(sections)}"""
    path = out / "README.md"
    write_text_atomically(path, text)
    return path
