"""Scene props (composer entities): table, button panel, block, target region, whiteboard.

Every prop is built from a RAIL object pose ``obj`` = (x, y, z, qx, qy, qz, qw) in the
robot base frame (m; unit quaternion x, y, z, w).  Objects stand on the table, so only
the yaw of ``obj`` is used (the recorded tilts, 2..8 deg, differ between the two
placements while the demonstrations relative to the pose do not: marker noise);
positions below are given in the object's yaw frame ("local", origin at the pose).

Design log (measured over RAIL users 1..8, both placements)
-----------------------------------------------------------
Table
    Top at z = TABLE_TOP_Z = -0.032 m: the lowest demonstrated points are at -0.023 m
    (WRITING, on a 10 mm board whose top is at the board pose height -0.022 m) and the
    PUSHING box (10 cm tall, see below) then has its top at 0.068 m, near the pushing
    marker's height (0.075..0.078 m).  The robot stands on a 32 mm mounting plate, so
    its base frame is the data frame.
Button panel (PRESSING)
    Every pressing demonstration presses twice, at two fixed places in the pose's yaw
    frame: first at local (-0.030, -0.065) m (spread 4 mm std) down to 2 +- 3 mm above
    the marker height, then, after lifting 6..14 cm, at (0.023, -0.031) m (spread 6 mm)
    down to -4 +- 5 mm, where it ends.  The pose is a marker on a panel with two push
    buttons, so the panel has two caps, pressed in that order.  Cap radius 22 mm (covers
    the spread to 3.5 sigma, 19 mm between the caps).  See :class:`ButtonParams` for the
    slider and the press threshold.
Block (PUSHING)
    In the block pose's yaw frame the demonstrations push along local +y (mean
    direction (0.0, 0.9)) and stop at local y = -0.097 m (spread 5 mm), 36 mm below the
    marker; they come down to the push height at local y < -0.157 m.  A 10 cm box
    centred at the pose would never be touched (the tool stops 10 cm short), so the box
    is placed where the demonstrated motion engages it: its near face at local
    y = -0.097 + tool radius (10 mm) - ``engage``, i.e. a full demonstration (tool axis
    ending at -0.097) pushes it ``engage`` = 40 mm along +y, and the tool comes down at
    least 20 mm in front of it.  Box 0.10 m cube, 0.5 kg, friction 0.4.  The goal region
    is centred ``engage`` ahead of the start (radius 25 mm): "pushed as demonstrated".
Target (REACHING)
    Demonstrations end 3..27 mm from the target pose (median 13 mm), their closest
    approach is 0.4..26.5 mm; region: a sphere of radius 3 cm at the pose (a visual geom,
    no collision), so every demonstration reaches it.
Whiteboard (WRITING)
    The board pose (0.430, -0.555, -0.022) lies outside the stroke (x 0.47..0.80,
    y -0.45..0.09): it is the board's corner; the board is a 0.60 x 0.90 m whiteboard
    extending along local +x, +y from it, 10 mm thick, top surface at the pose height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dm_control import composer, mjcf

TABLE_TOP_Z = -0.032


def yaw_of(quat_xyzw: np.ndarray) -> float:
    """Yaw (rad) of a unit quaternion (x, y, z, w) about the world z axis."""
    x, y, z, w = np.asarray(quat_xyzw, dtype=float)
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def yaw_quat_wxyz(yaw: float) -> np.ndarray:
    """MuJoCo (w, x, y, z) quaternion of a rotation ``yaw`` (rad) about z, shape (4,)."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def local_to_world(obj: np.ndarray, local_xy: np.ndarray) -> np.ndarray:
    """World xy (2,) m of a point given in the object's yaw frame (2,) m."""
    yaw = yaw_of(obj[3:7])
    c, s = np.cos(yaw), np.sin(yaw)
    lx, ly = local_xy
    return np.asarray(obj[:2]) + np.array([c * lx - s * ly, s * lx + c * ly])


