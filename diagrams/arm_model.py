"""The arm that carries the camera: model, camera frame, IK, command limits, placement.

These are the non-diagram helpers of :mod:`vsdrake.diagrams.arm_plant` (which builds the simulated
camera plant). The arm is ``ArmConfig.arm`` (:mod:`vsdrake.diagrams.arm_description`): by
default ``arm6`` (``vsdrake/models/arm6.urdf``: the published UR5e kinematics, standard DH
``d1 = 0.1625``, ``a2 = -0.425``, ``a3 = -0.3922``, ``d4 = 0.1333``, ``d5 = 0.0997``,
``d6 = 0.0996`` m, link masses and centres of mass, joint limits +-2 pi (elbow +-pi), speed
limits pi rad/s, torque limits 150 / 28 N m), or ``panda`` (7 joints), or any URDF with the
names of its base and flange frames. Joint limits are read from the URDF.

Frames: ``W`` world, ``B`` arm base (``base_link`` of arm6, DH frame 0), ``F`` tool flange
(``flange`` of arm6, UR's ``tool0``: z out of the flange), ``C`` camera (z optical axis
forward, x right, y down; see :mod:`vsdrake.conventions`). The camera is welded to the flange
by ``ArmConfig.X_FC`` (a frame added in code, not in the URDF).
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    Frame,
    JacobianWrtVariable,
    ModelInstanceIndex,
)
from pydrake.solvers import Solve
from vsdrake.diagrams.arm_description import (
    ARM6,
    ARM6_HOME,
    ArmChecks,
    ArmDescription,
    arm_description,
    model_path,
)

from vsdrake.geometry.se3 import (
    axis_angle_from_rotation,
    pose,
    rotation_angle_between,
    rotation_from_axis_angle,
    rotation_x,
    rotation_z,
    validate_pose,
)
from vsdrake.tasks.arm_spec import ArmSpec

__all__ = [
    "ARM_NUM_JOINTS",
    "ARM_HOME_POSITIONS",
    "DEFAULT_JOINT_ACCELERATION_LIMIT",
    "ArmConfig",
    "ArmLimits",
    "arm_limits",
    "arm_config_from_spec",
    "home_positions",
    "UnreachableError",
    "arm6_urdf_path",
    "add_arm",
    "make_control_plant",
    "camera_pose_residual",
    "solve_camera_ik",
    "place_target",
    "table_top_z",
    "twist_body_to_world",
    "joint_velocity_bounds",
    "limit_acceleration",
]

_log = logging.getLogger(__name__)

#: Number of joints of the default arm, arm6 (all revolute, one actuator each).
ARM_NUM_JOINTS = 6
#: arm6's "camera looking down" posture [rad] (flange z = -z_W, elbow up); its first IK seed.
ARM_HOME_POSITIONS = np.array(ARM6_HOME)
#: Joint acceleration limit [rad/s^2] of joints whose URDF gives none (``drake:acceleration``).
DEFAULT_JOINT_ACCELERATION_LIMIT = 20.0


class UnreachableError(ValueError):
    """The arm cannot place the camera at the requested pose (within the IK tolerance)."""


@dataclasses.dataclass
class ArmConfig:
    """Parameters of the arm camera plant (all SI units).

    Attributes
    ----------
    arm : the arm (:class:`~vsdrake.diagrams.arm_description.ArmDescription`, or a name of
        :data:`~vsdrake.diagrams.arm_description.ARMS`); default ``arm6``.
    X_FC : (4, 4) array or None
        Camera pose in the flange frame F (None: the arm's default, 0.05 m along the flange
        z, no rotation, so the optical axis (camera z) is the flange z (= the last joint's
        axis) and camera x / y are flange x / y).
    X_WB : (4, 4) array
        Pose of the arm base (its ``base_frame``) in the world. Default: identity.
    time_step : float
        Discrete ``MultibodyPlant`` time step [s] (gravity on, SAP-based "lagged" solver).
    diffik_period : float
        Period [s] of the differential-IK (resolved-rate) command update; it samples
        ``V_WC_C`` and integrates the commanded joint positions at this rate (default 200 Hz).
    kp, kd : (n,) arrays or None
        Joint PD gains [N m / rad], [N m s / rad] of Drake's implicit PD-controlled actuators
        (None: the arm's tuned gains, e.g. arm6's natural frequencies ``sqrt(kp / M_ii)`` of
        70-100 rad/s, 160 rad/s for the light last joint, damping ratio about 1; an arm
        without tuned gains gets 80 rad/s and damping ratio 1 from the diagonal of its mass
        matrix at the initial posture).
    gravity_compensation : bool
        Feed the model's gravity torques forward to the actuators (as a real arm controller
        does). Without it the PD loop sags by ``tau_g / kp`` (millimetres at the camera).
    joint_velocity_limits : (n,) array or None
        Symmetric speed limits [rad/s] the command respects; ``None`` uses the URDF's.
    joint_acceleration_limits : (n,) array or None
        Symmetric acceleration limits [rad/s^2] of the joint command (a real arm's trajectory
        interface has them): a step in ``V_WC_C`` is followed as a linear blend from the old to
        the new twist, and joints brake in time before their position limits. ``None``: the
        URDF's (``drake:acceleration``), :data:`DEFAULT_JOINT_ACCELERATION_LIMIT` for joints
        without one.
    joint_centering_gain : float or None
        Gain [1/s] of the null-space motion of a redundant arm towards its nominal posture
        (the arm's ``home_positions``), Drake's ``DifferentialInverseKinematicsParameters``
        joint centering; it never changes the camera twist. None: the arm's (panda: 2/s).
    ik_position_tolerance, ik_rotation_tolerance : float
        Acceptance of the initial IK solution [m], [rad].
    ik_seeds : (k, n) array or None
        Initial guesses tried first (``None``: the arm's home posture and further seeds, with
        the base turned towards the camera, see
        :class:`~vsdrake.diagrams.arm_description.ArmDescription`). ``ik_num_random_seeds``
        random seeds (``ik_random_seed``) follow.
    checks : thresholds of the up-front refusals (reach, joint limits, singularity,
        clearance; :class:`~vsdrake.diagrams.arm_description.ArmChecks`).
    """

    X_FC: np.ndarray | None = None
    X_WB: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    time_step: float = 1e-3
    diffik_period: float = 5e-3
    kp: np.ndarray | None = None
    kd: np.ndarray | None = None
    gravity_compensation: bool = True
    joint_velocity_limits: np.ndarray | None = None
    joint_acceleration_limits: np.ndarray | None = None
    ik_position_tolerance: float = 1e-6
    ik_rotation_tolerance: float = 1e-5
    ik_seeds: np.ndarray | None = None
    ik_num_random_seeds: int = 20
    ik_random_seed: int = 0
    arm: ArmDescription = ARM6
    joint_centering_gain: float | None = None
    checks: ArmChecks = dataclasses.field(default_factory=ArmChecks)

    def __post_init__(self) -> None:
        self.arm = arm_description(self.arm)
        if self.X_FC is None:
            self.X_FC = self.arm.X_FC_matrix
        self.X_FC = validate_pose(self.X_FC, "ArmConfig.X_FC")
        self.X_WB = validate_pose(self.X_WB, "ArmConfig.X_WB")
        if self.kp is None and self.kd is None and self.arm.kp is not None:
            self.kp, self.kd = np.array(self.arm.kp), np.array(self.arm.kd)
        for key in ("kp", "kd", "joint_velocity_limits", "joint_acceleration_limits"):
            value = getattr(self, key)
            if value is not None:
                value = np.asarray(value, dtype=float).ravel()
                if not np.all(np.isfinite(value)) or np.any(value < 0.0):
                    raise ValueError(f"ArmConfig: {key} must be finite and non-negative")
                setattr(self, key, value)
        if (self.kp is None) != (self.kd is None):
            raise ValueError("ArmConfig: give both PD gains kp and kd, or neither")
        if self.time_step <= 0.0 or self.diffik_period < self.time_step:
            raise ValueError(
                f"ArmConfig: need 0 < time_step <= diffik_period, got time_step="
                f"{self.time_step}, diffik_period={self.diffik_period}"
            )
        if self.joint_centering_gain is None:
            self.joint_centering_gain = self.arm.joint_centering_gain
        if not (np.isfinite(self.joint_centering_gain) and self.joint_centering_gain >= 0.0):
            raise ValueError(
                f"ArmConfig: joint_centering_gain must be >= 0, got {self.joint_centering_gain}"
            )
        if not isinstance(self.checks, ArmChecks):
            raise ValueError(f"ArmConfig: checks must be ArmChecks, got {type(self.checks)}")


@dataclasses.dataclass(frozen=True)
class ArmLimits:
    """The joint limits the command respects, resolved from the URDF and the config.

    Attributes
    ----------
    lower, upper : (n,) position limits [rad] (URDF).
    velocity : (n,) symmetric speed limits [rad/s] (``ArmConfig.joint_velocity_limits`` or
        the URDF's).
    acceleration : (n,) symmetric acceleration limits [rad/s^2]
        (``ArmConfig.joint_acceleration_limits``, else the URDF's, else
        :data:`DEFAULT_JOINT_ACCELERATION_LIMIT`).
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def arm_limits(plant: MultibodyPlant, config: ArmConfig) -> ArmLimits:
    """The joint limits the command respects.

    Parameters
    ----------
    plant : MultibodyPlant
        A :func:`make_control_plant` plant of the arm.
    config : ArmConfig
        Its configuration (limits given there replace the URDF's).

    Returns
    -------
    ArmLimits
        (n,) arrays.

    Raises
    ------
    ValueError
        If a configured limit has the wrong length, or a joint has no finite speed limit.
    """
    n = plant.num_positions()
    velocity = config.joint_velocity_limits
    if velocity is None:
        velocity = plant.GetVelocityUpperLimits()
        if not np.all(np.isfinite(velocity)):
            raise ValueError(
                f"arm {config.arm.name!r}: the URDF gives no velocity limit for joint(s) "
                f"{np.flatnonzero(~np.isfinite(velocity)).tolist()}; set "
                "ArmConfig.joint_velocity_limits"
            )
    acceleration = config.joint_acceleration_limits
    if acceleration is None:
        acceleration = plant.GetAccelerationUpperLimits()
        acceleration = np.where(np.isfinite(acceleration), acceleration,
                                DEFAULT_JOINT_ACCELERATION_LIMIT)
    for key, value in (("joint_velocity_limits", velocity),
                       ("joint_acceleration_limits", acceleration)):
        if np.size(value) != n:
            raise ValueError(f"ArmConfig.{key}: expected {n} values (one per joint of arm "
                             f"{config.arm.name!r}), got {np.size(value)}")
    return ArmLimits(plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits(),
                     np.asarray(velocity, dtype=float), np.asarray(acceleration, dtype=float))


def arm_config_from_spec(spec: ArmSpec | None, **overrides) -> ArmConfig:
    """The :class:`ArmConfig` of an ``arm`` section or of the ``--arm`` options.

    Parameters
    ----------
    spec : :class:`vsdrake.tasks.arm_spec.ArmSpec`, or None (the defaults: arm6).
    **overrides : further ``ArmConfig`` fields.

    Returns
    -------
    ArmConfig

    Raises
    ------
    ValueError
        Naming the setting: an unknown arm, a missing URDF or frame name, a bad value.
    """
    if spec is None:
        return ArmConfig(**overrides)
    desc = arm_description(spec.arm, base_frame=spec.base_frame, flange_frame=spec.flange_frame,
                           X_FC=spec.X_FC)
    check_fields = {f.name for f in dataclasses.fields(ArmChecks)}
    checks = {k: v for k, v in spec.config.items() if k in check_fields}
    kw = {k: v for k, v in spec.config.items() if k not in check_fields}
    try:
        return ArmConfig(arm=desc, X_WB=np.eye(4) if spec.X_WB is None else spec.X_WB,
                         checks=ArmChecks(**checks), **kw, **overrides)
    except (TypeError, ValueError) as err:
        raise ValueError(f"arm settings {spec.config}: {err}") from None


def arm6_urdf_path() -> str:
    """File path of the shipped ``vsdrake/models/arm6.urdf``."""
    return model_path("arm6.urdf")


def _parse_arm(plant: MultibodyPlant, desc: ArmDescription) -> ModelInstanceIndex:
    try:
        models = Parser(plant).AddModels(desc.urdf)
    except RuntimeError as err:  # Drake's parser errors
        raise ValueError(f"arm {desc.name!r}: cannot parse {desc.urdf}: {err}") from None
    if len(models) != 1:
        raise ValueError(f"arm {desc.name!r}: {desc.urdf} holds {len(models)} models, expected 1")
    return models[0]


def _frame(plant: MultibodyPlant, name: str, model, desc: ArmDescription, what: str) -> Frame:
    if not plant.HasFrameNamed(name, model):
        frames = sorted({plant.get_frame(i).name() for i in plant.GetFrameIndices(model)})
        raise ValueError(f"arm {desc.name!r}: no {what} frame {name!r} in {desc.urdf} (its "
                         f"frames: {', '.join(frames)})")
    return plant.GetFrameByName(name, model)


def _check_chain(plant: MultibodyPlant, model, base: Frame, flange: Frame, desc) -> None:
    """Every joint of the arm must be a 1-dof joint between the base and the flange."""
    parent_joint = {plant.get_joint(j).child_body().index(): plant.get_joint(j)
                    for j in plant.GetJointIndices(model)}
    chain, body = [], flange.body()
    while body.index() != base.body().index():
        joint = parent_joint.get(body.index())
        if joint is None:
            raise ValueError(f"arm {desc.name!r}: flange frame {flange.name()!r} is not "
                             f"connected to base frame {base.name()!r} by joints")
        chain.append(joint.name())
        body = joint.parent_body()
    movable = [plant.get_joint(j) for j in plant.GetJointIndices(model)
               if plant.get_joint(j).num_velocities() > 0]
    off_chain = [j.name() for j in movable if j.name() not in chain]
    multi = [j.name() for j in movable if j.num_velocities() != 1]
    if off_chain or multi:
        raise ValueError(
            f"arm {desc.name!r}: vsdrake drives serial arms of 1-dof joints between the base "
            f"and the flange; " + "; ".join(
                x for x in (off_chain and f"joint(s) {', '.join(off_chain)} are not between "
                            f"{base.name()!r} and {flange.name()!r}",
                            multi and f"joint(s) {', '.join(multi)} have several dofs") if x))


def add_arm(plant: MultibodyPlant, config: ArmConfig) -> tuple[ModelInstanceIndex, Frame]:
    """Add the arm (base welded at ``X_WB``) and the camera frame ``"camera"`` to ``plant``.

    Joints without an actuator in the URDF (no ``<transmission>``) get one. Call before
    ``plant.Finalize()``.

    Returns
    -------
    model : ModelInstanceIndex of the arm.
    camera_frame : the ``FixedOffsetFrame`` C on the flange (pose ``X_FC``).

    Raises
    ------
    ValueError
        The URDF cannot be parsed, lacks the base or flange frame, or is not a serial arm of
        1-dof joints between them.
    """
    desc = config.arm
    model = _parse_arm(plant, desc)
    base = _frame(plant, desc.base_frame, model, desc, "base")
    flange = _frame(plant, desc.flange_frame, model, desc, "flange")
    plant.WeldFrames(plant.world_frame(), base, RigidTransform(config.X_WB))
    _check_chain(plant, model, base, flange, desc)
    driven = {int(plant.get_joint_actuator(a).joint().index())
              for a in plant.GetJointActuatorIndices()  # (per model: only once finalized)
              if plant.get_joint_actuator(a).model_instance() == model}
    for j in plant.GetJointIndices(model):
        joint = plant.get_joint(j)
        if joint.num_velocities() == 1 and int(j) not in driven:
            plant.AddJointActuator(f"{joint.name()}_actuator", joint)
    camera_frame = plant.AddFrame(
        FixedOffsetFrame("camera", flange, RigidTransform(config.X_FC))
    )
    return model, camera_frame


def make_control_plant(config: ArmConfig) -> tuple[MultibodyPlant, Frame]:
    """A finalized continuous-time model of the arm for the controllers (no ``SceneGraph``).

    It is the controller's own copy of the robot model (as on hardware): kinematics for the
    IK and differential IK, dynamics for the gravity compensation.
    """
    plant = MultibodyPlant(time_step=0.0)
    _, camera_frame = add_arm(plant, config)
    plant.Finalize()
    return plant, camera_frame


def home_positions(plant: MultibodyPlant, config: ArmConfig) -> np.ndarray:
    """The arm's home (nominal) posture.

    Parameters
    ----------
    plant : MultibodyPlant
        A :func:`make_control_plant` plant of the arm.
    config : ArmConfig
        Its configuration.

    Returns
    -------
    numpy.ndarray
        (n,) joint positions [rad]: the description's ``home_positions``, else the middle of
        each joint's range (0 for ranges wider than 2 pi).
    """
    if config.arm.home_positions is not None:
        q = np.array(config.arm.home_positions)
        if q.size != plant.num_positions():
            raise ValueError(f"arm {config.arm.name!r}: home_positions has {q.size} values, "
                             f"the arm {plant.num_positions()} joints")
        return q
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    return np.where(upper - lower <= 2 * np.pi, 0.5 * (lower + upper), 0.0)


def twist_body_to_world(R_WC: np.ndarray, V_WC_C: np.ndarray) -> np.ndarray:
    """Re-express a spatial velocity: ``V_WC_W = [R_WC w; R_WC v]`` (Drake order [w; v]).

    Both parts rotate only: the twist is of frame C at its own origin, so no lever arm.
    """
    V_WC_C = np.asarray(V_WC_C, dtype=float)
    return np.concatenate([R_WC @ V_WC_C[:3], R_WC @ V_WC_C[3:]])


def joint_velocity_bounds(
    q: np.ndarray,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint velocity bounds that respect speed limits and let each joint stop at its limits.

    ``v_upper = min(v_max, sqrt(2 a_max (q_upper - q)), (q_upper - q) / dt)`` (and the mirror
    for ``v_lower``): besides the speed limit, a joint may not be faster than the speed from
    which it can still brake to rest at its position limit with deceleration ``a_max``, nor
    cross the limit within the step ``dt``. Beyond a limit only motion back inside is allowed.

    Parameters
    ----------
    q, q_lower, q_upper, v_max, a_max : (n,) arrays [rad], [rad/s], [rad/s^2]
    dt : float, step [s].

    Returns
    -------
    v_lower, v_upper : (n,) arrays with ``v_lower <= v_upper``.
    """
    room_up = np.maximum(np.asarray(q_upper) - q, 0.0)
    room_down = np.maximum(q - np.asarray(q_lower), 0.0)
    upper = np.minimum.reduce([v_max, np.sqrt(2.0 * a_max * room_up), room_up / dt])
    lower = -np.minimum.reduce([v_max, np.sqrt(2.0 * a_max * room_down), room_down / dt])
    return lower, upper


def limit_acceleration(
    v_previous: np.ndarray, v_desired: np.ndarray, a_max: np.ndarray, dt: float
) -> np.ndarray:
    """Move from ``v_previous`` towards ``v_desired`` with ``|dv_i| <= a_max_i dt`` for all i.

    The whole change is scaled by one factor, ``v = v_prev + s (v_des - v_prev)`` with the
    largest ``s`` in ``[0, 1]`` that satisfies every joint's bound, so all joints arrive
    together and the end-effector twist blends linearly from the old to the new one.
    """
    dv = np.asarray(v_desired) - v_previous
    ratio = np.max(np.abs(dv) / (np.asarray(a_max) * dt), initial=0.0)
    return v_previous + dv / max(1.0, ratio)


def camera_pose_residual(X_WC: np.ndarray, X_WC_reached: np.ndarray) -> tuple[float, float]:
    """Position [m] and rotation [rad] error between two camera poses (4x4)."""
    dp = float(np.linalg.norm(X_WC[:3, 3] - X_WC_reached[:3, 3]))
    return dp, float(rotation_angle_between(X_WC[:3, :3], X_WC_reached[:3, :3]))


def _default_seeds(X_WC: np.ndarray, config: ArmConfig, plant: MultibodyPlant) -> np.ndarray:
    """The home posture and the arm's further seeds; the base aimed at the camera if the arm
    says how (arm6: the home posture and a second-elbow-branch posture, both looking down)."""
    seeds = np.vstack([home_positions(plant, config),
                       *[np.array(q) for q in config.arm.seed_positions]])
    if config.arm.base_yaw_offset is not None:
        # turn the base so that it reaches towards the camera (arm6: at q = 0 it reaches
        # along -x_B, base_yaw_offset = pi)
        p_BC = np.linalg.solve(config.X_WB, X_WC[:, 3])[:3]
        q1 = np.arctan2(p_BC[1], p_BC[0]) + config.arm.base_yaw_offset
        seeds[:, 0] = (q1 + np.pi) % (2 * np.pi) - np.pi
    return seeds


def _polish(plant, context, camera_frame, X_WC, q, iterations=4) -> np.ndarray:
    """Refine an IK solution by Gauss-Newton steps ``q += J^+ e`` on the camera pose error.

    The NLP solver meets an orientation constraint with zero bound only to ~1e-6 rad (its
    gradient vanishes at the solution); a few steps bring it to ~1e-15.
    """
    world = plant.world_frame()
    for _ in range(iterations):
        plant.SetPositions(context, q)
        X = plant.CalcRelativeTransform(context, world, camera_frame).GetAsMatrix4()
        u, th = axis_angle_from_rotation(X_WC[:3, :3] @ X[:3, :3].T)
        e = np.concatenate([th * u, X_WC[:3, 3] - X[:3, 3]])
        if np.linalg.norm(e) > 1e-2:  # far from a solution: nothing to polish
            break
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, camera_frame, np.zeros(3), world, world
        )
        q = q + np.linalg.lstsq(J, e, rcond=1e-8)[0]
    return q


def _camera_ik_program(plant: MultibodyPlant, camera_frame: Frame, X_WC: np.ndarray):
    """``(ik, seed_cost)``: Drake ``InverseKinematics`` of the camera frame at ``X_WC``
    (position and orientation as equality constraints, the joint limits as bounds) and its
    quadratic cost ``|q - q_target|^2`` (scaled by 1e-3), whose target each solve sets."""
    world = plant.world_frame()
    n = plant.num_positions()
    p_WC = X_WC[:3, 3]
    ik = InverseKinematics(plant, with_joint_limits=True)
    ik.AddPositionConstraint(camera_frame, np.zeros(3), world, p_WC, p_WC)
    ik.AddOrientationConstraint(
        world, RotationMatrix(X_WC[:3, :3]), camera_frame, RotationMatrix(), 0.0
    )
    seed_cost = ik.get_mutable_prog().AddQuadraticErrorCost(1e-3 * np.eye(n), np.zeros(n), ik.q())
    return ik, seed_cost


def _ik_seeds(plant: MultibodyPlant, X_WC: np.ndarray, config: ArmConfig):
    """``(seeds, num_given)``: the IK's seeds (S, n) [rad] in the order they are tried, the
    given ones (``config.ik_seeds``, else :func:`_default_seeds`) then
    ``config.ik_num_random_seeds`` uniform ones within the joint limits and +-pi (seeded by
    ``config.ik_random_seed``); and how many are given."""
    n = plant.num_positions()
    seeds = (config.ik_seeds if config.ik_seeds is not None
             else _default_seeds(X_WC, config, plant))  # fmt: skip
    rng = np.random.default_rng(config.ik_random_seed)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    random_seeds = rng.uniform(
        np.maximum(lower, -np.pi),
        np.minimum(upper, np.pi),
        size=(config.ik_num_random_seeds, n),
    )
    return np.vstack([np.atleast_2d(seeds), random_seeds]), len(np.atleast_2d(seeds))


def solve_camera_ik(
    plant: MultibodyPlant, camera_frame: Frame, X_WC: np.ndarray, config: ArmConfig
) -> np.ndarray:
    """Joint positions placing the camera frame at ``X_WC`` (Drake ``InverseKinematics``).

    The camera origin position and orientation are equality constraints, joint limits bounds,
    and a small cost ``|q - q_seed|^2`` keeps each solution on its seed's branch. Seeds are
    tried in order (``config.ik_seeds`` or the defaults, then random ones); the first
    solution whose forward kinematics is within the tolerances is returned. A redundant arm
    (more than 6 joints) has a family of solutions: the cost is ``|q - q_home|^2`` instead,
    every given seed is tried (random ones only if none succeeds) and the solution nearest to
    the home posture is returned.

    Parameters
    ----------
    plant : finalized MultibodyPlant containing the arm (see :func:`make_control_plant`).
    camera_frame : the camera frame C of ``plant``.
    X_WC : (4, 4) desired camera pose in the world.
    config : ArmConfig (tolerances and seeds).

    Returns
    -------
    (n,) joint positions [rad].

    Raises
    ------
    UnreachableError
        If no seed reaches the pose within ``ik_position_tolerance`` / ``ik_rotation_tolerance``;
        the message gives the pose and the best residual.
    """
    X_WC = validate_pose(X_WC, "X_WC_initial")
    world = plant.world_frame()
    n = plant.num_positions()
    ik, seed_cost = _camera_ik_program(plant, camera_frame, X_WC)
    q, prog = ik.q(), ik.get_mutable_prog()
    seeds, num_given = _ik_seeds(plant, X_WC, config)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    context = plant.CreateDefaultContext()
    best = (np.inf, np.inf)
    # a redundant arm has a family of solutions: the cost draws them to the home posture, and
    # the one nearest to it among the given seeds' solutions is returned
    redundant = n > 6
    home = home_positions(plant, config)
    solved = []
    for i, seed in enumerate(seeds):
        if solved and i >= num_given:
            break
        target = home if redundant else seed
        seed_cost.evaluator().UpdateCoefficients(
            2e-3 * np.eye(n), -2e-3 * target, 1e-3 * target @ target
        )
        result = Solve(prog, seed)
        q_sol = _polish(plant, context, camera_frame, X_WC, result.GetSolution(q))
        q_sol = np.clip(q_sol, lower, upper)
        plant.SetPositions(context, q_sol)
        X_reached = plant.CalcRelativeTransform(context, world, camera_frame).GetAsMatrix4()
        dp, dr = camera_pose_residual(X_WC, X_reached)
        if dp <= config.ik_position_tolerance and dr <= config.ik_rotation_tolerance:
            _log.debug("camera IK solved from seed %s: residual %.2e m, %.2e rad", seed, dp, dr)
            if not redundant:
                return q_sol
            solved.append(q_sol)
        if dp + dr < sum(best):
            best = (dp, dr)
    if solved:
        return min(solved, key=lambda q_s: float(np.linalg.norm(q_s - home)))
    raise UnreachableError(
        f"the arm cannot reach the camera pose X_WC_initial={np.round(X_WC, 6).tolist()}: "
        f"best IK residual {best[0]:.3g} m, {best[1]:.3g} rad (tolerance "
        f"{config.ik_position_tolerance:g} m, {config.ik_rotation_tolerance:g} rad)"
    )


def _reaches_path(plant, camera_frame, X_WC_path, config, max_step: float = 1.0) -> bool:
    """Whether IK solves every pose, each seeded by the previous one, without branch jumps."""
    q_prev = None
    for X_WC in X_WC_path:
        seeds = None if q_prev is None else q_prev[None]
        try:
            q = solve_camera_ik(
                plant, camera_frame, X_WC, dataclasses.replace(config, ik_seeds=seeds)
            )
        except UnreachableError:
            return False
        if q_prev is not None and np.max(np.abs(q - q_prev)) > max_step:
            return False
        q_prev = q
    return True


def table_top_z(config: ArmConfig) -> float:
    """The height [m] of the table top the arm stands on, in the world.

    Parameters
    ----------
    config : ArmConfig
        The arm (its ``checks.table_top_z``, else its base frame's ``z = 0`` plane).

    Returns
    -------
    float
    """
    z = config.checks.table_top_z
    return float(config.X_WB[2, 3]) if z is None else float(z)


def place_target(X_OC_list: list[np.ndarray], config: ArmConfig, *, samples: int = 3) -> np.ndarray:
    """A target pose ``X_WO`` in the world from which the arm reaches every camera pose.

    The target plane lies horizontally, facing up (``z_O = -z_W``, the camera looks down at
    it). Candidates put the centroid of the camera positions at distances 0.45, 0.3, 0.6 m in
    front of the base and heights 0.3, 0.05, 0.55 m above it, with the target turned by
    0, 90, 180, 270 deg about the vertical; a candidate that would put the target below the
    table top (:func:`table_top_z`: the arm stands on the table) is lifted onto it. The
    first candidate for which every pose of
    ``X_OC_list`` and ``samples`` interpolated poses between consecutive ones
    (straight line, geodesic rotation) have IK solutions on one branch (each seeded by the
    previous, no joint jumping more than 1 rad) is returned.

    Parameters
    ----------
    X_OC_list : camera poses in the object frame (e.g. initial and desired), each (4, 4).
    config : ArmConfig (base pose ``X_WB``, camera offset, IK settings).
    samples : interpolated poses checked between consecutive poses.

    Returns
    -------
    (4, 4) X_WO.

    Raises
    ------
    UnreachableError
        If no candidate works (e.g. camera poses farther apart than the arm's reach).
    """
    plant, camera_frame = make_control_plant(config)
    X_OC_list = [validate_pose(X, "X_OC") for X in X_OC_list]
    path = [X_OC_list[0]]
    for X_a, X_b in zip(X_OC_list[:-1], X_OC_list[1:], strict=True):
        u, th = axis_angle_from_rotation(X_a[:3, :3].T @ X_b[:3, :3])
        for s in np.linspace(0.0, 1.0, samples + 2)[1:]:
            R = X_a[:3, :3] @ rotation_from_axis_angle(u, s * th)
            path.append(pose(R, (1 - s) * X_a[:3, 3] + s * X_b[:3, 3]))
    p_OC = np.array([X[:3, 3] for X in path])
    span = float(np.max(np.linalg.norm(p_OC[:, None] - p_OC[None], axis=-1)))
    if span > 1.6:  # beyond any placement: the arm's reach is about 0.85 m from the shoulder
        raise UnreachableError(f"camera poses {span:.2f} m apart: no target placement for the arm")
    quick = dataclasses.replace(config, ik_num_random_seeds=4)
    z_table = table_top_z(config)
    for r, z in [(0.45, 0.3), (0.3, 0.05), (0.6, 0.3), (0.45, 0.55), (0.3, 0.3), (0.6, 0.05)]:
        for yaw in (0.0, np.pi / 2, np.pi, -np.pi / 2):
            R_WO = rotation_z(yaw) @ rotation_x(np.pi)
            p_WO = config.X_WB[:3, :3] @ [r, 0.0, z] + config.X_WB[:3, 3] - R_WO @ p_OC.mean(0)
            p_WO[2] = max(p_WO[2], z_table)  # not inside the table: on it
            X_WO = pose(R_WO, p_WO)
            if _reaches_path(plant, camera_frame, [X_WO @ X for X in path], quick):
                return X_WO
    raise UnreachableError("no target placement lets the arm reach every camera pose")
