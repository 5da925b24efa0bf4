"""The README, tables and figures of a RAIL run (:mod:`experiments.rail`)."""

from __future__ import annotations

import csv
import dataclasses
import inspect
import json
import textwrap
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from envs import Skill, get_skill  # noqa: E402
from experiments.protocols.rail import ALL_STARTS  # noqa: E402
from experiments.protocols.rail import GROUPINGS as PROTOCOL_GROUPINGS  # noqa: E402
from experiments.reporting.fit_summary import (  # noqa: E402
    fit_summary,
    fitted_model,
    format_number,
    format_triple,
    tuning_text,
)
from experiments.reporting.statistics import (  # noqa: E402
    ALPHA,
    PairedComparison,
    p_text,
    paired_comparison,
    paired_sentence,
    rate_text,
)
from experiments.running.episodes import EpisodeOutcome  # noqa: E402
from experiments.running.files import write_text_atomically  # noqa: E402


@dataclass(frozen=True)
class RunFacts:
    """What a report says about the run that rebuilt it.

    Attributes:
        command: the command as typed (:func:`experiments.running.provenance.command_line`).
        groupings: the training groupings run (``--group``).
        jobs: worker processes; mode: "dynamic" or "kinematic".
        elapsed: wall time of the episodes of the run that computed the rows, s; ran: how
            many that run ran (the others came from earlier runs of the same code in the
            folder).
        other_versions: rows of other code kept in results.csv, left out of the report.
        record: the Rerun recording written, or None.
        computed_by: None when this run computed the rows (``elapsed`` and ``ran`` are its
            own); else the run that did, as ``run.json`` records it (``command``,
            ``date_utc``: :meth:`experiments.running.run.Run.computing_run`), this run having
            run ``ran_now`` episodes.
    """

    command: str
    groupings: tuple[str, ...]
    jobs: int
    mode: str
    elapsed: float
    ran: int
    other_versions: int = 0
    record: Path | None = None
    computed_by: dict | None = None
    ran_now: int = 0


def computed_by_text(computed_by: dict, command: str | None = None) -> str:
    """```<command>` on <date> UTC`` (``an earlier run of the same command on ...`` when it
    is ``command``): the run that computed a folder's rows."""
    date = str(computed_by.get("date_utc") or "an unknown date").replace("T", " ")
    date = date.replace("+00:00", " UTC")
    by = computed_by.get("command")
    if by and by == command:
        return f"an earlier run of the same command on {date}"
    return f"{f'`{by}`' if by else 'an earlier run'} on {date}"


def computed_text(computed_by: dict | None, ran_now: int, noun: str = "episodes",
                  command: str | None = None) -> str:  # fmt: skip
    """`` (... computed by `<command>` on <date>)`` when an earlier run computed the rows
    (this one, ``command``, ran ``ran_now``, e.g. none), else ``""``."""
    if not computed_by:
        return ""
    return (f" ({ran_now if ran_now else 'no'} {noun} run by this command; the figures are "
            f"those of the run that computed the rows, {computed_by_text(computed_by, command)})")


#: The groupings a report shows, in order: the protocol's, then ``""``, a run without
#: groupings (letters); with the words the tables and panel titles use.
REPORT_GROUPINGS = (*PROTOCOL_GROUPINGS, "")
GROUP_TITLES = {
    "start": "per start pose",
    "placement": "per placement",
    "": "",
}
GROUP_HEADINGS = {
    "start": "One model per placement and start pose (`--group start`, the paper's protocol)",
    "placement": "One model per placement over all start poses (`--group placement`)",
    "": "Results",
}


def _group_rank(group: str) -> int:
    return REPORT_GROUPINGS.index(group) if group in REPORT_GROUPINGS else len(REPORT_GROUPINGS)


def _row_group(row: dict) -> str:
    return str(row.get("group") or "")


def _groups(
    outcomes: list[EpisodeOutcome],
) -> dict[tuple[str, str, int], list[EpisodeOutcome]]:
    """The outcomes per panel: (grouping, method spec, placement), in report order."""
    groups: dict[tuple[str, str, int], list[EpisodeOutcome]] = defaultdict(list)
    for outcome in outcomes:
        row = outcome.row
        groups[_row_group(row), row["method"], int(row["placement"])].append(outcome)
    return dict(sorted(groups.items(), key=lambda kv: (_group_rank(kv[0][0]), *kv[0][1:])))