def check_pose(obj: np.ndarray, name: str = "object pose") -> np.ndarray:
    """Validated object pose (7,): position m + unit quaternion xyzw, finite and real.

    Accepts RAIL's per-sample (N, 7) form too (the pose does not change during a
    demonstration) and returns its first row.  ``name``: the argument, for the messages
    (ValueError).
    """
    try:
        raw = np.asarray(obj)
    except Exception as exc:  # noqa: BLE001  (ragged sequences and the like)
        raise ValueError(f"{name} must be a (7,) array (xyz + xyzw quaternion): {exc}") from None
    if raw.dtype.kind not in "iuf":
        raise ValueError(
            f"{name} must be a real (7,) array (xyz + xyzw quaternion), got dtype {raw.dtype}"
        )
    obj = np.asarray(raw, dtype=float)
    if obj.ndim == 2 and len(obj):
        obj = obj[0]
    if obj.shape != (7,):
        raise ValueError(f"{name} must have shape (7,) (xyz + xyzw quaternion), got {obj.shape}")
    if not np.isfinite(obj).all():
        raise ValueError(f"{name} must be finite, got {obj.tolist()}")
    norm = np.linalg.norm(obj[3:])
    if abs(norm - 1.0) > 1e-2:
        raise ValueError(f"{name} quaternion must be unit norm, got norm {norm:.4f}")
    return obj


class Table(composer.Arena):
    """The arena: a table (top at TABLE_TOP_Z) and the robot's mounting plate.

    Physics options: ``timestep`` (s; an episode's is ``EpisodeConfig.dt``, None keeps
    MuJoCo's default, for a model that is never stepped), implicitfast integrator (the servo
    damping and the springs are integrated implicitly), elliptic friction cones, no noslip
    iterations (the composer default of 5 costs time and nothing here slips), gravity -9.81 z.
    """

    def _build(self, name: str = "table", timestep: float | None = None) -> None:
        super()._build(name=name)
        root = self._mjcf_root
        if timestep is not None:
            root.option.timestep = timestep
        root.option.integrator = "implicitfast"
        root.option.cone = "elliptic"
        root.option.noslip_iterations = 0
        root.compiler.autolimits = True
        half = np.array([0.75, 0.9, 0.02])
        self.table = root.worldbody.add(
            "geom",
            name="table_top",
            type="box",
            size=half,
            pos=[0.45, 0.0, TABLE_TOP_Z - half[2]],
            friction=[0.4, 0.005, 0.0001],
            rgba=[0.55, 0.45, 0.35, 1],
        )
        self.mount = root.worldbody.add(
            "geom",
            name="mount_plate",
            type="cylinder",
            size=[0.09, -TABLE_TOP_Z / 2],
            pos=[0, 0, TABLE_TOP_Z / 2],
            rgba=[0.3, 0.3, 0.3, 1],
        )

    @property
    def support_geoms(self) -> list:
        """Geoms that carry things: the table top and the robot's mounting plate."""
        return [self.table, self.mount]


@dataclass(frozen=True)
class ButtonParams:
    """Push-button panel; lengths m, forces N.  See the module docstring for the data.

    Each cap sits on a vertical slider: travel q (m) from 0 (rest) to ``travel`` (a hard
    stop), spring force ``preload + stiffness q`` pushing it up, ``damping`` N s/m.  A
    press registers when q rises to ``press_threshold`` and is released when it falls
    below ``release_threshold`` (hysteresis, so a wobbling cap counts once).

    Chosen from the data (all 47 pressing demonstrations tracked in dynamic mode): the
    cap tops rest ``protrusion`` = 14 mm above the marker height.  The first press comes
    down to 2 +- 3 mm above the marker (at most 9 mm) and moves its cap 3.8..15 mm; the
    second comes down to -4 +- 5 mm and moves its cap 4.4..22.6 mm, except two that stop
    12 and 13 mm above the marker (user 2 demonstration 0, user 6 demonstration 2) and
    barely touch the cap (0.2, 0.8 mm).  The threshold of 3 mm registers all the others;
    the travel of 28 mm keeps the deepest press off the stop.  Force: 2 N preload,
    250 N/m, so 3.25 N at 5 mm (a normal push button takes 2..5 N; the demonstrations
    press with 1.9..7.5 N), 9 N at the stop; damping ratio 0.65 with the 21 g cap.  A
    tool 5 mm into a cap registers a press; a tool hovering 10 mm above it does not
    touch it.  The housing top is ``housing_clearance`` (33 mm) below the cap tops, so a
    tool on a cap at its stop stays 5 mm off the housing.
    """

    cap_offsets: tuple[tuple[float, float], ...] = ((-0.030, -0.065), (0.023, -0.031))
    cap_radius: float = 0.022
    cap_height: float = 0.035
    protrusion: float = 0.014
    housing_clearance: float = 0.033
    housing_margin: float = 0.015
    travel: float = 0.028
    stiffness: float = 250.0
    preload: float = 2.0
    damping: float = 3.0
    cap_mass: float = 0.02
    press_threshold: float = 0.003
    release_threshold: float = 0.0015

    def __post_init__(self) -> None:
        if not 0.0 < self.release_threshold <= self.press_threshold < self.travel:
            raise ValueError(
                "need 0 < release_threshold <= press_threshold < travel, got "
                f"{self.release_threshold}, {self.press_threshold}, {self.travel}"
            )
        if self.housing_clearance <= self.travel:
            raise ValueError(
                f"housing_clearance {self.housing_clearance} m must exceed the travel "
                f"{self.travel} m, or a pressed cap's tool would hit the housing"
            )


