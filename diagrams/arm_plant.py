"""Camera plant "6-joint arm": a simulated industrial arm carrying the camera on its flange.

Same contract as the free-flying camera plant (:mod:`diagrams.camera_plants`): input
``V_WC_C``, outputs ``X_WC`` and ``X_WC_vector``, plus ``q`` and ``v`` for the metrics. Inside:

* a discrete ``MultibodyPlant`` (with ``SceneGraph``, gravity on) of ``vsdrake/models/arm6.urdf``
  (UR5e-like) whose joint actuators are Drake's implicit PD controllers
  (``PdControllerGains``) tracking a desired joint state, with gravity compensation
  (``InverseDynamics`` in gravity-compensation mode) as feed-forward torque;
* :class:`CameraTwistToJointCommand`, a resolved-rate differential IK that turns the camera's
  body twist into that desired joint state with Drake's ``DoDifferentialInverseKinematics``
  (joint position and speed limits respected);
* :class:`CameraPoseFromState`, forward kinematics of the camera frame C on the flange.

Signal flow::

    V_WC_C -> CameraTwistToJointCommand -> desired_state -> plant (PD) -> state -+-> X_WC
                                                        gravity comp. <-+        +-> q, v

No output depends directly on ``V_WC_C`` (the twist acts through discrete state), so the
plant closes a loop with the IBVS controller without an algebraic loop.
:func:`arm_task_setup` gives the runner a factory and a target placement for a task.
"""

from __future__ import annotations

import functools
import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatVisualizer
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsParameters,
    DifferentialInverseKinematicsStatus,
    DoDifferentialInverseKinematics,
)
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import Frame, JointActuatorIndex, PdControllerGains
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    DiagramBuilder,
    LeafSystem,
)
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer

from diagrams.arm_model import (
    ARM_NUM_JOINTS,
    ArmConfig,
    UnreachableError,
    add_arm,
    joint_velocity_bounds,
    limit_acceleration,
    make_control_plant,
    place_target,
    solve_camera_ik,
    twist_body_to_world,
)
from vsdrake.math.se3 import quaternion_from_rotation

__all__ = [
    "ArmConfig",
    "UnreachableError",
    "CameraTwistToJointCommand",
    "CameraPoseFromState",
    "make_arm_camera_plant",
    "arm_task_setup",
]

_log = logging.getLogger(__name__)


