"""One row of a RAIL results.csv: the typed record that owns the file's columns.

:class:`EpisodeRow` is the identity of an episode (the key columns) and what the episode
gave (lengths in m, forces in N, times in s, angles in rad); the skill's own columns come
from its :class:`envs.skill.Skill` (``summary_columns``).  The columns of a skill's
results.csv are :func:`result_columns`; both are derived from the record's fields, once.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from envs import get_skill


@dataclass(frozen=True)
class EpisodeRow:
    """One episode's row.

    Identity: ``skill``, ``placement`` (the object placement), ``group`` (training grouping,
    "" outside the RAIL job), ``start_group`` (the start pose the model was fitted to, or
    "all"), ``method`` (canonical spec), ``params`` (JSON), ``train_users`` (space
    separated), ``test_user``, ``demo``, ``start_pose``, ``mode``, ``orientation``, ``smoke``,
    ``seed``,
    ``code_version``.

    Outcome (None: not measured, an empty cell): ``success``, ``valid``,
    ``invalid_reason``, ``crashed``, ``reason`` (why it stopped early), ``completed``,
    ``tracking_rms`` / ``tracking_max`` (m), ``unwanted_contacts``, ``ik_failures``,
    ``ik_fallbacks``, ``joint_limit_hits``, ``physics_warnings``, ``start_converged``,
    ``fit_seconds`` (the model's fit), ``episode_seconds`` (wall time), ``sim_time`` (s);
    ``summary``: the skill's cells (:meth:`envs.skills.base.Skill.summary_cells`).
    """

    skill: str
    placement: int
    group: str
    start_group: str
    method: str
    params: str
    train_users: str
    test_user: int
    demo: int
    start_pose: int
    mode: str
    orientation: str
    smoke: bool
    seed: int
    code_version: str
    success: bool = False
    valid: bool = False
    invalid_reason: str = ""
    crashed: bool = False
    reason: str = ""
    completed: bool = False
    tracking_rms: float | None = None
    tracking_max: float | None = None
    unwanted_contacts: int | None = None
    ik_failures: int | None = None
    ik_fallbacks: int | None = None
    joint_limit_hits: int | None = None
    physics_warnings: int | None = None
    start_converged: bool | None = None
    fit_seconds: float | None = None
    episode_seconds: float | None = None
    sim_time: float | None = None
    summary: dict = field(default_factory=dict)

    def cells(self) -> dict:
        """The row as ``{column: value}``, every column of :func:`result_columns` of its
        skill (the skill's cells empty when ``summary`` has none).  Raises ValueError if
        ``summary`` holds a cell that is not one of the skill's columns."""
        own = get_skill(self.skill).summary_columns
        unknown = sorted(set(self.summary) - set(own))
        if unknown:
            raise ValueError(f"{self.skill} has no result columns {unknown}")
        row = {name: getattr(self, name) for name in BASE_COLUMNS}
        return row | {name: self.summary.get(name) for name in own}


#: The columns of :class:`EpisodeRow`'s own fields, in order.
BASE_COLUMNS = tuple(f.name for f in dataclasses.fields(EpisodeRow) if f.name != "summary")
#: The columns that identify an episode: a rerun skips an episode whose key is in results.csv
#: (unless that row is a crash) and replaces its row when it runs it again.
KEY_COLUMNS = (
    "skill", "group", "placement", "start_group", "start_pose", "method", "train_users",
    "test_user", "demo", "seed", "mode", "orientation", "smoke", "code_version",
)  # fmt: skip


def result_columns(skill: str) -> tuple[str, ...]:
    """The columns of ``results.csv`` for ``skill``."""
    return (*BASE_COLUMNS, *get_skill(skill).summary_columns)