class ButtonPanel(composer.Entity):
    """A static housing with spring-loaded push-button caps (see :class:`ButtonParams`).

    Attributes:
        caps: cap geoms, in press order.
        slides: the caps' slide joints; q (m) is a cap's travel, 0 at rest.
        cap_tops: rest positions (n_caps, 3) of the cap top centres, world, m.
        housing: the housing geom.
    """

    def _build(self, obj: np.ndarray, params: ButtonParams = ButtonParams()) -> None:
        obj = check_pose(obj)
        self.params = p = params
        self.pose = obj
        offsets = np.asarray(p.cap_offsets, dtype=float).reshape(-1, 2)
        top = obj[2] + p.protrusion
        house_top = top - p.housing_clearance
        if house_top <= TABLE_TOP_Z:
            raise ValueError(
                f"button pose height {obj[2]:.3f} m leaves no room for the housing above "
                f"the table top at {TABLE_TOP_Z} m"
            )
        centre_local = 0.5 * (offsets.min(axis=0) + offsets.max(axis=0))
        half_xy = 0.5 * (offsets.max(axis=0) - offsets.min(axis=0)) + p.cap_radius
        half_xy = half_xy + p.housing_margin
        half_z = 0.5 * (house_top - TABLE_TOP_Z)
        root = self._mjcf_root = mjcf.RootElement(model="buttons")
        panel = root.worldbody.add(
            "body",
            name="panel",
            pos=[*local_to_world(obj, centre_local), TABLE_TOP_Z],
            quat=yaw_quat_wxyz(yaw_of(obj[3:])),
        )
        self.housing = panel.add(
            "geom",
            name="housing",
            type="box",
            size=[*half_xy, half_z],
            pos=[0, 0, half_z],
            rgba=[0.2, 0.2, 0.2, 1],
        )
        self.caps, self.slides, self.cap_bodies = [], [], []
        for i, offset in enumerate(offsets):
            self._add_cap(panel, i, offset - centre_local, top - TABLE_TOP_Z)
        self.cap_tops = np.array([[*local_to_world(obj, o), top] for o in offsets])

    def _add_cap(self, panel, i: int, offset: np.ndarray, top: float) -> None:
        """Cap ``i`` on its slide, ``offset`` (2,) m from the panel's centre, its top ``top``
        m above the panel's origin (the table top)."""
        p = self.params
        cap = panel.add("body", name=f"cap_{i}", pos=[*offset, top - p.cap_height / 2])
        self.slides.append(
            cap.add(
                "joint",
                name=f"slide_{i}",
                type="slide",
                axis=[0, 0, -1],
                range=[0, p.travel],
                stiffness=p.stiffness,
                springref=-p.preload / p.stiffness,
                damping=p.damping,
                armature=0.001,
                # A stiff stop: with the default limit softness the preload would
                # hold the cap 1.4 mm above its rest position (0.15 mm with this).
                solreflimit=[0.004, 1.0],
            )
        )
        self.caps.append(
            cap.add(
                "geom",
                name=f"cap_{i}",
                type="cylinder",
                size=[p.cap_radius, p.cap_height / 2],
                mass=p.cap_mass,
                rgba=[0.85, 0.1, 0.1, 1] if i == 0 else [0.1, 0.6, 0.15, 1],
                friction=[0.6, 0.005, 0.0001],
            )
        )
        self.cap_bodies.append(cap)
        # The caps sink into the housing by design.
        self._mjcf_root.contact.add("exclude", body1=panel, body2=cap)

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root