def _panel_title(group: str, method: str, placement: int, fits: dict | None = None) -> str:
    """``method`` over ``placement c, <grouping>`` (two lines: specs can be long)."""
    where = f"placement {placement}"
    starts = sorted({s for (g, c, s, m) in fits or {} if (g, c, m) == (group, placement, method)})
    if group == "start" and starts == [ALL_STARTS]:
        where += ", one model over all starts"
    elif group == "start" and starts:
        where += f", per start pose ({'start' if len(starts) == 1 else 'starts'} "
        where += f"{', '.join(starts)})"
    elif group:
        where += f", {GROUP_TITLES.get(group, group)}"
    return f"{method}\n{where}"


def _mean(values) -> float:
    values = [float(v) for v in values if v not in ("", None)]
    return float(np.mean(values)) if values else float("nan")


def _is_true(cell: object) -> bool:
    """A results.csv cell as a flag (cells are strings: ``"True"``, ``"False"``, ``""``)."""
    return str(cell) == "True"


def _success(rows: list[dict]) -> str:
    """The successes of ``rows`` with their 95% Wilson interval: ``45/47 (86-99%)``."""
    return rate_text(sum(_is_true(x["success"]) for x in rows), len(rows))


def summary_rows(
    outcomes: list[EpisodeOutcome], skill: Skill, with_group: bool = True
) -> list[dict]:
    """One row per (grouping, method, placement): success, tracking, contacts, and the
    skill's own column (``skill.report_column``)."""
    column = skill.report_column
    rows = []
    for (group, method, placement), members in _groups(outcomes).items():
        r = [o.row for o in members]
        entry = {"group": group} if with_group else {}
        entry |= {
            "method": method,
            "placement": placement,
            "models": len({x.get("start_group", ALL_STARTS) for x in r}),
            "episodes": len(r),
            "success": _success(r),
            "stopped": sum(bool(x["reason"]) and not _is_true(x.get("crashed")) for x in r),
            "tracking RMS (mm)": f"{1e3 * _mean(x['tracking_rms'] for x in r):.2f}",
            "tracking max (mm)": f"{1e3 * _mean(x['tracking_max'] for x in r):.2f}",
            "unwanted contacts": sum(int(x["unwanted_contacts"] or 0) for x in r),
            "invalid": sum(_is_true(x["completed"]) and not _is_true(x["valid"]) for x in r),
            "crashed": sum(_is_true(x.get("crashed")) for x in r),
        }
        mean = column.scale * _mean(x.get(column.field, "") for x in r)
        entry[column.label] = f"{mean:.{column.digits}f}"
        rows.append(entry)
    return rows


def success_rows(rows: list[dict]) -> list[dict]:
    """Success per method with the groupings side by side: per placement and in total.

    ``rows`` are results.csv rows (or outcome rows) of one skill, any mix of groupings."""
    groups = sorted({_row_group(r) for r in rows}, key=_group_rank)
    placements = sorted({int(r["placement"]) for r in rows})
    cells: dict[tuple[str, str, int | None], list[dict]] = defaultdict(list)
    for r in rows:
        for placement in (int(r["placement"]), None):
            cells[r["method"], _row_group(r), placement].append(r)
    table = []
    for method in sorted({r["method"] for r in rows}):
        entry = {"method": method}
        for group in groups:
            label = GROUP_TITLES.get(group, group) or "success"
            several = len(placements) > 1
            columns = [(f"{label}, placement {c}", c) for c in placements] if several else []
            for name, placement in [*columns, (f"{label}, all" if several else label, None)]:
                members = cells.get((method, group, placement), [])
                entry[name] = _success(members) if members else ""
        table.append(entry)
    return table


#: The columns that name an episode within a training grouping: every method of the grouping
#: reproduces the same test demonstrations, so two methods' rows with the same values pair up.
EPISODE_KEY = ("placement", "start_group", "test_user", "demo")


def _episode_key(row: dict) -> tuple[str, ...]:
    """The row's :data:`EPISODE_KEY` values as strings (a row without ``start_group``: all)."""
    return tuple(str(row.get(column, ALL_STARTS if column == "start_group" else ""))
                 for column in EPISODE_KEY)  # fmt: skip


@dataclass(frozen=True)
class GroupingComparisons:
    """The methods of one training grouping against its reference, the method with the most
    successes (ties: the first by name), each on the episodes both ran.

    Attributes:
        group: the training grouping (``""``: a run without groupings).
        reference: the reference method.
        comparisons: (method, :func:`~experiments.reporting.statistics.paired_comparison` of
            the method (``a``) against the reference (``b``)), by method name; a method with
            no episode in common with the reference has a comparison of ``n`` 0.
    """

    group: str
    reference: str
    comparisons: tuple[tuple[str, PairedComparison], ...]


