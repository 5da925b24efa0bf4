"""mink differential-IK tracker of the tool tip.

The tracker owns a *kinematic IK model*: the UR5e, the tool built rigid (the pen fixed
at its front stop) and the table, compiled apart from the physics scene so that the IK
configuration is exactly the six arm joints.  Each IK step (every ``ik_period`` control
steps, see :mod:`envs.episode`) it solves one mink QP for the joint displacement that
moves the tool tip to the target pose and integrates it into the reference configuration
``q_ref``; ``v_ref = dq / dt`` is the velocity feed-forward handed to the servos.

QP (mink 1.3.0; solver daqp, called directly on the problem ``mink.build_ik`` assembles;
if daqp finds no solution, ``mink.solve_ik`` with quadprog, then clarabel, whichever
qpsolvers has installed):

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
from qpsolvers.warnings import SparseConversionWarning

from envs.props import TABLE_TOP_Z, Table
from envs.robot import DH_D, HOME_Q, JOINT_NAMES, VELOCITY_LIMITS, UR5e, dh_link_frames
from envs.tools import Tool

#: QP solvers tried, in order, when daqp finds no solution (those qpsolvers has installed).
FALLBACK_SOLVERS = ("quadprog", "clarabel")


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


def _quat_xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, dtype=float)[..., [3, 0, 1, 2]]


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


class Tracker:
    """Differential-IK tracker of the tool tip: one mink QP per IK step.

    Args:
        tool_kind: the tool on the flange.
        config: parameters.
    """

    def __init__(self, tool_kind: str, config: TrackerConfig | None = None) -> None:
        self.config = cfg = config or TrackerConfig()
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
        self.limits = [
            mink.ConfigurationLimit(model, gain=0.95),
            mink.VelocityLimit(model, dict(zip(names, cfg.velocity_limits, strict=True))),
            StepCollisionAvoidanceLimit(
                model,
                geom_pairs=[(self.ik.clearance_geoms, [self.ik.table_geom])],
                gain=cfg.clearance_gain,
                minimum_distance_from_collisions=cfg.clearance,
                collision_detection_distance=cfg.clearance_detection,
            ),
        ]
        self.fallback_solvers = [s for s in FALLBACK_SOLVERS if s in qpsolvers.available_solvers]
        self._site_id = model.site(self.ik.tip_site).id
        #: QP solves that needed a fallback solver.
        self.fallbacks = 0

    @property
    def q(self) -> np.ndarray:
        """Reference configuration (6,), rad (a view, updated in place)."""
        return self.configuration.q

    def tip_position(self) -> np.ndarray:
        """Reference tip position (3,), m (a view, updated in place)."""
        return self.configuration.data.site_xpos[self._site_id]

    def set_target(self, position: np.ndarray, quat_xyzw: np.ndarray) -> None:
        """Target tip pose: position (3,) m, orientation quaternion (4,) xyzw."""
        wxyz_xyz = np.concatenate([_quat_xyzw_to_wxyz(quat_xyzw), np.asarray(position, float)])
        self.frame_task.set_target(mink.SE3(wxyz_xyz=wxyz_xyz))

    def _solve(self, dt: float) -> np.ndarray:
        """Joint velocity (6,) rad/s of one QP step of length ``dt`` s."""
        problem = mink.build_ik(self.configuration, self.tasks, dt, limits=self.limits)
        x, _, exitflag, _ = daqp.solve(problem.P, problem.q, problem.G, problem.h)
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
        cfg = self.config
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