@dataclass(frozen=True)
class BlockParams:
    """Pushable box; lengths m.  See the module docstring for the data."""

    size: float = 0.10
    mass: float = 0.5
    friction: float = 0.4
    end_local_y: float = -0.097
    engage: float = 0.04
    tool_radius: float = 0.01
    goal_radius: float = 0.025


class Block(composer.Entity):
    """A box for the table; attach it with ``arena.add_free_entity`` at :attr:`start`.

    The entity's body sits at its own origin; the free joint's frame carries the pose.

    Attributes:
        start: box centre at rest (3,), world, m.
        start_quat: box orientation at rest (4,), MuJoCo wxyz.
        goal: goal centre (3,) on the table, world, m.
        push_dir: unit push direction (2,), world xy.
        geom: the box geom; body: its body.
    """

    def _build(self, obj: np.ndarray, params: BlockParams = BlockParams()) -> None:
        obj = check_pose(obj)
        self.params = p = params
        self.pose = obj
        yaw = yaw_of(obj[3:])
        self.push_dir = np.array([-np.sin(yaw), np.cos(yaw)])  # local +y in world
        near_face = p.end_local_y + p.tool_radius - p.engage
        centre_xy = local_to_world(obj, np.array([0.0, near_face + p.size / 2]))
        self.start = np.array([*centre_xy, TABLE_TOP_Z + p.size / 2])
        self.start_quat = yaw_quat_wxyz(yaw)
        self.goal = np.array([*(centre_xy + p.engage * self.push_dir), TABLE_TOP_Z])
        root = self._mjcf_root = mjcf.RootElement(model="block")
        self.body = root.worldbody.add("body", name="block")
        self.geom = self.body.add(
            "geom",
            name="box",
            type="box",
            size=[p.size / 2] * 3,
            mass=p.mass,
            friction=[p.friction, 0.005, 0.0001],
            rgba=[0.1, 0.5, 0.8, 1],
        )

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root


class TargetRegion(composer.Entity):
    """A spherical target region (a visual geom, no collision) of ``radius`` m at the pose.

    Attributes:
        centre: region centre (3,), world, m.
        radius: m.
    """

    def _build(self, obj: np.ndarray, radius: float = 0.03) -> None:
        obj = check_pose(obj)
        self.pose, self.radius = obj, radius
        self.centre = obj[:3].copy()
        self._mjcf_root = mjcf.RootElement(model="target")
        self.geom = self._mjcf_root.worldbody.add(
            "geom",
            name="target",
            type="sphere",
            pos=self.centre,
            size=[radius],
            rgba=[0, 1, 0, 0.3],
            contype=0,
            conaffinity=0,
            group=2,
        )

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root


@dataclass(frozen=True)
class BoardParams:
    """Whiteboard; lengths m.  See the module docstring."""

    size_x: float = 0.60
    size_y: float = 0.90
    thickness: float = 0.010
    friction: float = 0.2


class Whiteboard(composer.Entity):
    """A whiteboard lying on the table, its corner at the pose and its top at the pose z.

    Attributes:
        top_z: height of the writing surface, m.
        geom: the board geom.
    """

    def _build(self, obj: np.ndarray, params: BoardParams = BoardParams()) -> None:
        obj = check_pose(obj)
        self.pose, self.params = obj, params
        p = params
        if obj[2] - p.thickness < TABLE_TOP_Z - 1e-9:
            raise ValueError(
                f"board top {obj[2]:.3f} m minus its thickness {p.thickness} m lies below "
                f"the table top {TABLE_TOP_Z} m"
            )
        yaw = yaw_of(obj[3:])
        centre = local_to_world(obj, np.array([p.size_x / 2, p.size_y / 2]))
        self.top_z = float(obj[2])
        self._mjcf_root = mjcf.RootElement(model="board")
        self.geom = self._mjcf_root.worldbody.add(
            "geom",
            name="board",
            type="box",
            size=[p.size_x / 2, p.size_y / 2, p.thickness / 2],
            pos=[*centre, self.top_z - p.thickness / 2],
            quat=yaw_quat_wxyz(yaw),
            friction=[p.friction, 0.005, 0.0001],
            rgba=[0.95, 0.95, 0.95, 1],
        )

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root
