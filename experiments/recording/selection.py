"""Which episodes of a run are captured (``--record``, ``--video``) and where their videos go.

``--record-episodes SELECTION`` (grammar in :data:`SELECTION_HELP`, parsed by
:func:`parse_selection`) chooses the episodes a run records into its ``--record`` file and
renders into its ``--video`` folder; without it every episode run is. :func:`select` marks the
chosen episode specs (``EpisodeSpec.record``, ``EpisodeSpec.video``) after planning, so the
worker that runs an episode knows what to capture. Video file names: :func:`video_name`.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import logging
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from experiments.errors import UsageError

log = logging.getLogger(__name__)

SELECTION_HELP = (
    "episodes to record and render (default: every episode run): comma-separated items, an "
    "episode is captured if any matches: U:D (test user U's demonstration D; either may be "
    "*, e.g. 1:0, 2:*, *:3); N or N-M (the N-th to M-th episode the run plans, from 0, in "
    "plan order: grouping, placement, start pose, method, demonstration); or a glob over the "
    "episode's entity path, with at least one / or * (fnmatch: * crosses /), e.g. "
    "'*/mc-elmap/*' or 'press/start/placement_1/*'"
)

_USER_DEMO = re.compile(r"(\d+|\*):(\d+|\*)")
_RANGE = re.compile(r"(\d+)(?:-(\d+))?")
_PATH_CHARS = re.compile(r"[A-Za-z0-9_.\-/*?\[\]!]+")


class SelectionError(ValueError):
    """A ``--record-episodes`` value that does not parse; the message says which item."""


@dataclass(frozen=True)
class EpisodeSelection:
    """Parsed ``--record-episodes``: (user, demo) pairs (None: any), index ranges (inclusive)
    and entity-path globs."""

    user_demos: tuple[tuple[int | None, int | None], ...] = ()
    ranges: tuple[tuple[int, int], ...] = ()
    globs: tuple[str, ...] = ()
    text: str = ""

    def matches(self, index: int, test_user: int, demo: int, entity_path: str) -> bool:
        """Whether the episode planned ``index``-th, of ``test_user``'s demonstration ``demo``
        at ``entity_path``, is selected."""
        return (
            any(
                (user is None or user == test_user) and (number is None or number == demo)
                for user, number in self.user_demos
            )
            or any(low <= index <= high for low, high in self.ranges)
            or any(fnmatch.fnmatchcase(entity_path, glob) for glob in self.globs)
        )


def parse_episode_selection(text: str) -> EpisodeSelection:
    """``--record-episodes`` text -> :class:`EpisodeSelection`; SelectionError if it does not
    parse (see :data:`SELECTION_HELP`)."""
    items = [item.strip() for item in text.split(",")]
    if not any(items):
        raise SelectionError("empty")
    user_demos, ranges, globs = [], [], []
    for item in items:
        if not item:
            raise SelectionError(f"empty item in {text!r}")
        if match := _USER_DEMO.fullmatch(item):
            user, demo = (None if part == "*" else int(part) for part in match.groups())
            user_demos.append((user, demo))
        elif match := _RANGE.fullmatch(item):
            low = int(match[1])
            high = int(match[2]) if match[2] is not None else low
            if high < low:
                raise SelectionError(f"{item!r}: the range ends before it starts")
            ranges.append((low, high))
        elif ("/" in item or "*" in item) and _PATH_CHARS.fullmatch(item):
            globs.append(item)
        else:
            raise SelectionError(
                f"{item!r} is not U:D (e.g. 1:0, 2:*), N or N-M (episode indices), nor a glob "
                "over entity paths with / or * (e.g. '*/mc-elmap/*')"
            )
    return EpisodeSelection(tuple(user_demos), tuple(ranges), tuple(globs), text)


def parse_selection(text: str | None, flag: str = "--record-episodes") -> EpisodeSelection | None:
    """:func:`parse_episode_selection` for the command line: None stays None; a bad value is
    one line naming ``flag`` on stderr and exit status 2."""
    if text is None:
        return None
    try:
        return parse_episode_selection(text)
    except SelectionError as exc:
        raise UsageError(f"{flag}: {exc}") from None


def select(options, specs: Sequence) -> list:
    """``specs`` with ``record`` and ``video`` set for the episodes ``options`` captures:
    ``options.record`` and ``options.video`` (a folder, or None) for the episodes
    ``options.record_episodes`` selects (every one without it)."""
    record = getattr(options, "record", None) is not None
    video: Path | None = getattr(options, "video", None)
    selection: EpisodeSelection | None = getattr(options, "record_episodes", None)
    chosen = [
        selection is None or selection.matches(i, s.test_user, s.demo, s.entity_path)
        for i, s in enumerate(specs)
    ]
    if selection is not None and (record or video is not None):
        count = sum(chosen)
        log.log(
            logging.WARNING if count == 0 else logging.INFO,
            "--record-episodes %s selects %d of the %d episodes planned",
            selection.text,
            count,
            len(specs),
        )
    return [
        dataclasses.replace(
            spec,
            record=record and keep,
            video=str(video) if video is not None and keep else "",
        )
        for spec, keep in zip(specs, chosen, strict=True)
    ]


def video_name(entity_path: str) -> str:
    """The MP4 file name of the episode at ``entity_path``: its parts joined by ``__``, any
    character but letters, digits, ``_``, ``-`` and ``.`` made ``_``, e.g.
    ``press__start__placement_0__mc-elmap__user_1__demo_0.mp4``."""
    parts = [re.sub(r"[^A-Za-z0-9_.\-]", "_", part) for part in entity_path.strip("/").split("/")]
    return "__".join(part.strip(".") or "_" for part in parts) + ".mp4"
