"""What a skill is: the :class:`Skill` type and its parts.

A skill is one module (the built-in ones: :mod:`envs.skills.press`, ``push``, ``reach``,
``write``) that defines its scene (a :class:`envs.task.RailTask` subclass: the props it
composes, its tool, its event detectors and its score), its summary dataclass, and one
:class:`Skill` that says the rest: the demonstrations it learns from, its result columns,
the signal its plots and recordings show and the words of its report.

A skill module imports this module and :mod:`envs.task`, never the registry
(:mod:`envs.skills`), which imports the built-in skill modules and lists them: so the
imports run one way, as in ``dm_control.suite`` (its ``base`` and its ``__init__``).
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Callable
from dataclasses import dataclass, field

from envs.events import EventKind

#: The scalar types of a summary field that become a results.csv column.
_SCALAR_TYPES = (bool, int, float)


@dataclass(frozen=True)
class SignalPlot:
    """The time series a skill's report plots and how.

    Attributes:
        series: the key of the task's series (``TimeSeries.skill_series``).
        label: the axis label, unit included, e.g. ``"cap travel (mm)"``.
        scale: factor from the series' SI unit to the label's unit.
        title: the figure title.
        threshold: a value (SI) drawn as a dotted line, or None.
        from_start: plot the distance from the first sample (a position series) rather than
            the values.
    """

    series: str
    label: str
    scale: float
    title: str
    threshold: float | None = None
    from_start: bool = False


@dataclass(frozen=True)
class RecordedSignal:
    """A task series a recording shows as a scalar signal.

    Attributes:
        name: the signal's entity name, unit suffixed (``"button_travel_m"``).
        columns: for an (S, n) series, the prefix of its per-column names (``"cap"`` gives
            ``cap_0``, ``cap_1``); None for an (S,) series.
    """

    name: str
    columns: str | None = None


@dataclass(frozen=True)
class ReportColumn:
    """The skill's own column of the report's summary table.

    Attributes:
        label: the column heading, unit included.
        field: the results.csv column averaged over the episodes.
        scale: factor from the column's SI unit to the label's unit.
        digits: decimals shown.
        definition: one line of the report's Terms section.
    """

    label: str
    field: str
    scale: float
    digits: int
    definition: str


@dataclass(frozen=True)
class Skill:
    """A skill: its scene and score (``task``) and everything the jobs and reports need.

    Attributes:
        name: the skill's name, lower case (``"press"``); the ``--skill`` of the jobs.
        task: the scene class (an :class:`envs.task.RailTask` subclass); its ``tool_kind``
            is the skill's tool.
        summary: the summary dataclass the task's monitor returns (it has ``success``).
        data: the RAIL demonstrations it learns from (``"PRESSING"``...).
        placements: the object pose (7,) (position m, quaternion xyzw) of each placement of
            the scene (what the RAIL papers call a task configuration), for :func:`envs.make`.
        success_text: what the task's success means, with the scene's own thresholds (a
            function: the thresholds are read when asked).
        signal: what its report plots per episode.
        report_column: its column of the report's summary table.
        recorded: the task series a recording shows, by series key.
        extra_cells: results.csv cells derived from the summary beyond its scalar fields
            (a function of the summary giving ``{column: value}`` for every column of
            ``extra_columns``).
        extra_columns: the names of those cells, in order.
        trace: the summary field holding an ink trace (K, 3) m that the report draws, or None.
        pooled_starts: the per-start grouping fits one model over all start poses (a skill
            whose demonstrations each start at their own point).
        aliases: other names it is found by (the RAIL name, lower case, always is).
        events: the event kinds its task logs beyond every task's
            (:data:`envs.task.TASK_EVENTS`), with their magnitudes' units.
    """

    name: str
    task: type
    summary: type
    data: str
    placements: tuple[tuple[float, ...], ...]
    success_text: Callable[[], str]
    signal: SignalPlot
    report_column: ReportColumn
    recorded: dict[str, RecordedSignal] = field(default_factory=dict)
    extra_cells: Callable[[object], dict] = lambda summary: {}
    extra_columns: tuple[str, ...] = ()
    trace: str | None = None
    pooled_starts: bool = False
    aliases: tuple[str, ...] = ()
    events: tuple[EventKind, ...] = ()

    def __post_init__(self) -> None:
        if not self.name or self.name != self.name.lower():
            raise ValueError(f"a skill's name is lower case and not empty, got {self.name!r}")
        hints = typing.get_type_hints(self.summary)
        if hints.get("success") is not bool:
            raise TypeError(f"{self.summary.__name__} needs a field 'success: bool'")
        scalars = tuple(
            f.name
            for f in dataclasses.fields(self.summary)
            if hints[f.name] in _SCALAR_TYPES and f.name != "success"
        )
        object.__setattr__(self, "_scalar_fields", scalars)

    @property
    def tool(self) -> str:
        """The tool on the flange (``"presser"`` or ``"pen"``)."""
        return self.task.tool_kind

    @property
    def summary_columns(self) -> tuple[str, ...]:
        """The skill's results.csv columns: the summary's scalar fields, the extra cells and
        ``task_success``."""
        return (*self._scalar_fields, *self.extra_columns, "task_success")

    def summary_cells(self, summary) -> dict:
        """The cells of :attr:`summary_columns` for one episode's summary ({} without one)."""
        if summary is None:
            return {}
        cells = {name: getattr(summary, name) for name in self._scalar_fields}
        extra = self.extra_cells(summary)
        if set(extra) != set(self.extra_columns):
            raise ValueError(
                f"skill {self.name!r}: extra_cells gave {sorted(extra)}, its extra_columns are "
                f"{sorted(self.extra_columns)}"
            )
        return cells | extra | {"task_success": summary.success}
