"""Event log, event kinds and per-step detectors.

* :class:`Event`: (time s, kind, bodies, magnitude); the magnitude's unit depends on the
  kind (see :class:`EventLog`).
* :class:`EventKind`: what an event kind's magnitude is and its SI unit, declared by the
  module that logs the kind (the contact events here, :data:`CONTACT_EVENTS`; the
  controller's in :mod:`envs.control`; ``unstable`` in :mod:`envs.task`; a skill's own in its
  :class:`envs.skills.base.Skill`); :func:`describe` is an event's text with its unit
  (``envs.describe_event`` knows every kind of the registered skills).
* :class:`ContactMonitor` classifies MuJoCo contacts by the roles of their geoms
  (``ROLE_*``: arm, tool, working geom of the tool, target, prop, support) into

  - ``task``: the tool's working geom (presser rod, pen nib) with a task target (button
    cap, block, board): wanted;
  - ``table``: the arm or the tool with the table or the robot's mounting plate;
  - ``prop``: the arm with any prop, the rest of the tool with any prop, or the working
    geom with a prop that is not a target (the button housing);
  - ``self``: the arm with itself or with the tool;
  - ignored: props and targets with the table or each other (the block resting on the
    table), the tool with itself.

  The last three are the unwanted contacts.  It logs ``contact_start:<class>`` when a
  body pair starts touching (magnitude: normal force, N) and ``contact_end:<class>``
  when it stops (magnitude: peak normal force of the interval, N).  Intervals are
  debounced: one ends only after the pair has been apart for more than ``gap`` s
  (20 ms), so a tool that chatters against a block it pushes makes one interval, not
  hundreds.  Normal forces are read for non-ignored contacts only: in an elliptic-cone
  scene (every scene of :mod:`envs`) the contact's first constraint row of
  ``efc_force``, which is what ``mj_contactForce`` copies out; otherwise from
  ``mj_contactForce``.  The classification of a step's contacts is a function of their
  geom pairs alone and is kept per sequence of pairs (an episode repeats a few of them for
  thousands of steps), so a step costs a few dictionary look-ups.
* :class:`HysteresisDetector`: onset when a signal rises to ``on``, release when it
  falls below ``off`` (button presses).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

# Geom roles.
ROLE_OTHER, ROLE_ARM, ROLE_TOOL, ROLE_WORKING, ROLE_TARGET, ROLE_PROP, ROLE_SUPPORT = range(7)

# Contact classes.
CONTACT_IGNORED, CONTACT_TASK, CONTACT_TABLE, CONTACT_PROP, CONTACT_SELF = range(5)
CONTACT_CLASS_NAMES = ("ignored", "task", "table", "prop", "self")
UNWANTED_CLASSES = (CONTACT_TABLE, CONTACT_PROP, CONTACT_SELF)

_CLASS_OF_ROLES = np.full((7, 7), CONTACT_IGNORED, dtype=np.int8)
for _a, _b, _c in (
    (ROLE_WORKING, ROLE_TARGET, CONTACT_TASK),
    (ROLE_ARM, ROLE_SUPPORT, CONTACT_TABLE),
    (ROLE_TOOL, ROLE_SUPPORT, CONTACT_TABLE),
    (ROLE_WORKING, ROLE_SUPPORT, CONTACT_TABLE),
    (ROLE_ARM, ROLE_TARGET, CONTACT_PROP),
    (ROLE_ARM, ROLE_PROP, CONTACT_PROP),
    (ROLE_TOOL, ROLE_TARGET, CONTACT_PROP),
    (ROLE_TOOL, ROLE_PROP, CONTACT_PROP),
    (ROLE_WORKING, ROLE_PROP, CONTACT_PROP),
    (ROLE_ARM, ROLE_ARM, CONTACT_SELF),
    (ROLE_ARM, ROLE_TOOL, CONTACT_SELF),
    (ROLE_ARM, ROLE_WORKING, CONTACT_SELF),
):
    _CLASS_OF_ROLES[_a, _b] = _CLASS_OF_ROLES[_b, _a] = _c


@dataclass(frozen=True)
class Event:
    """One event: ``time`` s from the start of tracking, ``kind``, the ``bodies``
    involved (MuJoCo body names), and a ``magnitude`` whose unit depends on the kind."""

    time: float
    kind: str
    bodies: tuple[str, ...] = ()
    magnitude: float = 0.0


#: SI unit of an event's magnitude -> (the unit its text shows, the factor to it).
DISPLAY_UNITS = {"m": ("mm", 1e3), "N": ("N", 1.0), "rad": ("rad", 1.0)}


@dataclass(frozen=True)
class EventKind:
    """An event kind (an event's ``kind``, or its part before ``:``) and its magnitude.

    Attributes:
        kind: e.g. ``"press_onset"``; ``"contact_start"`` for ``contact_start:<class>``.
        magnitude: what the event's magnitude is (``"travel"``); "" for a kind without one.
        unit: the magnitude's SI unit, one of :data:`DISPLAY_UNITS` ("" without one).
    """

    kind: str
    magnitude: str = ""
    unit: str = ""

    def __post_init__(self) -> None:
        if not self.kind or ":" in self.kind:
            raise ValueError(f"an event kind is a name without ':', got {self.kind!r}")
        unit_ok = self.unit in DISPLAY_UNITS if self.magnitude else not self.unit
        if not unit_ok:
            raise ValueError(
                f"event kind {self.kind!r}: a magnitude needs a unit of {sorted(DISPLAY_UNITS)}, "
                f"got magnitude {self.magnitude!r}, unit {self.unit!r}"
            )


def describe(event: Event, kinds: dict[str, EventKind]) -> str:
    """``"<bodies>: <what> <value> <unit>"`` (``kinds``: name -> :class:`EventKind`), e.g.
    ``"ur5e/presser/rod / buttons/cap_0: peak force 50.51 N"``; lengths are shown in mm.  An
    event whose kind has no magnitude (``unstable``) or is not in ``kinds`` gives its bodies."""
    bodies = " / ".join(event.bodies)
    found = kinds.get(event.kind.split(":")[0])
    if found is None or not found.unit:
        return bodies
    unit, scale = DISPLAY_UNITS[found.unit]
    value = f"{found.magnitude} {event.magnitude * scale:.4g} {unit}"
    return f"{bodies}: {value}" if bodies else value


#: The contact events of :class:`ContactMonitor`: ``contact_start:<class>`` (normal force),
#: ``contact_end:<class>`` (peak normal force of the interval).
CONTACT_START = EventKind("contact_start", "force", "N")
CONTACT_END = EventKind("contact_end", "peak force", "N")
CONTACT_EVENTS = (CONTACT_START, CONTACT_END)


@dataclass
class EventLog:
    """Ordered events of one episode.

    Kinds and magnitudes (each an :class:`EventKind` of the module that logs it):
    ``contact_start:<class>`` / ``contact_end:<class>`` (N, see :class:`ContactMonitor`);
    ``press_onset`` / ``press_release`` (cap travel, m; :mod:`envs.skills.press`);
    ``target_enter`` / ``target_exit`` (tip distance to the target centre, m;
    :mod:`envs.skills.reach`); ``pen_down`` / ``pen_up`` (nib normal force, N;
    :mod:`envs.skills.write`); ``joint_limit`` (joint angle, rad) and ``ik_cannot_follow``
    (reference tip error, m; :mod:`envs.control`); ``unstable`` (0; :mod:`envs.task`).
    """

    events: list[Event] = field(default_factory=list)

    def add(
        self, time: float, kind: str, bodies: tuple[str, ...] = (), magnitude: float = 0.0
    ) -> None:
        self.events.append(Event(float(time), kind, tuple(bodies), float(magnitude)))

    def of_kind(self, prefix: str) -> list[Event]:
        """Events whose kind starts with ``prefix``."""
        return [e for e in self.events if e.kind.startswith(prefix)]

    def __len__(self) -> int:
        return len(self.events)


class HysteresisDetector:
    """Rising/falling threshold detector with hysteresis on a scalar signal."""

    def __init__(self, on: float, off: float) -> None:
        if off > on:
            raise ValueError(f"release threshold {off} must not exceed onset threshold {on}")
        self.on, self.off = on, off
        self.active = False

    def update(self, value: float) -> int:
        """+1 at onset, -1 at release, 0 otherwise."""
        if not self.active and value >= self.on:
            self.active = True
            return 1
        if self.active and value < self.off:
            self.active = False
            return -1
        return 0


@dataclass(frozen=True)
class TaskContact:
    """A tool-target contact of one step: the target geom id, the contact point (3,) m
    (midway between the surfaces), and its normal force, N."""

    target_geom: int
    position: np.ndarray
    force: float


#: Contact classifications kept per ContactMonitor: far more than the distinct sequences of
#: geom pairs an episode shows (1 to 13 in RAIL episodes), few enough that a run of new ones
#: cannot grow it without bound.
_MAX_PLANS = 4096


class ContactMonitor:
    """Per-step contact classification and contact events (see the module docstring).

    Args:
        model, data: the physics.
        geom_roles: (ngeom,) int array, the role (``ROLE_*``) of every geom.
        log: event log to append to.
        gap: debounce gap of contact intervals, s.

    After each :meth:`step`: :attr:`task_force_by_body` (target body id -> total normal
    force, N), :attr:`task_force_by_geom` (target geom id -> total normal force, N; a
    target geom touched at zero force is a key), :attr:`task_force` (total tool-target
    normal force, N), and, read before the next physics step (they read this step's
    contacts), :attr:`task_contacts` and :meth:`task_position`.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        geom_roles: np.ndarray,
        log: EventLog,
        gap: float = 0.02,
    ) -> None:
        self.model, self.data, self.log, self.gap = model, data, log, gap
        self.roles = np.asarray(geom_roles, dtype=np.int8)
        if self.roles.shape != (model.ngeom,):
            raise ValueError(f"geom_roles must have shape ({model.ngeom},), got {self.roles.shape}")
        self._body_names = [model.body(i).name for i in range(model.nbody)]
        # Python lists: a step indexes them with Python ints, cheaper than numpy scalars.
        self._class_of_geoms = _CLASS_OF_ROLES[self.roles[:, None], self.roles[None, :]].tolist()
        self._role = self.roles.tolist()
        self._geom_body = model.geom_bodyid.tolist()
        self._elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        #: geom pairs (ncon, 2) int32 as bytes -> the classified contacts (see _plan).
        self._plans: dict[bytes, tuple[tuple[int, tuple[int, int, int], int, int], ...]] = {}
        #: Open intervals: key -> [peak normal force N, last time s the pair touched].
        self._open: dict[tuple[int, int, int], list[float]] = {}
        self._force = np.zeros(6)
        #: Contact intervals per class (index: ``CONTACT_*``).
        self.counts = np.zeros(len(CONTACT_CLASS_NAMES), dtype=int)
        self._class_peak = [0.0] * len(CONTACT_CLASS_NAMES)
        self._task: list[tuple[int, int, float]] = []  # (contact index, target geom, force)
        self.task_force_by_body: dict[int, float] = {}
        self.task_force_by_geom: dict[int, float] = {}
        self.task_force = 0.0

    def step(self, time: float) -> None:
        """Classify this step's contacts and update the contact events."""
        data = self.data
        rows = ()
        if data.ncon:
            contact = data.contact
            geoms = contact.geom
            rows = self._plans.get(geoms.tobytes())
            if rows is None:
                rows = self._plan(geoms)
        if not rows:  # most steps: nothing touches but what is ignored
            if self._task:
                self._task, self.task_force_by_body, self.task_force_by_geom = [], {}, {}
                self.task_force = 0.0
            if self._open:
                self._end_apart(time, {})
            return
        touching: dict[tuple[int, int, int], float] = {}
        by_body: dict[int, float] = {}
        by_geom: dict[int, float] = {}
        task: list[tuple[int, int, float]] = []
        task_force = 0.0
        address = contact.efc_address.tolist()
        efc_force, elliptic = data.efc_force, self._elliptic
        for i, key, target, body in rows:
            if elliptic:
                # What mj_contactForce returns as the normal force of an elliptic contact:
                # its first row of efc_force, 0 if it has no rows.
                a = address[i]
                force = efc_force.item(a) if a >= 0 else 0.0
            else:
                mujoco.mj_contactForce(self.model, data, i, self._force)
                force = float(self._force[0])
            touching[key] = touching.get(key, 0.0) + force
            if target >= 0:
                by_body[body] = by_body.get(body, 0.0) + force
                by_geom[target] = by_geom.get(target, 0.0) + force
                task_force += force
                task.append((i, target, force))
        self._task, self.task_force_by_body, self.task_force_by_geom = task, by_body, by_geom
        self.task_force = task_force
        self._touch(time, touching)

    def _touch(self, time: float, touching: dict[tuple[int, int, int], float]) -> None:
        """Open or extend the interval of every pair in ``touching`` (interval key -> the
        pair's normal force this step, N), then end those apart for longer than the gap."""
        open_, class_peak = self._open, self._class_peak
        for key, force in touching.items():
            interval = open_.get(key)
            if interval is None:
                cls, b1, b2 = key
                self.counts[cls] += 1
                self.log.add(
                    time,
                    f"{CONTACT_START.kind}:{CONTACT_CLASS_NAMES[cls]}",
                    (self._body_names[b1], self._body_names[b2]),
                    force,
                )
                open_[key] = [force, time]
            else:
                if force > interval[0]:
                    interval[0] = force
                interval[1] = time
            if force > class_peak[key[0]]:
                class_peak[key[0]] = force
        if len(open_) > len(touching):
            self._end_apart(time, touching)

    def _end_apart(self, time: float, touching: dict) -> None:
        """End the open intervals whose pair is not in ``touching`` and has been apart for
        more than the gap."""
        for key in [k for k in self._open if k not in touching]:
            if time - self._open[key][1] > self.gap:
                self._end(key)

    def _plan(self, geoms: np.ndarray) -> tuple[tuple[int, tuple[int, int, int], int, int], ...]:
        """The non-ignored contacts of geom pairs (ncon, 2), in contact order: (contact
        index, interval key (class, lower body id, higher body id), target geom id and its
        body id for a task contact, else -1 and -1)."""
        rows = []
        for i, (g1, g2) in enumerate(geoms.tolist()):
            cls = self._class_of_geoms[g1][g2]
            if cls == CONTACT_IGNORED:
                continue
            b1, b2 = self._geom_body[g1], self._geom_body[g2]
            target = body = -1
            if cls == CONTACT_TASK:
                target = g1 if self._role[g1] == ROLE_TARGET else g2
                body = self._geom_body[target]
            rows.append((i, (cls, min(b1, b2), max(b1, b2)), target, body))
        if len(self._plans) >= _MAX_PLANS:
            self._plans.clear()
        self._plans[geoms.tobytes()] = plan = tuple(rows)
        return plan

    @property
    def task_contacts(self) -> list[TaskContact]:
        """This step's tool-target contacts, in contact order (built when asked)."""
        position = self.data.contact.pos
        return [TaskContact(target, position[i].copy(), force) for i, target, force in self._task]

    def task_position(self, target_geom: int) -> np.ndarray | None:
        """This step's first contact point (3,) m on ``target_geom`` (None if untouched)."""
        for i, target, _ in self._task:
            if target == target_geom:
                return self.data.contact.pos[i].copy()
        return None

    def _end(self, key: tuple[int, int, int]) -> None:
        cls, b1, b2 = key
        peak, last_seen = self._open.pop(key)
        self.log.add(
            last_seen,
            f"{CONTACT_END.kind}:{CONTACT_CLASS_NAMES[cls]}",
            (self._body_names[b1], self._body_names[b2]),
            peak,
        )

    def close(self) -> None:
        """End all open contact intervals (at the end of the episode)."""
        for key in list(self._open):
            self._end(key)

    @property
    def peak_force(self) -> np.ndarray:
        """Peak normal force per class (index: ``CONTACT_*``) so far, N."""
        return np.array(self._class_peak)

    @property
    def unwanted_count(self) -> int:
        """Number of unwanted contact intervals (table, prop, self)."""
        return int(sum(self.counts[c] for c in UNWANTED_CLASSES))
