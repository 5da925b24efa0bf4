"""mink differential-IK tracker of the tool tip.

The tracker owns a *kinematic IK model*: the UR5e, the tool built rigid (the pen fixed
at its front stop) and the table, compiled apart from the physics scene so that the IK
configuration is exactly the six arm joints.  Each IK step (every ``ik_period`` control
steps, see :mod:`envs.episode`) it solves one mink QP for the joint displacement that
moves the tool tip to the target pose and integrates it into the reference configuration
``q_ref``; ``v_ref = dq / dt`` is the velocity feed-forward handed to the servos.

QP (mink 1.3.0): the problem ``mink.build_ik`` builds, assembled in place by
:class:`TrackerQP` (numpy and the MuJoCo API on the IK model's data, mink's own kernels for
the frame task; the same arrays, see there) and solved by daqp; if daqp finds no solution,
``mink.solve_ik`` with quadprog, then clarabel, whichever qpsolvers has installed:

* FrameTask on the tool tip site: position cost 1 (per m), orientation cost
  (0.3, 0.3, 0.03) (per rad, tip frame).  The tools are round, so the rotation about
  the tool axis matters little: a low cost there lets the wrist unwind rather than
  fight.  Gain 1 (the full error is corrected each step); LM damping 1e-4 keeps steps
  bounded near singularities.
* PostureTask toward the start posture (:func:`start_posture`), cost 1e-4 per rad:
  breaks ties near singular configurations without measurably biasing the tip.
* ConfigurationLimit (joint ranges, gain 0.95) and VelocityLimit (pi rad/s, the UR5e
  joint speed).
* Table clearance: ``mink.CollisionAvoidanceLimit`` between the table top (a plane in
  the IK model) and spheres covering the arm links from the upper arm out and the tool
  (the presser's rod included, so its tip stays 10 mm off the table, where the RAIL
  presser paths stay 40 mm or more above it; not the pen's nib, which touches the board
  lying on the table).  Each capsule or cylinder of those links is covered by the
  spheres of its radius at the ends of its axis: exact for a capsule and conservative
  for a cylinder against a plane, and, unlike the flat faces of the cylinders, a sphere
  has a unique nearest point, so the linearised constraint cannot be dodged by tilting
  about an arbitrary witness point (measured with the cylinders themselves and a target
  30 cm under the table: the wrist 3 housing 39 mm into the table after 300 steps).
  Keep 10 mm, active from 50 mm, closing at most 5% of the remaining gap per IK step
  (see :class:`StepCollisionAvoidanceLimit`).

Start (:meth:`Tracker.solve_start`): from :func:`start_posture` (the home posture with
the base turned to face the first point) the same QP is iterated with steps of 0.05 s
(the velocity limit bounds each joint step to 0.16 rad) to the path's first pose.  A
start is accepted only if the tip converges (position < 1e-5 m, rotation < 1e-4 rad)
within 300 iterations and the solution is on the branch of the home posture: shoulder
facing the wrist, elbow up (elbow angle positive, at least 0.15 rad from the elbow
singularity q3 = 0), wrist 2 negative and at least 0.15 rad from its singularity.  A
start on the wrong branch would otherwise stall silently near a singularity; it is
reported through :class:`StartResult`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import daqp
import mink
import mujoco
import numpy as np
import qpsolvers
from dm_control import mjcf
from mink.tasks import frame_task as _mink_frame_task
from qpsolvers.warnings import SparseConversionWarning

from envs.props import TABLE_TOP_Z, Table
from envs.robot import DH_D, HOME_Q, JOINT_NAMES, VELOCITY_LIMITS, UR5e, dh_link_frames
from envs.tools import Tool

#: QP solvers tried, in order, when daqp finds no solution (those qpsolvers has installed).
FALLBACK_SOLVERS = ("quadprog", "clarabel")

#: Gain of the configuration limit: a step closes at most 95% of the gap to a joint limit.
CONFIGURATION_LIMIT_GAIN = 0.95

#: ``mink.build_ik``'s own Levenberg-Marquardt damping (its default), on the whole diagonal.
BUILD_IK_DAMPING = 1e-12

#: The Lie-group kernels (mink's C extension) with which mink's FrameTask computes its error
#: and Jacobian; None when mink runs its pure-Python path (``MINK_DISABLE_NATIVE``), which
#: rounds differently, so that :class:`TrackerQP` is not used then.
_MINK_LIE = _mink_frame_task._native


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker parameters (units: m, rad, s)."""

    position_cost: float = 1.0
    orientation_cost: tuple[float, float, float] = (0.3, 0.3, 0.03)
    posture_cost: float = 1e-4
    lm_damping: float = 1e-4
    velocity_limits: tuple[float, ...] = tuple(VELOCITY_LIMITS)
    clearance: float = 0.010
    clearance_detection: float = 0.050
    clearance_gain: float = 0.05
    start_max_iters: int = 300
    start_dt: float = 0.05
    start_pos_tol: float = 1e-5
    start_rot_tol: float = 1e-4
    singularity_margin: float = 0.15