def paired_comparisons(
    rows: list[dict], episode_key: Callable[[dict], tuple] = _episode_key
) -> list[GroupingComparisons]:
    """Per training grouping (report order), every method compared with the grouping's most
    successful one on the same episodes (rows matched by ``episode_key``, default
    :data:`EPISODE_KEY`'s values), by McNemar's exact test. ``rows`` are results.csv rows (or
    outcome rows) of one skill."""
    outcomes: dict[str, dict[str, dict[tuple[str, ...], bool]]] = defaultdict(dict)
    for row in rows:
        by_episode = outcomes[_row_group(row)].setdefault(row["method"], {})
        by_episode[episode_key(row)] = _is_true(row["success"])
    result = []
    for group in sorted(outcomes, key=_group_rank):
        methods = outcomes[group]
        reference = max(sorted(methods), key=lambda m: sum(methods[m].values()))
        comparisons = []
        for method in sorted(set(methods) - {reference}):
            shared = sorted(set(methods[method]) & set(methods[reference]))
            comparison = paired_comparison([methods[method][k] for k in shared],
                                           [methods[reference][k] for k in shared])  # fmt: skip
            comparisons.append((method, comparison))
        result.append(GroupingComparisons(group, reference, tuple(comparisons)))
    return result


def _alike_sentence(reference: str, alike: list[tuple[str, PairedComparison]]) -> str:
    """The methods of ``alike`` (method, comparison) cannot be told apart from ``reference``:
    at one ``n = 47`` when every comparison has the same n, else each with its own n."""
    sizes = {c.n for _, c in alike}
    if len(sizes) == 1:
        names, at = ", ".join(f"`{m}`" for m, _ in alike), f"n = {sizes.pop()}"
    else:
        names, at = ", ".join(f"`{m}` (n = {c.n})" for m, c in alike), "these n"
    return f"{names} cannot be told apart from `{reference}` at {at} (McNemar exact p >= {ALPHA})."


def comparisons_text(grouping: GroupingComparisons) -> str:
    """One grouping's comparisons: the table, a sentence per significant difference and one
    naming the methods that cannot be told apart from the reference."""
    reference = grouping.reference
    compared = [(m, c) for m, c in grouping.comparisons if c.n]
    unpaired = [f"`{m}`" for m, c in grouping.comparisons if not c.n]
    if not compared:
        lines = [f"`{reference}` has no other method to compare with on the same episodes."]
        if unpaired:
            lines.append(f"No episode in common with `{reference}`: {', '.join(unpaired)}.")
        return "\n\n".join(lines)
    table = markdown_table([
        {"method": f"`{m}`",
         "successes vs reference": f"{c.successes_a}/{c.n} vs {c.successes_b}/{c.n}",
         "only the method succeeds": c.only_a,
         "only the reference succeeds": c.only_b,
         "McNemar exact": p_text(c.p_value)}
        for m, c in compared
    ])  # fmt: skip
    lines = [f"Reference: `{reference}` (the most successes).", table]
    lines += [paired_sentence(f"`{m}`", f"`{reference}`", c) for m, c in compared if c.differs]
    alike = [(m, c) for m, c in compared if not c.differs]
    if alike:
        lines.append(_alike_sentence(reference, alike))
    else:
        lines.append(f"Every method compared differs from `{reference}` (p < {ALPHA}).")
    if unpaired:
        lines.append(f"No episode in common with `{reference}`: {', '.join(unpaired)}.")
    return "\n\n".join(lines)


def paired_text(rows: list[dict]) -> str:
    """The report's paired comparisons (:func:`paired_comparisons`), a part per grouping under
    its heading."""
    return "\n\n".join(
        f"### {GROUP_HEADINGS.get(g.group, g.group)}\n\n{comparisons_text(g)}"
        for g in paired_comparisons(rows)
    )


def markdown_table(rows: list[dict]) -> str:
    if not rows:
        return "(no episodes)"
    header = list(rows[0])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(r.get(h, "")) for h in header) + " |" for r in rows]
    return "\n".join(lines)


def summary_table(outcomes: list[EpisodeOutcome], skill: Skill) -> str:
    """The end-of-run table: success, tracking error, contacts and the skill's column per
    grouping, method and placement."""
    return markdown_table(summary_rows(outcomes, skill))


PANEL_COLUMNS = 4


def _wrapped_title(fig, title: str) -> list[str]:
    """The title's lines, wrapped to the figure's width."""
    return textwrap.wrap(title, max(30, int(fig.get_figwidth() * 11)))


def _figure_title(fig, title: str) -> None:
    """A wrapped title, and the axes laid out below it by ``tight_layout``."""
    fig.suptitle("\n".join(_wrapped_title(fig, title)), fontsize=9)
    fig.tight_layout()  # it leaves room for the suptitle


