"""What a skill is and the registry of skills, in one import.

The path a skill defined outside this package takes them from (``from envs.skill import
Skill, register``; see ``tests/hover_skill.py``) and the jobs look skills up by
(``get_skill``, ``skill_names``, ``UnknownSkillError``).  The :class:`Skill` type and its parts
are defined in :mod:`envs.skills.base`, the registry in :mod:`envs.skills`; this module only
re-exports them.  Nothing in :mod:`envs` imports it: a built-in skill module imports
:mod:`envs.skills.base`, so the registry, which imports the skill modules, is never imported
back.
"""

from envs.skills import UnknownSkillError, canonical_skill, get_skill, register, skill_names
from envs.skills.base import RecordedSignal, ReportColumn, SignalPlot, Skill

__all__ = ["RecordedSignal", "ReportColumn", "SignalPlot", "Skill", "UnknownSkillError",
           "canonical_skill", "get_skill", "register", "skill_names"]  # fmt: skip