@dataclass
class StartResult:
    """Outcome of the start IK.

    Attributes:
        converged: the tip reached the first pose and the branch checks passed.
        q: start configuration (6,), rad.
        position_error: final tip position error, m.
        rotation_error: final tip rotation error, rad.
        iterations: IK iterations used.
        reason: why the start was rejected ('' if it converged).
    """

    converged: bool
    q: np.ndarray
    position_error: float
    rotation_error: float
    iterations: int
    reason: str = ""


class StepCollisionAvoidanceLimit(mink.CollisionAvoidanceLimit):
    """mink's collision avoidance with its bound in displacement units.

    mink 1.3.0 bounds the normal *displacement* of a step by gain (d - d_min) / dt (its
    configuration and velocity limits are displacements too), which at dt = 2 ms lets a
    geom close 500 gain (d - d_min) per step, i.e. cross the minimum distance in one
    step.  Evaluated with dt = 1 the bound is gain (d - d_min) per step: a velocity
    damper that closes at most the fraction ``gain`` of the remaining gap each step,
    whatever the step length.
    """

    def compute_qp_inequalities(self, configuration, dt):
        del dt
        return super().compute_qp_inequalities(configuration, 1.0)


def start_posture(position: np.ndarray) -> np.ndarray:
    """The home posture (6,) rad with the base joint turned to face ``position`` (3,) m.

    At :data:`envs.robot.HOME_Q` (base joint pi) the arm faces +x with its wrist offset
    d4 to the side; the base angle is turned so that the wrist plane passes through the
    horizontal position of ``position``.
    """
    x, y = float(position[0]), float(position[1])
    rho = max(np.hypot(x, y), DH_D[3])
    q = HOME_Q.copy()
    q[0] = np.pi + np.arctan2(y, x) - np.arcsin(DH_D[3] / rho)
    return q


def home_branch_violation(q: np.ndarray, margin: float = 0.15) -> str:
    """Why the configuration ``q`` (6,) rad is not on the IK branch of the home posture,
    '' if it is: the shoulder faces the wrist (the wrist centre, DH frame 3, lies on the
    side the arm extends to), the elbow is up (q3 >= margin) and wrist 2 is on the home
    side (sin q5 <= -sin margin), each at least ``margin`` rad from its singularity."""
    wrist = dh_link_frames(q)[3, :2, 3]
    facing = -np.array([np.cos(q[0]), np.sin(q[0])])  # the arm extends along -x of frame 1
    if wrist @ facing <= 0.0:
        return f"the start IK turned the shoulder away from the wrist (base {q[0]:.3f} rad)"
    if q[2] < margin:
        return f"the start IK left the elbow-up branch (elbow {q[2]:.3f} rad)"
    if np.sin(q[4]) > -np.sin(margin):
        return f"the start IK left the wrist branch of the home posture (wrist 2 {q[4]:.3f} rad)"
    return ""


def _end_spheres(geom) -> list[tuple[np.ndarray, float]]:
    """(centre in the geom's body frame (3,) m, radius m) of the spheres at the two ends
    of a capsule's or cylinder's axis."""
    radius = float(geom.size[0])
    if geom.fromto is not None:
        ends = np.asarray(geom.fromto, dtype=float).reshape(2, 3)
        return [(ends[0], radius), (ends[1], radius)]
    centre = np.zeros(3) if geom.pos is None else np.asarray(geom.pos, dtype=float)
    axis = np.array([0.0, 0.0, 1.0])
    if geom.quat is not None:
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, np.asarray(geom.quat, dtype=float))
        axis = rotation.reshape(3, 3)[:, 2]
    half = float(geom.size[1])
    return [(centre - half * axis, radius), (centre + half * axis, radius)]


