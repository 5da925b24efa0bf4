"""The generalisation report: success against perturbation size, with honest statistics.

Per skill (``<out>/README.md``): per axis a figure of success against the perturbation's size,
one curve per method with its 95% Wilson band (``curves_<axis>.png``), the table behind it
(every cell ``k/n (lo-hi%)``), each curve's normalised area with its stratified bootstrap
interval (strata: the levels), the failure reasons per level; the methods compared pair by pair
on the same episodes (McNemar's exact test); success over every level and axis with a
stratified bootstrap interval; how many starts the sampler redrew, and why. The index
(:func:`write_index`, ``reports/generalise/README.md``) aggregates over skills. The statistics
are :mod:`experiments.reporting.statistics`'.
"""

from __future__ import annotations

import csv
import re
from collections import Counter, defaultdict
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.protocols.perturbation import AXES, NONE  # noqa: E402
from experiments.reporting import statistics as st  # noqa: E402
from experiments.reporting.figures import method_colours  # noqa: E402
from experiments.reporting.fit_summary import fitted_model  # noqa: E402
from experiments.reporting.rail import (  # noqa: E402
    comparisons_text,
    markdown_table,
    paired_comparisons,
)
from experiments.running.files import write_text_atomically  # noqa: E402

#: The columns that identify an episode apart from its method: methods are paired on them.
EPISODE_COLUMNS = ("axis", "level", "draw", "placement", "start_group", "test_user", "demo")


def _success(row: dict) -> bool:
    return row.get("success") == "True"


def _level(row: dict) -> float:
    return float(row["level"] or 0)


def methods_of(rows: Sequence[dict]) -> list[str]:
    """The methods of ``rows``, in the order they first appear."""
    return list(dict.fromkeys(r["method"] for r in rows))


def _axis_heading(axis: str) -> str:
    """``start tip moved (cm)``; the demonstrations axis' levels are counts."""
    meta = AXES[axis]
    return f"{meta.title} ({'number' if axis == 'demos' else meta.unit})"


