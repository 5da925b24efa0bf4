"""The skills and their registry.

The built-in skills are one module each: :mod:`envs.skills.press`, :mod:`~envs.skills.push`,
:mod:`~envs.skills.reach`, :mod:`~envs.skills.write`; each defines its scene, its summary and
one :class:`envs.skills.base.Skill`.  As in ``dm_control.suite``, this package imports them
and writes out their table (:data:`BUILT_IN`); the skill modules import the :class:`Skill`
type (:mod:`envs.skills.base`) and the base task (:mod:`envs.task`), never this registry, so
the imports run one way.

Lookup (:func:`get_skill`): a registered name or alias (``"press"``, ``"PRESSING"``), or
``"package.module:NAME"``, which imports the module (registering what it defines) and takes
its ``Skill`` ``NAME``: a skill outside this package, e.g. one a test or a user defines (it
calls :func:`register` itself, or is registered when looked up this way).

Events: :func:`describe_event` is an event's text with its unit, from the kinds every task
logs (:data:`envs.task.TASK_EVENTS`) and those of the registered skills (``Skill.events``).
"""

from __future__ import annotations

import importlib

import numpy as np

from envs.config import EpisodeConfig
from envs.events import Event, EventKind, describe
from envs.skills import press, push, reach, write
from envs.skills.base import Skill
from envs.skills.press import PRESS
from envs.skills.push import PUSH
from envs.skills.reach import REACH
from envs.skills.write import WRITE
from envs.task import TASK_EVENTS, RailTask

__all__ = ["BUILT_IN", "PRESS", "PUSH", "REACH", "WRITE", "UnknownSkillError", "canonical_skill",
           "describe_event", "event_kinds", "get_skill", "make_task", "register",
           "skill_names"]  # fmt: skip

#: The built-in skills, in the order :func:`skill_names` lists them.
BUILT_IN: tuple[Skill, ...] = (press.PRESS, push.PUSH, reach.REACH, write.WRITE)


class UnknownSkillError(ValueError):
    """A skill name that is not registered, or a ``module:NAME`` that names no skill."""


_REGISTRY: dict[str, Skill] = {}
_ALIASES: dict[str, str] = {}
#: Every event kind by name: every task's, then the registered skills'.
_EVENT_KINDS: dict[str, EventKind] = {kind.kind: kind for kind in TASK_EVENTS}


def register(skill: Skill) -> Skill:
    """Add ``skill`` to the registry (by its name, its RAIL name and its aliases); returns it.

    Registering the same object twice is harmless; another skill under a taken name, or an
    event kind declared otherwise before, is a ValueError."""
    existing = _REGISTRY.get(skill.name)
    if existing is not None and existing is not skill:
        raise ValueError(f"a skill named {skill.name!r} is already registered")
    for kind in skill.events:
        declared = _EVENT_KINDS.get(kind.kind, kind)
        if declared != kind:
            raise ValueError(f"skill {skill.name!r}: event {kind} is already {declared}")
    _EVENT_KINDS.update((kind.kind, kind) for kind in skill.events)
    _REGISTRY[skill.name] = skill
    for alias in (skill.data.lower(), *skill.aliases):
        _ALIASES.setdefault(alias.lower(), skill.name)
    return skill


for _skill in BUILT_IN:
    register(_skill)


def skill_names() -> tuple[str, ...]:
    """The registered skills' names, in registration order (the built-in ones first)."""
    return tuple(_REGISTRY)


def get_skill(name: str | Skill) -> Skill:
    """The :class:`Skill` of a registered name or alias (case-insensitive), or of
    ``"package.module:NAME"`` (imported).  Raises :class:`UnknownSkillError`."""
    if isinstance(name, Skill):
        return name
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


def make_task(
    skill: str | Skill,
    obj: np.ndarray,
    config: EpisodeConfig | None = None,
    control: str = "pose",
) -> RailTask:
    """The scene of ``skill`` (a registered name, see :func:`get_skill`, or a
    :class:`Skill`) built from the object pose ``obj`` (7,), with the skill's default props."""
    return get_skill(skill).task(obj, config=config, control=control)


def event_kinds() -> dict[str, EventKind]:
    """Every event kind an episode logs, by name: every task's and the registered skills'."""
    return dict(_EVENT_KINDS)


def describe_event(event: Event) -> str:
    """``"<bodies>: <what> <value> <unit>"``, e.g. ``"ur5e/presser/presser / buttons/cap_0:
    peak force 50.51 N"`` (lengths in mm, forces in N, angles in rad); a kind without a
    magnitude (``unstable``), or of no registered skill, gives its bodies
    (:func:`envs.events.describe` over :func:`event_kinds`)."""
    return describe(event, _EVENT_KINDS)