@dataclass
class IKModel:
    """Compiled kinematic model for the IK: robot + rigid tool + table (nq = nv = 6).

    Attributes:
        model: the MuJoCo model.
        tip_site: name of the tool tip site.
        table_geom: name of the table top plane.
        clearance_geoms: names of the spheres kept clear of the table.
    """

    model: mujoco.MjModel
    tip_site: str
    table_geom: str
    clearance_geoms: list[str] = field(default_factory=list)


def build_ik_model(tool_kind: str) -> IKModel:
    """Compile the IK model for a tool kind (``"presser"`` or ``"pen"``)."""
    arena = Table()
    robot = UR5e()
    tool = Tool(kind=tool_kind, rigid=True)
    robot.attach(tool, robot.attachment_site)
    arena.attach(robot)
    covered = [
        g
        for link in robot.links[1:]  # the shoulder link only turns about the vertical
        for g in link.find_all("geom", immediate_children_only=True)
        if g.contype != 0
    ]
    covered += [g for g in tool.collision_geoms if tool_kind != "pen" or g is not tool.working_geom]
    names = []
    for geom in covered:
        if geom.type not in ("capsule", "cylinder"):
            raise ValueError(f"no table clearance spheres for {geom.type} geom {geom.name!r}")
        for i, (centre, radius) in enumerate(_end_spheres(geom)):
            sphere = geom.parent.add(
                "geom",
                name=f"{geom.name}_clearance_{i}",
                type="sphere",
                pos=centre,
                size=[radius],
                contype=1,
                conaffinity=1,
                group=4,
                density=0,
            )
            names.append(sphere.full_identifier)
    # The table top as a plane: exact over the table (which extends beyond the arm's
    # reach), and mink's broadphase culls the spheres far from a plane (not from a box,
    # whose bounding sphere is as large as the table).
    arena.table.remove()
    table = arena.mjcf_model.worldbody.add(
        "geom", name="table_plane", type="plane", size=[0, 0, 1], pos=[0, 0, TABLE_TOP_Z]
    )
    physics = mjcf.Physics.from_mjcf_model(arena.mjcf_model)
    model = physics.model.ptr
    if model.nq != 6:
        raise RuntimeError(f"the IK model must have the 6 arm joints only, it has nq={model.nq}")
    return IKModel(
        model=model,
        tip_site=tool.tip_site.full_identifier,
        table_geom=table.full_identifier,
        clearance_geoms=names,
    )