def curve_cells(rows: Sequence[dict], axis: str) -> dict[str, dict[float, list[bool]]]:
    """Per method, per level of ``axis`` the outcomes of its episodes; the unperturbed episodes
    are level 0 of every axis but ``demos`` (whose models learn from fewer demonstrations of
    their group than the unperturbed ones)."""
    cells: dict[str, dict[float, list[bool]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if r["axis"] == axis or (r["axis"] == NONE and axis != "demos"):
            cells[r["method"]][_level(r)].append(_success(r))
    return {m: dict(sorted(levels.items())) for m, levels in cells.items()}


def curve_area(levels: dict[float, list[bool]]) -> st.Estimate:
    """A curve's normalised area (1: success at every level) with its stratified bootstrap
    interval (each level resampled on its own)."""
    xs = sorted(levels)
    if len(xs) < 2:
        return st.Estimate(float("nan"), float("nan"), float("nan"))
    return st.stratified_interval([levels[x] for x in xs], st.area_under_curve(xs))


def pooled_success(rows: Sequence[dict], strata_of=lambda r: (r["axis"], r["level"])
                   ) -> dict[str, st.Estimate]:  # fmt: skip
    """Per method the mean success over strata (default: every (axis, level) weighs the same)
    with its stratified bootstrap interval."""
    strata: dict[str, dict[tuple, list[bool]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        strata[r["method"]][strata_of(r)].append(_success(r))
    return {m: st.stratified_interval(list(s.values())) for m, s in strata.items()}


def short_reason(reason: str) -> str:
    """A failure reason without its numbers, for counting (``ik: cannot follow the path at
    t = 3.2 s`` and ``... 4.1 s`` are one reason)."""
    text = reason.removeprefix("crashed: ").split(" (")[0]
    return re.sub(r"-?\d+(\.\d+)?(e-?\d+)?", "#", text)[:70] or "no success (task not done)"


def failure_text(rows: Sequence[dict]) -> str:
    """The failure reasons of ``rows`` with their counts, most frequent first."""
    reasons = Counter(short_reason(r["reason"]) for r in rows if not _success(r))
    return "; ".join(f"{reason} ({n})" for reason, n in reasons.most_common(3)) or "-"


def plot_curves(rows: Sequence[dict], axis: str, skill: str, path: Path) -> None:
    """Success (%) against the level of ``axis``, one curve per method with its 95% Wilson band."""
    cells = curve_cells(rows, axis)
    colours = method_colours(methods_of(rows))
    fig, ax = plt.subplots(figsize=(8.0, 4.2), constrained_layout=True)
    span = max((x for levels in cells.values() for x in levels), default=1.0) or 1.0
    for index, (method, levels) in enumerate(cells.items()):
        # Each method's points a little to the side, so that equal curves do not hide.
        nudge = (index - (len(cells) - 1) / 2) * 0.006 * span
        xs = np.array(sorted(levels))
        k = np.array([sum(levels[x]) for x in xs])
        n = np.array([len(levels[x]) for x in xs])
        bands = [st.wilson_interval(int(a), int(b)) for a, b in zip(k, n, strict=True)]
        low, high = np.array(bands).T
        ax.plot(xs + nudge, 100 * k / n, "o-", color=colours[method], label=method, lw=1.6, ms=4)
        ax.fill_between(xs + nudge, 100 * low, 100 * high, color=colours[method], alpha=0.10,
                        lw=0)  # fmt: skip
    meta = AXES[axis]
    if axis == "demos":
        ax.invert_xaxis()  # fewer demonstrations to the right: the perturbation grows
    ax.set_xlabel(_axis_heading(axis))
    ax.set_ylabel("success (%), 95% Wilson band")
    ax.set_ylim(-3, 103)
    ax.axhline(50, color="0.6", lw=0.8, ls=":")
    n_episodes = max((len(v) for levels in cells.values() for v in levels.values()), default=0)
    ax.set_title(f"{skill}: success against {meta.title} ({n_episodes} episodes per point; "
                 "points nudged sideways per method)", fontsize=10)  # fmt: skip
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def axis_section(rows: Sequence[dict], axis: str) -> str:
    """An axis' table: per method every level's success with its interval and the area."""
    cells = curve_cells(rows, axis)
    levels = sorted({x for per in cells.values() for x in per})
    meta = AXES[axis]
    table = []
    for method, per in cells.items():
        entry = {"method": method}
        for x in levels:
            outcomes = per.get(x, [])
            name = "none" if x == 0 else meta.label(x)
            entry[name] = st.successes_text(outcomes) if outcomes else ""
        entry["area (95% CI)"] = curve_area(per).text()
        table.append(entry)
    failures = []
    for x in levels:
        at = [r for r in rows if (r["axis"] == axis and _level(r) == x) or
              (x == 0 and r["axis"] == NONE and axis != "demos")]  # fmt: skip
        per_method = [f"{m}: {failure_text([r for r in at if r['method'] == m])}"
                      for m in methods_of(at) if not all(_success(r) for r in at
                                                         if r["method"] == m)]  # fmt: skip
        label = "none" if x == 0 else meta.label(x)
        failures.append(f"- {label}: " + ("; ".join(per_method) if per_method else "no failure"))
    return (f"### {_axis_heading(axis)}\n\n![{axis}](curves_{axis}.png)\n\n"
            f"{markdown_table(table)}\n\nFailures per level (reason, count; the three most "
            f"frequent per method):\n\n" + "\n".join(failures) + "\n")  # fmt: skip


def paired_section(rows: Sequence[dict]) -> str:
    """Every method against the one with the most successes, on the episodes both ran (paired
    by :data:`EPISODE_COLUMNS`: every axis and level), as the RAIL reports compare them."""
    groupings = paired_comparisons(list(rows), lambda r: tuple(r[c] for c in EPISODE_COLUMNS))
    texts = [comparisons_text(g) for g in groupings] or ["No episodes."]
    return ("Over every axis and level, the episodes paired by perturbation and demonstration."
            "\n\n" + "\n\n".join(texts) + "\n")


def sampler_text(sampler) -> str:
    """How many starts the sampler redrew per level, and why."""
    lines = []
    for (axis, level), reasons in sorted(sampler.redrawn.items()):
        if reasons:
            counts = Counter(short_reason(r) for r in reasons)
            why = "; ".join(f"{r} ({n})" for r, n in counts.most_common())
            lines.append(f"- {AXES[axis].title} {AXES[axis].label(level)}: {len(reasons)} "
                         f"redrawn ({why})")  # fmt: skip
    return "\n".join(lines) or "No start was redrawn: every drawn start was reachable."


def fit_text(fits) -> str:
    """The fits: how many per method, their median time, any fault, and for the methods with
    an EM its iterations (median and largest) and how many fits converged."""
    per: dict[str, list] = defaultdict(list)
    for fit, outcome in fits:
        per[fit.method.spec].append(outcome)
    table = []
    for method, outcomes in per.items():
        entry = {"method": method, "fits": len(outcomes),
                 "median fit (s)": f"{np.nanmedian([x.seconds for x in outcomes]):.3f}",
                 "failed": sum(bool(x.fault) for x in outcomes)}  # fmt: skip
        models = [fitted_model(x.model) for x in outcomes]
        iterations = [m.n_iter_ for m in models if hasattr(m, "n_iter_")]
        converged = [bool(m.converged_) for m in models if hasattr(m, "n_iter_")]
        entry["EM iterations (median, max)"] = (
            f"{np.median(iterations):g}, {max(iterations)}" if iterations else ""
        )
        entry["converged"] = f"{sum(converged)}/{len(converged)}" if converged else ""
        table.append(entry)
    return markdown_table(table)


def write_report(out: Path, protocol, rows: Sequence[dict], fits, sampler, *, command: str,
                 executor: str, computed: dict, elapsed: float) -> Path:  # fmt: skip
    """``out/README.md`` and the curves of ``rows`` (the results of the current code)."""
    axes = [axis for axis, _ in protocol.run_levels if any(r["axis"] == axis for r in rows)]
    for axis in axes:
        plot_curves(rows, axis, protocol.skill, out / f"curves_{axis}.png")
    pooled = pooled_success(rows)
    ranked = sorted(pooled.items(), key=lambda x: -x[1].value)
    overall = markdown_table([{"method": m, "success over levels (95% CI)": e.percent_text()}
                              for m, e in ranked])  # fmt: skip
    levels = "; ".join(f"{AXES[a].title}: {', '.join(AXES[a].label(v) for v in lv)}"
                       for a, lv in protocol.run_levels)  # fmt: skip
    ran = computed.get("ran", 0)
    by = (f" by `{computed['command']}` ({computed['date_utc']})" if computed.get("command")
          else "")  # fmt: skip
    speed = (f"{ran} episodes were run{by} in {computed.get('elapsed_seconds', elapsed):.0f} s "
             f"on {executor}" if ran else "No episode was run by the last command")  # fmt: skip
    text = (
        f"# Generalisation: {protocol.skill}\n\n"
        f"Rebuilt by `{command}`. {speed}; {len(rows)} episodes in this report "
        f"({protocol.run_episodes} per level and method, dealt round-robin over the training "
        f"groups; one model per object placement and start pose, as the RAIL job's default). "
        f"Levels: {levels}. Level 0 (`none`) is the unperturbed reproduction of the same "
        f"demonstrations; the `demos` axis' models learn from k of their group's demonstrations "
        f"and reproduce one left out, to the scene's goal. Every method runs the same episodes "
        f"(`python -m experiments.generalise --help` and "
        f"`experiments/protocols/perturbation.py` say how they are drawn).\n\n"
        f"Success is a share of episodes with its 95% Wilson interval; a curve's area is the "
        f"trapezoid of its success over the levels divided by their range (1: success at every "
        f"level), with a stratified bootstrap 95% interval (each level's episodes resampled on "
        f"their own, {st.N_RESAMPLES} resamples).\n\n"
        f"## Success over every axis and level\n\n{overall}\n\n"
        f"## Paired comparisons\n\n{paired_section(rows)}\n"
        f"## Per axis\n\n" + "\n".join(axis_section(rows, a) for a in axes) +
        f"\n## Starts redrawn\n\n{sampler_text(sampler)}\n\n## Fits\n\n{fit_text(fits)}\n"
    )  # fmt: skip
    write_text_atomically(out / "README.md", text)
    return out / "README.md"


def read_rows(path: Path) -> list[dict]:
    """The rows of a generalisation results.csv."""
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def headline(rows_by_skill: dict[str, list[dict]]) -> list[dict]:
    """Per skill and axis the methods whose curve has the largest area (several when tied),
    with its interval, and the best of the others."""
    table = []
    for skill, rows in rows_by_skill.items():
        for axis in AXES:
            if not any(r["axis"] == axis for r in rows):
                continue
            areas = sorted(((curve_area(per), m) for m, per in curve_cells(rows, axis).items()),
                           key=lambda x: -x[0].value)  # fmt: skip
            top = areas[0][0]
            best = [m for a, m in areas if a.value == top.value]
            rest = [(a, m) for a, m in areas if a.value < top.value]
            entry = {"skill": skill, "axis": AXES[axis].title,
                     "holds up furthest (area, 95% CI)": f"{', '.join(best)} {top.text()}",
                     "next": f"{rest[0][1]} {rest[0][0].text()}" if rest else "-"}  # fmt: skip
            table.append(entry)
    return table


#: The method the benchmark's own target is about: its curve against the best other one's.
OURS = "mc-elmap"
#: Why, by design, :data:`OURS` can lose along an axis (said where its curve is below the best
#: other's interval).
OURS_LIMITS = {
    "start": "the start is pinned outside the demonstrated starts, and the held-out criterion "
    "only ever reproduces from the demonstrations' own starts, a few cm apart: it weighs how "
    "the shape is carried to a new start by what it sees there",
    "shift": "the map's Cartesian targets stay where the object was demonstrated (the world "
    "frame): within a training group the object never moves, so nothing in the "
    "demonstrations says which frame a node belongs to (mcelmap.node_weights, 'frames')",
    "yaw": "as for a moved object, and a turn moves the parts away from the object's centre "
    "further than its goal",
    "demos": "with k demonstrations the held-out criterion has k folds to choose from",
}


def ours_against_best(rows_by_skill: dict[str, list[dict]]) -> list[dict]:
    """Per skill and axis, :data:`OURS`'s area against the largest other one's: "at least as
    large", "within its interval" (ours at or above the other's lower bound) or "below its
    interval". Empty when :data:`OURS` did not run."""
    table = []
    for skill, rows in rows_by_skill.items():
        for axis in AXES:
            cells = curve_cells(rows, axis)
            if OURS not in cells or len(cells) < 2 or not any(r["axis"] == axis for r in rows):
                continue
            ours = curve_area(cells.pop(OURS))
            other, best = max(((curve_area(per), m) for m, per in cells.items()),
                              key=lambda x: x[0].value)  # fmt: skip
            if ours.value >= other.value:
                verdict = "at least as large"
            elif ours.value >= other.lower:
                verdict = "within its interval"
            else:
                verdict = "below its interval"
            table.append({"skill": skill, "axis": AXES[axis].title,
                          f"{OURS} (area, 95% CI)": ours.text(),
                          "best other (area, 95% CI)": f"{best} {other.text()}",
                          f"{OURS} against it": verdict})  # fmt: skip
    return table


def _ours_section(rows_by_skill: dict[str, list[dict]]) -> str:
    table = ours_against_best(rows_by_skill)
    if not table:
        return ""
    verdict = f"{OURS} against it"
    below = [r for r in table if r[verdict].startswith("below")]
    titles = {spec.title: axis for axis, spec in AXES.items()}
    reasons = "".join(
        f"- {title}: {OURS_LIMITS[titles[title]]}.\n"
        for title in dict.fromkeys(r["axis"] for r in below)
    )
    where = ", ".join(f"{r['skill']} {r['axis']}" for r in below)
    return (
        f"## {OURS} against the best other method\n\nPer skill and axis, {OURS}'s area "
        "against the largest of the other methods' (below its interval: smaller than the "
        "other's 95% lower bound). "
        + (f"Below: {where}. Why, by axis:\n\n{reasons}" if below else "Never below.")
        + f"\n\n{markdown_table(table)}\n\n"
    )


def write_index(root: Path, skills: Sequence[str]) -> Path:
    """``root/README.md``: the headline per skill and axis and the success of each method over
    every skill, axis and level (stratified bootstrap: each (skill, axis, level) a stratum)."""
    rows_by_skill = {s: read_rows(root / s / "results.csv") for s in skills
                     if (root / s / "results.csv").exists()}  # fmt: skip
    if not rows_by_skill:
        raise FileNotFoundError(f"no generalisation results under {root}")
    every = [r for rows in rows_by_skill.values() for r in rows]
    pooled = pooled_success(every, lambda r: (r["skill"], r["axis"], r["level"]))
    ranked = sorted(pooled.items(), key=lambda x: -x[1].value)
    overall = markdown_table([{"method": m, "success over skills and levels (95% CI)":
                               e.percent_text()} for m, e in ranked])  # fmt: skip
    links = "\n".join(f"- [{s}]({s}/README.md)" for s in rows_by_skill)
    text = (
        "# Generalisation benchmark\n\nRebuilt by `python -m experiments.generalise summary` "
        "from the per-skill runs below. Each method's success as the start, the object or the "
        "number of demonstrations moves away from what was demonstrated.\n\n"
        "## Which method holds up furthest\n\nPer skill and axis, the method whose success "
        "curve has the largest normalised area (1: success at every level), with its "
        "stratified bootstrap 95% interval, and the next one; overlapping intervals mean the "
        "order is not settled at this n.\n\n"
        f"{markdown_table(headline(rows_by_skill))}\n\n"
        f"{_ours_section(rows_by_skill)}"
        "## Success over every skill, axis and level\n\nEach (skill, axis, level) weighs the "
        f"same; stratified bootstrap 95% intervals.\n\n{overall}\n\n{links}\n"
    )
    write_text_atomically(root / "README.md", text)
    return root / "README.md"
