"""What a skill is, and the registry of skills.

A skill is one module (the built-in ones: :mod:`envs.skills.press`, ``push``, ``reach``,
``write``) that defines its scene (a :class:`envs.tasks.RailTask` subclass: the props it
composes, its tool, its event detectors and its score), its summary dataclass, and one
:class:`Skill` that says the rest: the demonstrations it learns from, its result columns,
the signal its plots and recordings show and the words of its report.  The module calls
:func:`register` with it; adding a skill is adding such a module.

Lookup (:func:`get_skill`): a registered name or alias (``"press"``, ``"PRESSING"``), or
``"package.module:NAME"``, which imports the module (registering what it defines) and takes
its ``Skill`` ``NAME``: a skill outside this package, e.g. one a test or a user defines.
"""

from __future__ import annotations

import dataclasses
import importlib
import typing
from collections.abc import Callable
from dataclasses import dataclass, field

#: The scalar types of a summary field that become a results.csv column.
_SCALAR_TYPES = (bool, int, float)


class UnknownSkillError(ValueError):
    """A skill name that is not registered, or a ``module:NAME`` that names no skill."""


@dataclass(frozen=True)
class SignalPlot:
    """The time series a skill's report plots and how.

    Attributes:
        series: the key of the task's series (``TimeSeries.task``).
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
        task: the scene class (an :class:`envs.tasks.RailTask` subclass); its ``tool_kind``
            is the skill's tool.
        summary: the summary dataclass the task's monitor returns (it has ``success``).
        data: the RAIL demonstrations it learns from (``"PRESSING"``...).
        placements: the object pose (7,) (position m, quaternion xyzw) of each placement
            (RAIL configuration) of the scene, for :func:`envs.make`.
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


_REGISTRY: dict[str, Skill] = {}
_ALIASES: dict[str, str] = {}


def register(skill: Skill) -> Skill:
    """Add ``skill`` to the registry (by its name, its RAIL name and its aliases); returns it.

    Registering the same object twice is harmless; another skill under a taken name is a
    ValueError."""
    existing = _REGISTRY.get(skill.name)
    if existing is not None and existing is not skill:
        raise ValueError(f"a skill named {skill.name!r} is already registered")
    _REGISTRY[skill.name] = skill
    for alias in (skill.data.lower(), *skill.aliases):
        _ALIASES.setdefault(alias.lower(), skill.name)
    return skill


def _load_builtin() -> None:
    importlib.import_module("envs.skills")


def skill_names() -> tuple[str, ...]:
    """The registered skills' names, in registration order (the built-in ones first)."""
    _load_builtin()
    return tuple(_REGISTRY)


def get_skill(name: str | Skill) -> Skill:
    """The :class:`Skill` of a registered name or alias (case-insensitive), or of
    ``"package.module:NAME"`` (imported).  Raises :class:`UnknownSkillError`."""
    if isinstance(name, Skill):
        return name
    _load_builtin()
    if ":" in str(name):
        return _plugin(str(name))
    key = str(name).lower()
    key = _ALIASES.get(key, key)
    if key not in _REGISTRY:
        raise UnknownSkillError(
            f"unknown skill {name!r}; the skills are {', '.join(_REGISTRY)} (or "
            "package.module:NAME for a skill defined elsewhere)"
        )
    return _REGISTRY[key]


def _plugin(spec: str) -> Skill:
    module_name, _, attribute = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise UnknownSkillError(f"skill {spec!r}: cannot import {module_name!r} ({exc})") from None
    skill = getattr(module, attribute, None)
    if not isinstance(skill, Skill):
        raise UnknownSkillError(
            f"skill {spec!r}: {module_name} has no envs.skill.Skill named {attribute!r}"
        )
    return register(skill)


def canonical_skill(skill: str) -> str:
    """A skill's registered name from any name it is found by (RAIL names accepted)."""
    return get_skill(skill).name