class TrackerQP:
    """The tracker's QP, assembled in place: the problem ``mink.build_ik`` builds for the
    tracker's tasks and limits, to the last bit (the same floating-point operations, up to
    exact rewrites such as ``-(a b) = (-a) b``), into buffers allocated once and without
    mink's per-call objects (tasks' residuals, limits' constraints, geom distances).  The
    rows are mink's, in its order, but for those it bounds by +inf (0 dq <= inf, for the
    clearance spheres beyond the detection distance), which would cost daqp time for
    nothing: its solution without them is the same to the last bit.

    ``min 1/2 dq' P dq + q' dq  s.t.  G dq <= h`` over the joint displacement dq (nv,) rad of
    a step of length dt s (both tasks have gain 1, the dead-beat step):

    * objective: the tasks' weighted residuals stacked as mink stacks them, ``W = [c_f J_f;
      c_p I]`` (6 + nv, nv) and ``e = [-c_f e_f; -c_p (q - q_p)]`` (6 + nv,), with ``e_f``
      (6,) and ``J_f`` (6, nv) the frame task's error (the tip-frame twist from the tip to
      the target, m and rad) and Jacobian, ``c_f`` its costs (per m, per rad), ``c_p`` the
      posture cost (per rad) and ``q_p`` the posture target;
      ``P = W'W + (1e-12 + lm_damping |c_f e_f|^2) I`` and ``q = -W'e``;
    * rows 0:nv and nv:2nv, the configuration limit: ``dq <= g (q_max - q)`` and
      ``-dq <= g (q - q_min)``, g = 0.95;
    * rows 2nv:4nv, the velocity limit: ``+-dq <= v_max dt``;
    * then a row for each clearance sphere nearer the table top than the detection
      distance, in the order of mink's pairs.  At the distance ``d = (z_c - z_table) - r``
      m (its centre's height over the plane less its radius) the row is
      ``-n (dz_c/dq) dq <= gain max(d - d_min, 0)``.  The sphere's lowest point moves with
      its centre along the plane's normal, so the distance's gradient is that of the
      centre's height, the z row of the centre's Jacobian (``mj_jacGeom``); n = 1 but for
      rounding, see :meth:`_clearance`.

    The frame task's error and Jacobian use mink's own Lie-group kernels
    (:data:`_MINK_LIE`); everything else is numpy and the MuJoCo API on the model's data.

    Args:
        model: the IK model (hinge joints, all limited).
        data: its data, holding the kinematics of the current configuration
            (``mj_kinematics`` and ``mj_comPos``, as ``mink.Configuration.update`` leaves it).
        site_id: the tool tip site.
        settings: the costs, damping and limits.
        clearance_pairs: (geom, geom) ids of sphere-plane pairs, in the order of their rows;
            all with the same plane, whose normal is +z.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        site_id: int,
        settings: TrackerConfig,
        clearance_pairs: list[tuple[int, int]],
    ) -> None:
        nv = model.nv
        if model.nq != nv or not np.all(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE):
            raise ValueError("the tracker's QP needs a model of hinge joints only")
        if not np.all(model.jnt_limited):
            raise ValueError("the tracker's QP needs every joint limited")
        self._model, self._data, self._site = model, data, site_id
        # Views into data (its arrays stay in place for its lifetime).
        self._qpos = data.qpos
        self._site_xpos, self._site_xmat = data.site_xpos[site_id], data.site_xmat[site_id]
        self._init_objective(nv, settings)
        self._init_limits(model, settings, len(clearance_pairs))
        self._init_clearance(model, data, settings, clearance_pairs)

    def _init_objective(self, nv: int, settings: TrackerConfig) -> None:
        """The objective's buffers.  They hold -e (its signs cancel in P and in |e_f|^2), so
        that ``q = (-e) W`` needs no negation."""
        cost = np.zeros(6)  # as FrameTask.set_position_cost and set_orientation_cost
        cost[:3] = settings.position_cost
        cost[3:] = settings.orientation_cost
        self._cost = cost
        self._minus_cost = -cost[:, None]
        self._posture_cost = np.full(nv, float(settings.posture_cost))
        self._lm_damping = settings.lm_damping
        self._jac = np.empty((6, nv))  # world-aligned, from mj_jacSite
        self._jacp, self._jacr = self._jac[:3], self._jac[3:]
        self._jac_tip = np.empty((6, nv))  # in the tip frame
        self._jlog_jac = np.empty((6, nv))
        self._W = np.empty((6 + nv, nv))
        self._W_frame, self._WT = self._W[:6], self._W.T
        self._W[6:] = self._posture_cost[:, None] * np.eye(nv)  # PostureTask's: constant
        self._minus_e = np.empty(6 + nv)
        self._minus_e_frame, self._minus_e_posture = self._minus_e[:6], self._minus_e[6:]
        self.P = np.empty((nv, nv))
        self._P_diagonal = self.P.reshape(-1)[:: nv + 1]
        self.q = np.empty(nv)

    def _init_limits(self, model: mujoco.MjModel, settings: TrackerConfig, n_pairs: int) -> None:
        """The constraint buffers, for the joint limits (mink's ConfigurationLimit rows, then
        VelocityLimit's) and ``n_pairs`` clearance rows."""
        nv = model.nv
        self._limit_rows = 4 * nv
        self.G = np.zeros((4 * nv + n_pairs, nv))
        self.h = np.empty(4 * nv + n_pairs)
        eye = np.eye(nv)
        self.G[: 4 * nv] = np.vstack([eye, -eye, eye, -eye])
        # Rows 0:2nv as (2, nv): g ([q_max; -q_min] - [q; -q]).
        self._h_range = self.h[: 2 * nv].reshape(2, nv)
        self._range = np.vstack([model.jnt_range[:, 1], -model.jnt_range[:, 0]])
        self._signs = np.array([[1.0], [-1.0]])
        self._h_velocity = self.h[2 * nv : 4 * nv]
        self._velocity = np.tile(np.asarray(settings.velocity_limits, dtype=float), 2)
        self._dt = None  # of the velocity rows

    def _init_clearance(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        settings: TrackerConfig,
        clearance_pairs: list[tuple[int, int]],
    ) -> None:
        """The table clearance: the spheres of the sphere-plane pairs and their thresholds."""
        is_plane = model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
        planes = {g for pair in clearance_pairs for g in pair if is_plane[g]}
        if len(planes) != 1:
            raise ValueError("the clearance pairs must share one plane")
        (plane,) = planes
        spheres = np.array([g2 if g1 == plane else g1 for g1, g2 in clearance_pairs], dtype=int)
        if not np.all(model.geom_type[spheres] == mujoco.mjtGeom.mjGEOM_SPHERE):
            raise ValueError("the clearance pairs must be sphere-plane pairs")
        if not np.array_equal(data.geom_xmat[plane][[2, 5, 8]], [0.0, 0.0, 1.0]):
            raise ValueError("the clearance plane's normal must be +z")
        self._ids = spheres.tolist()
        self._pair = {g: i for i, g in enumerate(self._ids)}  # geom id -> pair index
        self._radius = model.geom_size[spheres, 0].tolist()
        self._table_z = float(data.geom_xpos[plane, 2])  # a world body geom: constant
        self._detection = settings.clearance_detection
        self._minimum = settings.clearance
        self._clearance_gain = settings.clearance_gain
        # Per geom (ngeom,), m: the height under which a clearance sphere's centre may be
        # within the detection distance (1 nm beyond rounding; -inf for the other geoms).
        self._geom_z = data.geom_xpos[:, 2]
        self._z_near = np.full(model.ngeom, -np.inf)
        self._z_near[spheres] = self._table_z + np.array(self._radius) + self._detection + 1e-9
        self._near = np.empty(model.ngeom, dtype=bool)
        self._jacp_sphere = np.empty((3, model.nv))

    def assemble(
        self, target: np.ndarray, posture: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(P, q, G, h)`` at the current configuration.

        Args:
            target: the tip's target pose, wxyz_xyz (7,) (quaternion, position m).
            posture: the posture target (nv,), rad.
            dt: step length, s.

        Returns:
            P (nv, nv), q (nv,), G (m, nv) and h (m,), m = 4 nv + the spheres near the
            table: views of this object's buffers, overwritten by the next call.
        """
        self._objective(target, posture)
        self._limits(dt)
        rows = self._limit_rows + self._clearance()
        return self.P, self.q, self.G[:rows], self.h[:rows]

    def _objective(self, target: np.ndarray, posture: np.ndarray) -> None:
        lie = _MINK_LIE
        # FrameTask._error_and_jacobian: e_f = log(T_bt), J_f = -jlog(T_tb) A(T_bw) J_world.
        frame = lie.xmat_xpos_to_wxyz_xyz(self._site_xmat, self._site_xpos)
        error = lie.se3_rminus(target, frame)
        jlog = lie.se3_jlog(lie.se3_inverse_multiply(target, frame))
        mujoco.mj_jacSite(self._model, self._data, self._jacp, self._jacr, self._site)
        np.matmul(lie.se3_rotation_adjoint_from_xmat(self._site_xmat), self._jac, out=self._jac_tip)
        np.matmul(jlog, self._jac_tip, out=self._jlog_jac)
        # Task._weighted_residual: c_f J_f, and -c_f e_f (negated, see __init__).
        np.multiply(self._minus_cost, self._jlog_jac, out=self._W_frame)
        np.multiply(self._cost, error, out=self._minus_e_frame)
        mu = self._lm_damping * float(self._minus_e_frame @ self._minus_e_frame)
        # PostureTask (no LM term); q - q_p is mj_differentiatePos's for hinges.
        np.subtract(self._qpos, posture, out=self._minus_e_posture)
        self._minus_e_posture *= self._posture_cost
        # build_ik's _compute_qp_objective.
        np.matmul(self._WT, self._W, out=self.P)
        self._P_diagonal += BUILD_IK_DAMPING + mu
        np.matmul(self._minus_e, self._W, out=self.q)

    def _limits(self, dt: float) -> None:
        np.multiply(self._signs, self._qpos, out=self._h_range)
        np.subtract(self._range, self._h_range, out=self._h_range)
        self._h_range *= CONFIGURATION_LIMIT_GAIN
        if dt != self._dt:
            np.multiply(self._velocity, dt, out=self._h_velocity)
            self._dt = dt

    def _clearance(self) -> int:
        """Write the rows of the spheres near the table after the joint limits' (in the
        order of the pairs); return their number."""
        if not np.count_nonzero(np.less(self._geom_z, self._z_near, out=self._near)):
            return 0
        G, h, n = self.G, self.h, 0
        # A loop over the spheres near the table, in the order of the pairs (one or two as
        # a rule, a handful with the arm held on the table), costs less than the dozens of
        # array operations of the same over all of them.
        for i in sorted(self._pair[g] for g in np.flatnonzero(self._near).tolist()):
            g, r = self._ids[i], self._radius[i]
            z_i = float(self._geom_z[g])  # the centre's height, m
            d = (z_i - self._table_z) - r
            # mink drops a pair within 1e-12 of the detection distance, which mj_geomDistance
            # returns for the pairs beyond it.
            if not self._detection - d >= 1e-12:
                continue
            # mink multiplies the gradient by the unit normal between mj_geomDistance's
            # witness points, s / |s| with s their separation: at times 1 - 2^-53 rather
            # than 1.  The same here (the plane-sphere contact point, the witness points
            # half the distance to either side, mju_normalize3's |s| (1 / |s|)), so that the
            # rows are mink's to the last bit: an ulp in G can change which constraints
            # daqp takes as active where they hold within its primal tolerance.  (Where
            # |s| < 1e-15, mju_normalize3 falls back to the normal +x, and mink's row to
            # the x gradient; here it stays the z gradient.)
            half = -0.5 * d
            contact = z_i + (half - r)
            s = abs((contact - half) - (contact + half))
            normal = s * (1.0 / s) if s >= 1e-15 else 1.0
            # The z row of the Jacobian at the centre: that of the lowest point.
            row = self._limit_rows + n
            mujoco.mj_jacGeom(self._model, self._data, self._jacp_sphere, None, g)
            np.multiply(self._jacp_sphere[2], -normal, out=G[row])
            # CollisionAvoidanceLimit's bound, with dt = 1 (StepCollisionAvoidanceLimit).
            h[row] = self._clearance_gain * (d - self._minimum) if d > self._minimum else 0.0
            n += 1
        return n


class Tracker:
    """Differential-IK tracker of the tool tip: one QP (mink's, see :class:`TrackerQP`) per
    IK step.

    Args:
        tool_kind: the tool on the flange.
        settings: the costs, damping, limits and the start's tolerances.
    """

    def __init__(self, tool_kind: str, settings: TrackerConfig | None = None) -> None:
        self.settings = cfg = settings or TrackerConfig()
        self.ik = build_ik_model(tool_kind)
        model = self.ik.model
        names = [model.joint(i).name for i in range(model.njnt)]
        if not all(n.endswith(j) for n, j in zip(names, JOINT_NAMES, strict=True)):
            raise RuntimeError(f"IK model joints {names} are not the UR5e joints {JOINT_NAMES}")
        self.configuration = mink.Configuration(model, HOME_Q.copy())
        self.frame_task = mink.FrameTask(
            frame_name=self.ik.tip_site,
            frame_type="site",
            position_cost=cfg.position_cost,
            orientation_cost=np.array(cfg.orientation_cost),
            gain=1.0,
            lm_damping=cfg.lm_damping,
        )
        self.posture_task = mink.PostureTask(model, cost=cfg.posture_cost)
        self.posture_task.set_target(HOME_Q.copy())
        self.tasks = [self.frame_task, self.posture_task]
        clearance = StepCollisionAvoidanceLimit(
            model,
            geom_pairs=[(self.ik.clearance_geoms, [self.ik.table_geom])],
            gain=cfg.clearance_gain,
            minimum_distance_from_collisions=cfg.clearance,
            collision_detection_distance=cfg.clearance_detection,
        )
        self.limits = [
            mink.ConfigurationLimit(model, gain=CONFIGURATION_LIMIT_GAIN),
            mink.VelocityLimit(model, dict(zip(names, cfg.velocity_limits, strict=True))),
            clearance,
        ]
        self.fallback_solvers = [s for s in FALLBACK_SOLVERS if s in qpsolvers.available_solvers]
        self._site_id = model.site(self.ik.tip_site).id
        # set_target writes into the target the frame task holds, set here once.
        self.frame_task.set_target_from_configuration(self.configuration)
        #: The QP assembled in place (None: by mink.build_ik, see :data:`_MINK_LIE`).
        self.qp = None
        if _MINK_LIE is not None:
            self.qp = TrackerQP(
                model, self.configuration.data, self._site_id, cfg, clearance.geom_id_pairs
            )
        #: QP solves that needed a fallback solver.
        self.fallbacks = 0

    @property
    def q(self) -> np.ndarray:
        """Reference configuration (6,), rad (a view, updated in place)."""
        return self.configuration.data.qpos

    def tip_position(self) -> np.ndarray:
        """Reference tip position (3,), m (a view, updated in place)."""
        return self.configuration.data.site_xpos[self._site_id]

    def set_target(self, position: np.ndarray, quat_xyzw: np.ndarray) -> None:
        """Target tip pose: position (3,) m, orientation quaternion (4,) xyzw."""
        # In place (wxyz_xyz): mink's path and TrackerQP read the same array, and no SE3 is
        # built per step.
        target = self.frame_task.transform_target_to_world.wxyz_xyz
        target[0] = quat_xyzw[3]
        target[1:4] = quat_xyzw[:3]
        target[4:] = position

    def _solve(self, dt: float) -> np.ndarray:
        """Joint velocity (6,) rad/s of one QP step of length ``dt`` s."""
        if self.qp is None:
            problem = mink.build_ik(self.configuration, self.tasks, dt, limits=self.limits)
            P, q, G, h = problem.P, problem.q, problem.G, problem.h
        else:
            target = self.frame_task.transform_target_to_world.wxyz_xyz
            P, q, G, h = self.qp.assemble(target, self.posture_task.target_q, dt)
        x, _, exitflag, _ = daqp.solve(P, q, G, h)
        if exitflag >= 1:
            return x / dt
        for solver in self.fallback_solvers:
            try:
                with warnings.catch_warnings():  # a 6-variable QP needs no sparse matrices
                    warnings.simplefilter("ignore", SparseConversionWarning)
                    v = mink.solve_ik(
                        self.configuration, self.tasks, dt, solver, limits=self.limits
                    )
            except mink.NoSolutionFound:
                continue
            self.fallbacks += 1
            return v
        raise mink.NoSolutionFound(f"daqp (exit flag {exitflag}), then {self.fallback_solvers}")

    def step(self, position: np.ndarray, quat_xyzw: np.ndarray, dt: float) -> np.ndarray:
        """One IK step toward the target pose; integrates ``q_ref`` in place.

        Args:
            position: target tip position (3,), m.
            quat_xyzw: target tip orientation (4,), xyzw.
            dt: step length, s (the IK period).

        Returns:
            v_ref (6,), rad/s: the joint velocity of this step (the feed-forward).

        Raises:
            mink.NoSolutionFound: if no QP solver finds a solution.
        """
        self.set_target(position, quat_xyzw)
        v = self._solve(dt)
        self.configuration.integrate_inplace(v, dt)
        return v

    def errors(self) -> tuple[float, float]:
        """(position m, rotation rad) error of the reference tip to the target."""
        error = self.frame_task.compute_error(self.configuration)
        return float(np.linalg.norm(error[:3])), float(np.linalg.norm(error[3:]))

    def solve_start(self, position: np.ndarray, quat_xyzw: np.ndarray) -> StartResult:
        """Converge from :func:`start_posture` to the first pose of the path.

        Sets the reference configuration and the posture target to the result, so
        tracking can start from it.  See the module docstring for the acceptance tests.
        """
        cfg = self.settings
        posture = start_posture(position)
        self.configuration.update(posture)
        self.posture_task.set_target(posture)
        self.set_target(position, quat_xyzw)
        pos_err, rot_err = self.errors()
        iterations = 0
        while iterations < cfg.start_max_iters and not (
            pos_err < cfg.start_pos_tol and rot_err < cfg.start_rot_tol
        ):
            iterations += 1
            try:
                v = self._solve(cfg.start_dt)
            except mink.NoSolutionFound as exc:
                return StartResult(
                    False, self.q.copy(), pos_err, rot_err, iterations, f"no QP solution ({exc})"
                )
            self.configuration.integrate_inplace(v, cfg.start_dt)
            pos_err, rot_err = self.errors()
        q = self.q.copy()
        self.posture_task.set_target(q)
        reason = ""
        if not (pos_err < cfg.start_pos_tol and rot_err < cfg.start_rot_tol):
            reason = (
                f"the start IK did not converge in {iterations} iterations (tip "
                f"{pos_err * 1e3:.2f} mm, {np.degrees(rot_err):.2f} deg from the first pose)"
            )
        else:
            reason = home_branch_violation(q, cfg.singularity_margin)
        return StartResult(not reason, q, pos_err, rot_err, iterations, reason)