def _grid_title(fig, title: str, legend: bool = False) -> None:
    """A wrapped title over a :func:`_panel_grid` (panel titles of two lines), laid out by fixed
    margins: tight_layout costs about 0.15 s per panel (7 s for the 48 panels of a RAIL
    report's three grids). ``legend``: keep room under the panels for a figure legend."""
    lines = _wrapped_title(fig, title)
    height = fig.get_figheight()  # inches: the title 0.1 in from the top, then the panels'
    fig.suptitle("\n".join(lines), fontsize=9, y=1.0 - 0.1 / height, va="top")
    top = 1.0 - (0.15 + 0.18 * len(lines) + 0.45) / height  # own titles, two lines each
    below = 0.55 + (0.45 if legend else 0.0)  # inches: tick labels, the legend
    fig.subplots_adjust(left=0.06, right=0.98, bottom=below / height, top=top, hspace=0.6,
                        wspace=0.35)  # fmt: skip


def _joined(curves: list[np.ndarray]) -> np.ndarray:
    """Curves (K_i, d) as one (sum K_i + n - 1, d) array with NaN rows between them: one
    artist draws them all (a Line per curve costs matplotlib 10 ms per hundred)."""
    curves = [np.asarray(c, dtype=float) for c in curves if len(c)]
    if not curves:
        return np.zeros((0, 3))
    gap = np.full((1, curves[0].shape[1]), np.nan)
    return np.concatenate([part for c in curves for part in (c, gap)][:-1])


