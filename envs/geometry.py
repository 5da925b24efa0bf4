"""Static description of a compiled scene's geoms, for recorders that draw the scene.

A geom's world pose at a step is its body's world pose (``TimeSeries.body_pos`` /
``body_quat`` of :mod:`envs.episode`) composed with the geom's fixed pose in its body
(:attr:`GeomDescription.pos`, :attr:`GeomDescription.quat`).  Quaternions are
(x, y, z, w), as everywhere in the public API.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

#: Indices that take a MuJoCo quaternion (w, x, y, z) to (x, y, z, w).
XYZW = np.array([1, 2, 3, 0])

#: MuJoCo geom type -> name.
GEOM_TYPE_NAMES = {
    int(mujoco.mjtGeom.mjGEOM_PLANE): "plane",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}
#: The geom types a recording draws: the primitive shapes (every type above but "mesh").
GEOM_KINDS = ("box", "capsule", "cylinder", "sphere", "ellipsoid", "plane")


@dataclass(frozen=True)
class GeomDescription:
    """One geom of a scene.

    Attributes:
        name: geom name (e.g. ``"ur5e/forearm_geom"``).
        body: name of the body that carries it; body_id: its MuJoCo id (the index into
            the per-step body poses).
        type: "plane", "sphere", "capsule", "ellipsoid", "cylinder", "box" or "mesh".
        size: MuJoCo size (3,), m: sphere (r, -, -), capsule and cylinder (r, half
            length along the local z axis, -), box (half extents), plane (half extents
            x, y, grid spacing).
        rgba: colour (4,), 0..1.
        pos: position in the body frame (3,), m.
        quat: orientation in the body frame (4,), xyzw.
        collides: whether the geom takes part in contacts (False: a visual marker).
    """

    name: str
    body: str
    body_id: int
    type: str
    size: np.ndarray
    rgba: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    collides: bool


def scene_geometry(model: mujoco.MjModel) -> list[GeomDescription]:
    """Descriptions of every geom of ``model``, in geom id order."""
    geoms = []
    for i in range(model.ngeom):
        body = int(model.geom_bodyid[i])
        geoms.append(
            GeomDescription(
                name=model.geom(i).name,
                body=model.body(body).name,
                body_id=body,
                type=GEOM_TYPE_NAMES.get(int(model.geom_type[i]), "other"),
                size=model.geom_size[i].copy(),
                rgba=model.geom_rgba[i].copy(),
                pos=model.geom_pos[i].copy(),
                quat=model.geom_quat[i][XYZW],
                collides=bool(model.geom_contype[i] or model.geom_conaffinity[i]),
            )
        )
    return geoms
