"""The UR5e robot entity and its Denavit-Hartenberg kinematics.

The MJCF (``assets/ur5e.xml``) is written from the public UR5e parameters; its header
comment documents kinematics, dynamics, gains and collision geometry.  This module
provides the DH parameters and a vectorised DH forward kinematics (the reference the
MJCF is tested against, to 1e-9 m), the composer entity :class:`UR5e`, and the working
posture :data:`HOME_Q`.

Placement: world frame = robot base frame.  The RAIL demonstrations are recorded in the
robot base frame, so the data is used as is; the robot stands on a mounting plate on
the table (see :mod:`envs.props`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from dm_control import composer, mjcf


def _assets_dir() -> Path:
    """The MJCF files: ``envs/assets`` in an installed wheel (the build maps the project's
    top-level ``assets/`` there), else ``assets/`` beside ``envs/`` in a source checkout."""
    here = Path(__file__).resolve().parent
    installed = here / "assets"
    return installed if installed.is_dir() else here.parent / "assets"


ASSETS_DIR = _assets_dir()
UR5E_XML = ASSETS_DIR / "ur5e.xml"

#: DH parameters of the UR5e (m, rad), standard convention T_i = Rz(q) Tz(d) Tx(a) Rx(alpha).
DH_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
DH_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
DH_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])

JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan",
    "shoulder_lift",
    "elbow",
    "wrist_1",
    "wrist_2",
    "wrist_3",
)
LINK_NAMES: tuple[str, ...] = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
#: Joint velocity limits used by the IK (rad/s); UR5e: pi rad/s on all joints.
VELOCITY_LIMITS = np.full(6, np.pi)

#: Working posture (rad): the UR "ready" pose (shoulder -90 deg, elbow +90 deg, wrist 1
#: -90 deg, wrist 2 -90 deg) with the base joint at pi so the arm faces +x, the direction
#: of the RAIL workspace (x 0.39..0.85 m).  Elbow up, tool pointing down.
HOME_Q = np.array([np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])


def dh_link_frames(q: np.ndarray) -> np.ndarray:
    """Poses of the DH frames 0..6 (base, links 1..6; frame 6 is the flange).

    Args:
        q: joint angles, shape (..., 6), rad.

    Returns:
        Homogeneous transforms base -> frame i, shape (..., 7, 4, 4), metres.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != 6:
        raise ValueError(f"q must have 6 joint angles in its last axis, got shape {q.shape}")
    batch = q.shape[:-1]
    frames = np.zeros(batch + (7, 4, 4))
    frames[..., 0, :, :] = np.eye(4)
    ca, sa = np.cos(DH_ALPHA), np.sin(DH_ALPHA)
    for i in range(6):
        ct, st = np.cos(q[..., i]), np.sin(q[..., i])
        link = np.zeros(batch + (4, 4))
        link[..., 0, 0] = ct
        link[..., 0, 1] = -st * ca[i]
        link[..., 0, 2] = st * sa[i]
        link[..., 0, 3] = DH_A[i] * ct
        link[..., 1, 0] = st
        link[..., 1, 1] = ct * ca[i]
        link[..., 1, 2] = -ct * sa[i]
        link[..., 1, 3] = DH_A[i] * st
        link[..., 2, 1] = sa[i]
        link[..., 2, 2] = ca[i]
        link[..., 2, 3] = DH_D[i]
        link[..., 3, 3] = 1.0
        frames[..., i + 1, :, :] = frames[..., i, :, :] @ link
    return frames


def dh_forward_kinematics(q: np.ndarray) -> np.ndarray:
    """Flange pose (DH frame 6) from joint angles (..., 6) rad: (..., 4, 4), metres."""
    return dh_link_frames(q)[..., 6, :, :]


class UR5e(composer.Entity):
    """UR5e arm with position servos; tools attach at :attr:`attachment_site` (the flange)."""

    def _build(self, name: str = "ur5e") -> None:
        self._mjcf_root = mjcf.from_path(str(UR5E_XML))
        self._mjcf_root.model = name
        self._joints = [self._mjcf_root.find("joint", n) for n in JOINT_NAMES]
        self._actuators = [self._mjcf_root.find("actuator", n) for n in JOINT_NAMES]
        self._links = [self._mjcf_root.find("body", n) for n in LINK_NAMES]
        self._attachment_site = self._mjcf_root.find("site", "attachment_site")
        self._flange = self._mjcf_root.find("body", "flange")

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root

    @property
    def joints(self) -> list:
        """The six arm joints (MJCF elements), base to wrist."""
        return self._joints

    @property
    def actuators(self) -> list:
        """The six position servos (MJCF elements), base to wrist."""
        return self._actuators

    @property
    def links(self) -> list:
        """The six moving link bodies (MJCF elements), shoulder to wrist 3."""
        return self._links

    @property
    def attachment_site(self):
        return self._attachment_site

    @property
    def flange(self):
        """The flange body (DH frame 6)."""
        return self._flange

    @property
    def collision_geoms(self) -> list:
        """All colliding geoms of the arm, base included (not those of attached tools)."""
        return [
            g for g in self._mjcf_root.find_all("geom", exclude_attachments=True) if g.contype != 0
        ]