def _panel_grid(n_panels: int, size: tuple[float, float], projection: str | None = None):
    """A figure with ``n_panels`` axes in rows of :data:`PANEL_COLUMNS` (unused ones hidden)."""
    cols = min(PANEL_COLUMNS, n_panels)
    rows = -(-n_panels // cols)
    fig = plt.figure(figsize=(size[0] * cols, size[1] * rows))
    axes = [fig.add_subplot(rows, cols, k + 1, projection=projection) for k in range(n_panels)]
    return fig, axes


def _learned(fits: dict, group: str, method: str, placement: int) -> list:
    """The demonstrations the models of one panel learned from (all its start groups)."""
    return [
        demo
        for (g, c, _, m), fit in sorted(fits.items())
        if (g, m, c) == (group, method, placement)
        for demo in fit.train
    ]


def plot_paths(outcomes: list[EpisodeOutcome], fits: dict, path: Path) -> None:
    """One 3D panel per (grouping, method, placement): demonstrations, planned and executed
    paths."""
    groups = _groups(outcomes)
    fig, axes = _panel_grid(len(groups), (4.2, 4.0), projection="3d")
    for ax, ((group, method, placement), members) in zip(axes, groups.items(), strict=True):
        # Every 5th sample of a demonstration (1000 samples, 0.5 mm apart): the same drawing.
        demos = _joined([demo.pos[::5] for demo in _learned(fits, group, method, placement)])
        planned = _joined([outcome.path for outcome in members])
        tips = _joined([o.series["tip"] for o in members if "tip" in o.series])
        for curve, style in ((demos, dict(color="0.8", lw=0.6)),
                             (planned, dict(color="tab:blue", lw=1.0)),
                             (tips, dict(color="tab:red", lw=0.6, ls=":"))):  # fmt: skip
            if len(curve):
                ax.plot(*curve.T, **style)
        ax.set_title(_panel_title(group, method, placement, fits), fontsize=8)
        ax.set_xlabel("x (m)", fontsize=7)
        ax.set_ylabel("y (m)", fontsize=7)
        ax.set_zlabel("z (m)", fontsize=7)
        ax.tick_params(labelsize=6)
    handles = [
        plt.Line2D([], [], color="0.8", label="demonstrations (learned)"),
        plt.Line2D([], [], color="tab:blue", label="reproduction (planned)"),
        plt.Line2D([], [], color="tab:red", ls=":", label="tool tip (executed)"),
    ]
    _grid_title(fig, "Learned demonstrations, planned reproductions and the executed tool-tip "
                "path (robot base frame)", legend=True)  # fmt: skip
    fig.legend(handles=handles, loc="lower center", ncol=3)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_signals(outcomes: list[EpisodeOutcome], skill: Skill, path: Path, fits=None) -> None:
    """One panel per (grouping, method, placement): the skill's signal (``skill.signal``)
    of every episode; a series with columns (press: the travel of each cap) draws the first
    solid and the second dashed; the signal's threshold dotted."""
    signal = skill.signal
    key, label, scale = signal.series, signal.label, signal.scale
    groups = _groups(outcomes)
    fig, axes = _panel_grid(len(groups), (4.2, 3.0))
    for ax, ((group, method, placement), members) in zip(axes, groups.items(), strict=True):
        # One collection per line style, a colour per episode: one artist for the panel.
        curves: dict[str, list[np.ndarray]] = defaultdict(list)
        colours: dict[str, list[str]] = defaultdict(list)
        for k, outcome in enumerate(members):
            series = outcome.series
            if key not in series:
                continue
            values = np.asarray(series[key])
            if signal.from_start:  # e.g. the block's displacement from where it started
                values = np.linalg.norm(values - values[0], axis=1)
            columns = values.reshape(len(values), -1).T[:2]
            for column, style in zip(columns, ("-", "--"), strict=False):
                curves[style].append(np.column_stack([series["time"], scale * column]))
                colours[style].append(f"C{k % 10}")
        for style, lines in curves.items():
            ax.add_collection(LineCollection(lines, colors=colours[style], linewidths=0.8,
                                             linestyles=style))  # fmt: skip
        ax.autoscale_view()
        if signal.threshold is not None:
            ax.axhline(scale * signal.threshold, color="k", lw=0.6, ls=":")
        ax.set_title(_panel_title(group, method, placement, fits), fontsize=8)
        ax.set_xlabel("time (s)", fontsize=8)
        ax.set_ylabel(label, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    _grid_title(fig, signal.title)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_success(outcomes: list[EpisodeOutcome], path: Path) -> None:
    """Success rate per method, one bar per placement; one panel per grouping, side by
    side."""
    groups = _groups(outcomes)
    groupings = sorted({g for g, _, _ in groups}, key=_group_rank)
    methods = sorted({m for _, m, _ in groups})
    placements = sorted({c for _, _, c in groups})
    width = 0.8 / len(placements)
    panel_width = max(5.0, 0.8 * len(methods))
    fig, axes = plt.subplots(1, len(groupings), figsize=(panel_width * len(groupings), 4.2),
                             sharey=True, squeeze=False)  # fmt: skip
    for ax, grouping in zip(axes[0], groupings, strict=True):
        for k, placement in enumerate(placements):
            rates = [
                np.mean([_is_true(o.row["success"]) for o in groups[grouping, m, placement]])
                if (grouping, m, placement) in groups
                else 0.0
                for m in methods
            ]
            ax.bar(np.arange(len(methods)) + k * width, rates, width,
                   label=f"placement {placement}")  # fmt: skip
        ax.set_xticks(np.arange(len(methods)) + 0.4 - width / 2, methods, rotation=45, ha="right",
                      fontsize=7)  # fmt: skip
        ax.set_ylim(0, 1)
        ax.set_title(GROUP_TITLES.get(grouping, grouping) or "success", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0][0].set_ylabel("success rate (fraction of episodes)")
    for ax in axes[0]:
        ax.set_xlabel("method")
    _figure_title(fig, "Successful episodes per method and object placement (placement)")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_ink(outcomes: list[EpisodeOutcome], path: Path, fits=None) -> None:
    """One panel per (grouping, method, placement): the test demonstrations and the ink."""
    groups = _groups(outcomes)
    fig, axes = _panel_grid(len(groups), (4.0, 4.0))
    for ax, ((group, method, placement), members) in zip(axes, groups.items(), strict=True):
        demos = _joined([o.demonstration[:, :2] for o in members])
        ink = _joined([np.asarray(o.series["ink"])[:, :2] for o in members if "ink" in o.series])
        if len(demos):
            ax.plot(*demos.T, color="0.8", lw=0.8)
        if len(ink):
            ax.plot(*ink.T, ".", color="tab:red", ms=0.8)
        ax.set_title(_panel_title(group, method, placement, fits), fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
        ax.tick_params(labelsize=7)
    handles = [
        plt.Line2D([], [], color="0.8", label="test demonstration"),
        plt.Line2D([], [], color="tab:red", marker=".", ls="none", label="ink (pen on board)"),
    ]
    _grid_title(fig, "Ink traces on the board (seen from above)", legend=True)
    fig.legend(handles=handles, loc="lower center", ncol=2)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _changed_parameters(model: object) -> str:
    """The constructor arguments of ``model`` that differ from its class's defaults."""
    try:
        parameters = inspect.signature(type(model)).parameters
    except (TypeError, ValueError):  # a class without a Python signature
        return ""
    changed = []
    for name, param in parameters.items():
        if not hasattr(model, name):
            continue
        value = getattr(model, name)
        same = param.default is not inspect.Parameter.empty and _equal(value, param.default)
        if not same:
            changed.append(f"{name}={value!r}")
    return ", ".join(changed)


def _equal(a: object, b: object) -> bool:
    try:
        return bool(np.array_equal(a, b)) if type(a) is type(b) else False
    except Exception:  # noqa: BLE001 - anything incomparable counts as changed
        return False


def method_rows(fits: dict) -> list[dict]:
    """One row per method spec of the run: its class, the parameters given, and every
    constructor argument that differs from the class's default (the name's preset included)."""
    rows, seen = [], set()
    for (_, _, _, spec), fit in sorted(fits.items(), key=lambda kv: kv[0][3]):
        if spec in seen:
            continue
        seen.add(spec)
        model = getattr(fit.model, "estimator", fit.model)  # a tuned method: before tuning
        tuning = tuning_text(fit.model)
        tuned = f" {tuning} at every fit (chosen values: the fits table)" if tuning else ""
        rows.append({
            "method": spec,
            "class": type(model).__name__ + tuned,
            "params": json.dumps(fit.method.kwargs, sort_keys=True, default=repr),
            "constructor (non-default)": f"`{type(model).__name__}({_changed_parameters(model)})`",
        })  # fmt: skip
    return rows


def _grouping_text(skill: Skill, groupings: tuple[str, ...]) -> str:
    lines = []
    for grouping in groupings:
        if skill.pooled_starts:
            lines.append(
                f"- `--group {grouping}`: the demonstrations of this skill start 3-4 cm apart on "
                "one board (one placement), so one model is fitted over all of them (start "
                "group `all`), the same for either grouping."
            )
        elif grouping == "start":
            lines.append(
                "- `--group start` (the paper's protocol): one model per task placement "
                "(object placement) and start pose, fitted to the training users' "
                "demonstrations from that start; each test demonstration is reproduced by the "
                "model of its own placement and start pose."
            )
        else:
            lines.append(
                "- `--group placement`: one model per task placement over the "
                "demonstrations from all three start poses (a harder generalisation: one model "
                "serves starts 20 cm or more apart)."
            )
    return "\n".join(lines)


def _em_text(model: object) -> str:
    """``"100 (not converged)"``: the EM iterations of a fit and whether it met its stopping
    rule; "" for a method without an EM."""
    model = fitted_model(model)
    n_iter = getattr(model, "n_iter_", None)
    if n_iter is None:
        return ""
    return f"{n_iter}" + ("" if getattr(model, "converged_", True) else " (not converged)")


def fit_table_cells(summary: dict) -> dict[str, str]:
    """A fit's hyperparameters as report cells: w, alpha, beta, lambda, mu, gains, RMS, the
    node factors' exponent and a tuned method's chosen setting."""
    return {
        "w (X, T, L)": format_triple(summary, "w"),
        "alpha": format_triple(summary, "alpha"),
        "beta": format_triple(summary, "beta"),
        "lambda": format_number(summary["stretch"]),
        "mu": format_number(summary["bend"]),
        "gains (lambda_0, mu_0)": ", ".join(
            format_number(summary[k]) for k in ("stretch_gain", "bend_gain") if summary[k] != ""
        ),
        "held-out RMS (m)": format_number(summary["validation_rms"]),
        "node power p": format_number(summary.get("node_power", "")),
        "tuned (held-out choice)": summary.get("tuned", ""),
    }


#: The settings that tell apart rows of one results.csv beyond grouping, method and
#: placement; when they differ, the report's method labels say how.
SETTING_COLUMNS = ("seed", "mode", "orientation", "smoke", "train_users")


def label_settings(outcomes: list[EpisodeOutcome]) -> list[EpisodeOutcome]:
    """The outcomes with each row's method labelled by the settings that differ between rows
    (``mc-elmap [seed=1]``), so rows of different settings are never counted together."""
    differing = [c for c in SETTING_COLUMNS if len({o.row.get(c, "") for o in outcomes}) > 1]
    if not differing:
        return outcomes
    labelled = []
    for o in outcomes:
        settings = ", ".join(f"{c}={o.row.get(c, '')}" for c in differing)
        row = {**o.row, "method": f"{o.row['method']} [{settings}]"}
        labelled.append(dataclasses.replace(o, row=row))
    return labelled


def _invalid_text(row: dict) -> str:
    return f"invalid: {row['invalid_reason']}" if row.get("invalid_reason") else ""


def terms_text(skill: Skill) -> str:
    """The report's definitions: what each column means, with units."""
    extra = f"- `{skill.report_column.label}`: {skill.report_column.definition}."
    return f"""- **success**: the episode ran to its end (not `stopped`), it is valid, it made no
  unwanted contact, and the task succeeded:
  {skill.success_text()}.
- **valid**: the arm followed the planned path: no IK failure (every IK solve's reference tip
  within 1 mm of its target), no joint within 1° of its limit, no MuJoCo warning, tool-tip
  tracking error at most 30 mm (`envs.episode.validity`). `invalid` counts the episodes that
  ran to their end but were not valid.
- **stopped**: the episode ended early (the start pose could not be reached, the arm could not
  follow the path by more than 20 mm, or the simulation became unstable); `Failures` below
  gives each reason.
- **crashed**: the episode's worker process failed (an exception or a killed process); such an
  episode is rerun when the command is rerun.
- **unwanted contacts**: contact intervals of the arm or tool with the table, with a prop it
  should not touch, or with itself (a count over the episodes).
- `tracking RMS (mm)`, `tracking max (mm)`: the executed tool tip against its target along the
  path, RMS and maximum over the tracked steps, mean over the episodes.
{extra}
- `results.csv`: lengths in m, forces in N, times in s, angles in rad; `fit_seconds` is the
  fit of the episode's model, `episode_seconds` the wall time of the episode, `sim_time` the
  simulated time."""


def _draw_figures(out: Path, skill: Skill, outcomes: list[EpisodeOutcome], fits: dict) -> list[str]:
    """The report's figures, drawn into ``out``; their file names."""
    plot_paths(outcomes, fits, out / "paths.png")
    plot_signals(outcomes, skill, out / "signals.png", fits)
    plot_success(outcomes, out / "success.png")
    figures = ["success.png", "paths.png", "signals.png"]
    if skill.trace is not None:
        plot_ink(outcomes, out / "ink.png", fits)
        figures.append("ink.png")
    return figures


def _fit_rows(fits: dict) -> list[dict]:
    """One row per fitted model, in report order."""
    return [
        {"group": g, "method": m, "placement": c, "start pose": s,
         "demonstrations": len(v.train), "fit seconds": f"{v.seconds:.3f}",
         **fit_table_cells(fit_summary(v.model)), "EM iterations": _em_text(v.model)}
        for (g, c, s, m), v in sorted(fits.items(), key=lambda kv: (_group_rank(kv[0][0]),
                                                                    kv[0][3], *kv[0][1:3]))
    ]  # fmt: skip


def _failure_text(outcomes: list[EpisodeOutcome]) -> str:
    """A line per episode that stopped, crashed or was invalid, with the reason ("None.")."""
    failures = sorted(
        (o.row for o in outcomes if o.row["reason"] or _invalid_text(o.row)),
        key=lambda r: (_group_rank(_row_group(r)), r["method"], r["placement"], r["test_user"],
                       r["demo"]),
    )  # fmt: skip
    lines = [
        f"- {r['method']}, {GROUP_TITLES.get(_row_group(r), '') or 'model'} "
        f"(placement {r['placement']}, start group {r.get('start_group', 'all')}), user "
        f"{r['test_user']} demo {r['demo']}: "
        + "; ".join(t for t in (r["reason"], _invalid_text(r)) if t)
        for r in failures
    ]
    return "\n".join(lines) if lines else "None."


def _run_text(run: RunFacts, outcomes: list[EpisodeOutcome]) -> str:
    """How the report's rows were made: the command, counts, time and what is left out."""
    earlier = (f", {len(outcomes) - run.ran} of them from earlier runs of the same code in this "
               "folder") if run.ran < len(outcomes) else ""  # fmt: skip
    kept = (f" results.csv also keeps {run.other_versions} rows of other code versions (column "
            "`code_version`), not shown here.") if run.other_versions else ""  # fmt: skip
    missing = sum(1 for o in outcomes if not len(o.path))
    unplotted = (f" The figures leave out {missing} episodes whose plot data this folder does "
                 "not keep (`.episodes/` is not committed): rerun with `--force` to draw them."
                 ) if missing else ""  # fmt: skip
    computed = computed_text(run.computed_by, run.ran_now, command=run.command)
    return (f"Rebuilt by `{run.command}`: {len(outcomes)} episodes{earlier}; {run.ran} run in "
            f"{run.elapsed:.0f} s\nwall time{computed}, "
            f"{run.jobs} processes, {run.mode} simulation; "
            f"provenance (versions, machine,\ndate) in `run.json`.{kept}{unplotted}")  # fmt: skip


def _summaries(outcomes: list[EpisodeOutcome], skill: Skill) -> str:
    """A summary table per grouping, each under its heading."""
    by_grouping: dict[str, list[EpisodeOutcome]] = defaultdict(list)
    for outcome in outcomes:
        by_grouping[_row_group(outcome.row)].append(outcome)
    return "\n\n".join(
        f"### {GROUP_HEADINGS.get(g, g)}\n\n"
        + markdown_table(summary_rows(by_grouping[g], skill, with_group=False))
        for g in sorted(by_grouping, key=_group_rank)
    )


def write_report(
    out: Path, skill: Skill | str, outcomes: list[EpisodeOutcome], fits: dict, run: RunFacts
) -> None:
    """README.md and the figures of ``out`` for ``skill`` from ``outcomes`` (every row of the
    current code there) and ``fits`` (keyed by (grouping, placement, start group, method
    spec): :class:`experiments.protocols.rail.FitRecord`); ``run`` says how they were made."""
    skill = get_skill(skill)
    outcomes = label_settings(outcomes)
    figures = _draw_figures(out, skill, outcomes, fits)
    record = (
        f"\nRecording: `{run.record}`; open it with `rerun {run.record}`.\n" if run.record else ""
    )
    text = (
        f"""# RAIL {skill.name}

{_run_text(run, outcomes)}

Each method is fitted per training group to the demonstrations of the training users; each
episode reproduces one test demonstration from its start to its end (the paper's constraints),
tracked on the simulated UR5e in the scene built from that demonstration's object pose.
Per-episode rows are in `results.csv`; its `group` and `start_group` columns say which model
(grouping, start pose or `all`) reproduced each episode, `method` the method's spec and
`params` its parameters.

Training groups:

{_grouping_text(skill, run.groupings)}
{record}
## Terms

{terms_text(skill)}

## Success

Successful episodes per method, the groupings side by side; each count k/n is followed by its
95% Wilson interval.

{markdown_table(success_rows([o.row for o in outcomes]))}

## Paired comparisons

Within a training grouping every method reproduces the same test episodes (placement, start
group, test user, demonstration). Each method is compared with the grouping's most successful
one (the reference; of methods with as many successes, the first by name) on the episodes both
ran, by McNemar's exact test on the discordant episodes (those only one of the two succeeds
on); p < {ALPHA} counts as a difference.

{paired_text([o.row for o in outcomes])}

## Summary

{_summaries(outcomes, skill)}

## Methods

{markdown_table(method_rows(fits))}

## Fits

{markdown_table(_fit_rows(fits))}

## Failures

Episodes that stopped, crashed or were invalid, with the reason.

{_failure_text(outcomes)}

## Figures

"""
        + "\n\n".join(f"![{f}]({f})" for f in figures)
        + "\n"
    )
    write_text_atomically(out / "README.md", text)


def write_index(root: Path) -> Path:
    """``root/README.md``: the success of every method on every skill found under ``root``
    (one ``<skill>/results.csv`` per skill run), one column per skill and training grouping,
    with links to the per-skill reports."""
    skills = sorted(p.parent.name for p in root.glob("*/results.csv"))
    if not skills:
        raise FileNotFoundError(f"{root}: no <skill>/results.csv to summarise")
    success: dict[str, dict[str, str]] = defaultdict(dict)
    columns: list[str] = []
    for skill in skills:
        with open(root / skill / "results.csv", newline="") as handle:
            rows = list(csv.DictReader(handle))
        cells: dict[tuple[str, str], list[dict]] = defaultdict(list)
        for row in rows:
            cells[_row_group(row), row["method"]].append(row)
        for group in sorted({g for g, _ in cells}, key=_group_rank):
            column = f"{skill} ({GROUP_TITLES.get(group, group)})" if group else skill
            columns.append(column)
            for (g, method), group_rows in cells.items():
                if g != group:
                    continue
                ok = sum(r["success"] == "True" for r in group_rows)
                stopped = sum(bool(r["reason"]) for r in group_rows)
                invalid = sum(
                    r.get("completed") == "True" and r.get("valid") == "False" for r in group_rows
                )
                notes = [f"{n} {what}" for n, what in ((stopped, "stopped"), (invalid, "invalid"))
                         if n]  # fmt: skip
                note = f" ({', '.join(notes)})" if notes else ""
                success[method][column] = f"{rate_text(ok, len(group_rows))}{note}"
    table = markdown_table(
        [{"method": m, **{c: success[m].get(c, "") for c in columns}} for m in sorted(success)]
    )
    links = "\n".join(f"- [{s}]({s}/README.md)" for s in skills)
    path = root / "README.md"
    path.write_text(
        "# RAIL benchmark\n\nRebuilt by `python -m experiments.rail summary` from the per-skill "
        "runs below (each rebuilt by the command at the top of its README). Successful episodes "
        "per method (stopped: the episode ended early, e.g. the arm could not follow the path; "
        "invalid: it ran to its end but the arm did not follow the planned path, e.g. IK "
        "failures, so it is not a success), "
        "per skill and training grouping: per start pose (`--group start`, one model per "
        "object placement and start pose, the paper's protocol) or per placement (`--group "
        "placement`, one model over all start poses). Each count k/n is followed by its 95% "
        "Wilson interval (the success rates consistent with those n episodes).\n\n"
        f"{table}\n\n{links}\n"
    )
    return path