class CameraTwistToJointCommand(LeafSystem):
    """Resolved-rate differential IK: camera body twist -> desired joint state (discrete).

    Every ``period`` seconds (at ``t_k = k period``) it samples ``V_WC_C`` and

    1. re-expresses it in the world at the commanded joint positions ``q_k``,
       ``V_WC_W = [R_WC w; R_WC v]`` (:func:`~diagrams.arm_model.twist_body_to_world`; this
       overload of ``DoDifferentialInverseKinematics`` wants the world-frame spatial velocity);
    2. solves Drake's ``DoDifferentialInverseKinematics`` QP for the joint velocities:
       ``J_WC v = alpha V_WC_W`` with ``0 <= alpha <= 1`` (the direction is kept, the speed
       scaled down when a limit binds), ``q_min <= q_k + v period <= q_max`` and
       ``v_lower <= v <= v_upper`` from :func:`diagrams.arm_model.joint_velocity_bounds` (speed
       limits, and braking room before the position limits);
    3. limits the change from the previous command to ``a_max period``
       (:func:`~diagrams.arm_model.limit_acceleration`), a linear blend between the old and new
       twist.

    The discrete state is ``[q_k, v_k, t_k]`` (13). The reference is the exact integral of the
    held command, the ramp ``q_d(t) = q_k + v_k (t - t_k)``, ``v_d = v_k``, so the PD sees a
    continuous reference; ``desired_state = [q_d; v_d]`` depends on the state and time only. A
    zero twist skips the QP (``v = 0`` up to the deceleration from a previous motion).

    .. pydrake_system::

        name: CameraTwistToJointCommand
        input_ports:
        - V_WC_C
        output_ports:
        - desired_state

    Parameters
    ----------
    plant : finalized MultibodyPlant of the arm (the controller's model); only the arm's 6
        joints may be in it (``num_positions == 6``).
    camera_frame : the camera frame C of ``plant``.
    q_initial : (6,) initial joint positions [rad].
    period : float, update period [s].
    velocity_limits : (6,) symmetric joint speed limits [rad/s].
    acceleration_limits : (6,) symmetric joint acceleration limits [rad/s^2].
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        camera_frame: Frame,
        q_initial: np.ndarray,
        period: float,
        velocity_limits: np.ndarray,
        acceleration_limits: np.ndarray,
    ):
        super().__init__()
        n = plant.num_positions()
        if n != ARM_NUM_JOINTS or plant.num_velocities() != n:
            raise ValueError(f"expected a {ARM_NUM_JOINTS}-joint arm plant, got {n} positions")
        self._plant = plant
        self._frame = camera_frame
        self._context = plant.CreateDefaultContext()  # scratch kinematics context
        self._period = float(period)
        self._n = n
        p = DifferentialInverseKinematicsParameters(n, n)
        p.set_time_step(self._period)
        self._q_lower = plant.GetPositionLowerLimits()
        self._q_upper = plant.GetPositionUpperLimits()
        p.set_joint_position_limits((self._q_lower, self._q_upper))
        self._v_max = np.asarray(velocity_limits, dtype=float).reshape(n)
        self._a_max = np.asarray(acceleration_limits, dtype=float).reshape(n)
        self._params = p
        self._last_status = DifferentialInverseKinematicsStatus.kSolutionFound

        self.DeclareVectorInputPort("V_WC_C", 6)
        x0 = np.concatenate([np.asarray(q_initial, dtype=float), np.zeros(n), [0.0]])
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "desired_state",
            2 * n,
            self._calc_desired_state,
            prerequisites_of_calc={self.time_ticket(), self.discrete_state_ticket(self._state)},
        )

    def _update(self, context, discrete_state) -> None:
        n = self._n
        x = context.get_discrete_state(self._state).get_value()
        q_prev, v_prev, t_prev = x[:n], x[n : 2 * n], x[2 * n]
        t = context.get_time()
        q = np.clip(q_prev + v_prev * (t - t_prev), self._q_lower, self._q_upper)
        V_WC_C = self.get_input_port(0).Eval(context)
        lower, upper = joint_velocity_bounds(
            q, self._q_lower, self._q_upper, self._v_max, self._a_max, self._period
        )
        v = self._solve(q, v_prev, V_WC_C, lower, upper) if np.any(V_WC_C) else np.zeros(n)
        v = np.clip(limit_acceleration(v_prev, v, self._a_max, self._period), lower, upper)
        discrete_state.get_mutable_vector(self._state).set_value(np.concatenate([q, v, [t]]))

    def _solve(self, q, v_prev, V_WC_C, v_lower, v_upper) -> np.ndarray:
        plant, ctx = self._plant, self._context
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v_prev)
        R_WC = plant.CalcRelativeTransform(ctx, plant.world_frame(), self._frame).rotation()
        V_WC_W = twist_body_to_world(R_WC.matrix(), V_WC_C)
        self._params.set_joint_velocity_limits((v_lower, v_upper))
        result = DoDifferentialInverseKinematics(plant, ctx, V_WC_W, self._frame, self._params)
        if result.status != self._last_status:  # log changes only (e.g. stuck at a limit)
            level = logging.WARNING if result.joint_velocities is None else logging.INFO
            _log.log(level, "differential IK status: %s at q=%s", result.status, q)
            self._last_status = result.status
        if result.joint_velocities is None:
            return np.zeros(self._n)
        return np.asarray(result.joint_velocities).reshape(self._n)

    def _calc_desired_state(self, context, output: BasicVector) -> None:
        n = self._n
        x = context.get_discrete_state(self._state).get_value()
        q, v, t_k = x[:n], x[n : 2 * n], x[2 * n]
        output.SetFromVector(np.concatenate([q + v * (context.get_time() - t_k), v]))


class CameraPoseFromState(LeafSystem):
    """Camera pose from the arm state (forward kinematics of the camera frame C).

    .. pydrake_system::

        name: CameraPoseFromState
        input_ports:
        - state
        output_ports:
        - X_WC
        - X_WC_vector

    ``state`` is the arm state ``[q; v]`` (12); ``X_WC`` a ``RigidTransform``;
    ``X_WC_vector`` = ``[qw, qx, qy, qz, x, y, z]`` with ``qw >= 0``.

    Parameters
    ----------
    plant : finalized MultibodyPlant of the arm (the simulated one: the true camera pose).
    camera_frame : the camera frame C of ``plant``.
    """

    def __init__(self, plant: MultibodyPlant, camera_frame: Frame):
        super().__init__()
        self._plant = plant
        self._frame = camera_frame
        self._context = plant.CreateDefaultContext()  # scratch kinematics context
        nx = plant.num_multibody_states()
        self.DeclareVectorInputPort("state", nx)
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()), self._calc_X_WC
        )
        self.DeclareVectorOutputPort("X_WC_vector", 7, self._calc_X_WC_vector)

    def _pose(self, context) -> RigidTransform:
        q = self.get_input_port(0).Eval(context)[: self._plant.num_positions()]
        self._plant.SetPositions(self._context, q)
        return self._plant.CalcRelativeTransform(
            self._context, self._plant.world_frame(), self._frame
        )

    def _calc_X_WC(self, context, output: AbstractValue) -> None:
        output.set_value(self._pose(context))

    def _calc_X_WC_vector(self, context, output: BasicVector) -> None:
        X = self._pose(context)
        output.SetFromVector(
            np.concatenate([quaternion_from_rotation(X.rotation().matrix()), X.translation()])
        )


def make_arm_camera_plant(
    X_WC_initial: np.ndarray,
    *,
    config: ArmConfig | None = None,
    meshcat: Meshcat | None = None,
    render=None,
) -> Diagram:
    """Build the arm camera plant; its default context starts with the camera at ``X_WC_initial``.

    .. pydrake_system::

        name: arm_camera_plant
        input_ports:
        - V_WC_C
        output_ports:
        - X_WC
        - X_WC_vector
        - q
        - v

    Ports: ``V_WC_C`` (6) the commanded camera body twist ``[wx, wy, wz, vx, vy, vz]`` in C
    [rad/s, m/s], sampled every ``config.diffik_period``; ``X_WC`` (abstract
    ``RigidTransform``) and ``X_WC_vector`` (7, ``[qw, qx, qy, qz, x, y, z]``) the true camera
    pose; ``q``, ``v`` (6 each) the measured joint positions [rad] and velocities [rad/s].

    Parameters
    ----------
    X_WC_initial : (4, 4) initial camera pose in the world.
    config : ArmConfig or None (defaults).
    meshcat : pydrake.geometry.Meshcat or None
        If given, a ``MeshcatVisualizer`` of the arm is added inside the diagram.
    render : :class:`diagrams.rendered_camera.RenderedCameraSpec` or None
        If given, the target board is drawn in the plant's SceneGraph and an ``RgbdSensor``
        (``RenderEngineVtk``) is attached to the camera frame C on the flange; the diagram then
        also exports ``color_image`` (abstract ``ImageRgba8U``), the other ports unchanged.

    Returns
    -------
    Diagram (named ``arm_camera_plant``). Subsystems of interest: ``plant``, ``scene_graph``,
    ``diffik`` (:class:`CameraTwistToJointCommand`, its ``desired_state`` is the joint
    command).

    Raises
    ------
    UnreachableError
        If no joint configuration within the joint limits puts the camera at ``X_WC_initial``
        (Drake ``InverseKinematics`` from several seeds, see
        :func:`~diagrams.arm_model.solve_camera_ik`).
    """
    config = config or ArmConfig()
    control_plant, control_camera = make_control_plant(config)
    q0 = solve_camera_ik(control_plant, control_camera, X_WC_initial, config)

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=config.time_step), builder
    )
    model, camera_frame = add_arm(plant, config)
    actuators = [
        plant.get_mutable_joint_actuator(JointActuatorIndex(i)) for i in range(ARM_NUM_JOINTS)
    ]
    for actuator, kp, kd in zip(actuators, config.kp, config.kd, strict=True):
        actuator.set_controller_gains(PdControllerGains(p=kp, d=kd))
    plant.Finalize()
    # The gains are indexed like q: actuator i must drive the i-th generalized velocity.
    if [a.joint().velocity_start() for a in actuators] != list(range(ARM_NUM_JOINTS)):
        raise RuntimeError("arm6.urdf: actuators are not in joint order")
    plant.SetDefaultPositions(model, q0)

    vmax = config.joint_velocity_limits
    if vmax is None:
        vmax = control_plant.GetVelocityUpperLimits()
    diffik = builder.AddNamedSystem(
        "diffik",
        CameraTwistToJointCommand(
            control_plant,
            control_camera,
            q0,
            config.diffik_period,
            vmax,
            config.joint_acceleration_limits,
        ),
    )
    builder.Connect(diffik.get_output_port(), plant.get_desired_state_input_port(model))
    if config.gravity_compensation:
        gravity = builder.AddNamedSystem(
            "gravity_compensation",
            InverseDynamics(
                control_plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation
            ),
        )
        builder.Connect(
            plant.get_state_output_port(model), gravity.get_input_port_estimated_state()
        )
        feedforward = gravity.get_output_port_generalized_force()
    else:
        feedforward = builder.AddSystem(
            ConstantVectorSource(np.zeros(ARM_NUM_JOINTS))
        ).get_output_port()
    builder.Connect(feedforward, plant.get_actuation_input_port(model))

    pose = builder.AddNamedSystem("camera_pose", CameraPoseFromState(plant, camera_frame))
    builder.Connect(plant.get_state_output_port(model), pose.get_input_port())
    split = builder.AddNamedSystem("state_split", Demultiplexer([ARM_NUM_JOINTS] * 2))
    builder.Connect(plant.get_state_output_port(model), split.get_input_port())

    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    if render is not None:
        from diagrams.rendered_camera import add_renderer, check_rendering, make_rgbd_sensor
        from diagrams.target_geometry import add_target_geometry

        check_rendering()
        add_renderer(scene_graph)
        add_target_geometry(scene_graph, render.points_O, render.X_WO, render.board)
        body_frame = plant.GetBodyFrameIdOrThrow(camera_frame.body().index())
        sensor = builder.AddNamedSystem(
            "rgbd_sensor",
            make_rgbd_sensor(body_frame, camera_frame.GetFixedPoseInBodyFrame(), render),
        )
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        builder.ExportOutput(sensor.color_image_output_port(), "color_image")

    builder.ExportInput(diffik.get_input_port(), "V_WC_C")
    builder.ExportOutput(pose.GetOutputPort("X_WC"), "X_WC")
    builder.ExportOutput(pose.GetOutputPort("X_WC_vector"), "X_WC_vector")
    builder.ExportOutput(split.get_output_port(0), "q")
    builder.ExportOutput(split.get_output_port(1), "v")
    diagram = builder.Build()
    diagram.set_name("arm_camera_plant")
    return diagram


def arm_task_setup(
    task,
    config: ArmConfig | None = None,
    *,
    meshcat: Meshcat | None = None,
    path_O: list[np.ndarray] | None = None,
):
    """Camera-plant factory and target pose for running ``task`` with the arm.

    Parameters
    ----------
    task : :class:`vsdrake.tasks.model.Task`; its ``X_WO`` is used if given, otherwise the target
        is placed by :func:`diagrams.arm_model.place_target` so that the arm reaches the initial and
        desired camera poses and the straight path between them.
    config : ArmConfig or None (defaults).
    meshcat : if given, the plants the factory builds draw the arm into it
        (``MeshcatVisualizer``; see :mod:`diagrams.replay`).
    path_O : camera poses ``X_OC`` (4, 4) the camera passes through between the initial and
        desired poses, e.g. samples of the planned path; the default target placement makes
        the arm reach them too (without them: the straight path). Unused if ``task.X_WO``.

    Returns
    -------
    factory : ``factory(X_WC_initial) -> Diagram`` (:func:`make_arm_camera_plant` with
        ``config`` and ``meshcat``; picklable without a ``meshcat``).
    X_WO : (4, 4) target pose in the world.
    """
    config = config or ArmConfig()
    X_WO = task.X_WO
    if X_WO is None:
        try:
            poses = [task.X_OC_initial, *(path_O or []), task.X_OC_desired]
            X_WO = place_target(poses, config, samples=3 if path_O is None else 1)
        except UnreachableError as err:
            raise UnreachableError(f"task {task.name!r}: {err}") from None
    factory = functools.partial(make_arm_camera_plant, config=config, meshcat=meshcat)
    return factory, np.asarray(X_WO, float)
