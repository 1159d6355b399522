"""Camera plant "arm": a simulated arm (arm6, panda or a URDF) carrying the camera on its flange.

Same contract as the free-flying camera plant (:mod:`vsdrake.diagrams.camera_plants`): input
``V_WC_C``, outputs ``X_WC`` and ``X_WC_vector``, plus ``q`` and ``v`` for the metrics. Inside:

* a discrete ``MultibodyPlant`` (with ``SceneGraph``, gravity on) of the arm's URDF (default
  ``vsdrake/models/arm6.urdf``, UR5e-like; ``ArmConfig.arm``) whose joint actuators are Drake's
  implicit PD controllers
  (``PdControllerGains``) tracking a desired joint state, with gravity compensation
  (``InverseDynamics`` in gravity-compensation mode) as feed-forward torque;
* :class:`~vsdrake.diagrams.arm_systems.CameraTwistToJointCommand`, a resolved-rate differential IK
  that turns the camera's body twist into that desired joint state with Drake's
  ``DoDifferentialInverseKinematics`` (joint position, speed and acceleration limits respected);
* :class:`~vsdrake.diagrams.arm_systems.CameraPoseFromState`, forward kinematics of the camera
  frame C.

Signal flow::

    V_WC_C -> CameraTwistToJointCommand -> desired_state -> plant (PD) -> state -+-> X_WC
                                                        gravity comp. <-+        +-> q, v

No output depends directly on ``V_WC_C`` (the twist acts through discrete state), so the
plant closes a loop with the IBVS controller without an algebraic loop. The simulation does
not model contact: every collision pair of the plant's ``SceneGraph`` is filtered (collision
geometry serves the up-front clearance checks of :mod:`vsdrake.diagrams.arm_feasibility`).
:func:`arm_task_setup` gives a task's set-up (:func:`vsdrake.setup.prepare.prepare_task`) a
factory, a target placement and, with the up-front checks, the candidate path the arm can follow.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Iterable
from typing import NamedTuple

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Meshcat, MeshcatVisualizer
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import BodyIndex, PdControllerGains
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, MatrixGain
from vsdrake.diagrams.arm_model import (
    ArmConfig,
    UnreachableError,
    add_arm,
    arm_limits,
    home_positions,
    make_control_plant,
    place_target,
    solve_camera_ik,
)
from vsdrake.diagrams.arm_systems import CameraPoseFromState, CameraTwistToJointCommand

__all__ = [
    "ArmConfig",
    "UnreachableError",
    "CameraTwistToJointCommand",
    "CameraPoseFromState",
    "make_arm_camera_plant",
    "arm_target_pose",
    "arm_task_setup",
    "ArmTaskSetup",
    "pd_gains",
]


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
    pose; ``q``, ``v`` (n each, the arm's joints) the measured joint positions [rad] and
    velocities [rad/s].

    Parameters
    ----------
    X_WC_initial : (4, 4) initial camera pose in the world.
    config : ArmConfig or None (defaults).
    meshcat : pydrake.geometry.Meshcat or None
        If given, a ``MeshcatVisualizer`` of the arm is added inside the diagram.
    render : :class:`vsdrake.diagrams.rendered_camera.RenderedCameraSpec` or None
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
        :func:`~vsdrake.diagrams.arm_model.solve_camera_ik`).
    """
    config = config or ArmConfig()
    control_plant, control_camera = make_control_plant(config)
    q0 = solve_camera_ik(control_plant, control_camera, X_WC_initial, config)
    n = control_plant.num_positions()

    builder = DiagramBuilder()
    plant, scene_graph, model, camera_frame, joint_of = _add_arm_plant(
        builder, control_plant, q0, config)

    diffik = _add_diffik(builder, control_plant, control_camera, q0, config)
    _connect_actuation(builder, plant, model, control_plant, diffik, joint_of,
                       config.gravity_compensation)
    pose, split = _add_state_outputs(builder, plant, model, camera_frame, n)

    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    if render is not None:
        _add_flange_camera(builder, plant, scene_graph, camera_frame, render)

    _export_ports(builder, diffik, pose, split)
    diagram = builder.Build()
    diagram.set_name("arm_camera_plant")
    return diagram


def _add_arm_plant(builder, control_plant, q0: np.ndarray, config: ArmConfig):
    """The arm's ``MultibodyPlant`` and ``SceneGraph`` in ``builder``, its joints' PD gains
    set, finalised, collisions filtered, at ``q0``; ``(plant, scene_graph, model,
    camera_frame, joint_of)`` (actuator a drives generalized velocity ``joint_of[a]``)."""
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=config.time_step), builder
    )
    model, camera_frame = add_arm(plant, config)
    actuators = [plant.get_joint_actuator(a) for a in plant.GetJointActuatorIndices()
                 if plant.get_joint_actuator(a).model_instance() == model]
    kp, kd = pd_gains(control_plant, q0, config)
    # actuator a drives generalized velocity joint_of[a] (arm6: the identity); the control
    # plant, finalized, has the same joints
    joint_of = [control_plant.GetJointByName(a.joint().name()).velocity_start()
                for a in actuators]
    for actuator, j in zip(actuators, joint_of, strict=True):
        actuator.set_controller_gains(PdControllerGains(p=kp[j], d=kd[j]))
    plant.Finalize()
    _filter_all_collisions(plant, scene_graph)
    plant.SetDefaultPositions(model, q0)
    return plant, scene_graph, model, camera_frame, joint_of


def _add_diffik(builder, control_plant, control_camera, q0: np.ndarray, config: ArmConfig):
    """The differential IK ``diffik`` in ``builder``: the camera twist to the joint command,
    within the arm's velocity and acceleration limits, from ``q0`` (a redundant arm's null
    space drawn to the home posture)."""
    limits = arm_limits(control_plant, config)
    n = control_plant.num_positions()
    return builder.AddNamedSystem(
        "diffik",
        CameraTwistToJointCommand(
            control_plant,
            control_camera,
            q0,
            config.diffik_period,
            limits.velocity,
            limits.acceleration,
            home_positions(control_plant, config),
            config.joint_centering_gain if n > 6 else 0.0,
        ),
    )


def _add_state_outputs(builder, plant, model, camera_frame, n: int):
    """``(camera_pose, state_split)`` in ``builder``: the camera pose and the ``n`` joint
    positions and velocities from the arm's state."""
    pose = builder.AddNamedSystem("camera_pose", CameraPoseFromState(plant, camera_frame))
    builder.Connect(plant.get_state_output_port(model), pose.get_input_port())
    split = builder.AddNamedSystem("state_split", Demultiplexer([n] * 2))
    builder.Connect(plant.get_state_output_port(model), split.get_input_port())
    return pose, split


def _export_ports(builder, diffik, pose, split) -> None:
    """The diagram's ports: input ``V_WC_C``; outputs ``X_WC``, ``X_WC_vector``, ``q``,
    ``v`` (after ``color_image``, if the flange camera exported it)."""
    builder.ExportInput(diffik.get_input_port(), "V_WC_C")
    builder.ExportOutput(pose.GetOutputPort("X_WC"), "X_WC")
    builder.ExportOutput(pose.GetOutputPort("X_WC_vector"), "X_WC_vector")
    builder.ExportOutput(split.get_output_port(0), "q")
    builder.ExportOutput(split.get_output_port(1), "v")


def _add_flange_camera(builder, plant, scene_graph, camera_frame, render) -> None:
    """The target board in the scene and an ``RgbdSensor`` on the camera frame C (a
    ``RenderEngineVtk``); exports ``color_image``."""
    from vsdrake.diagrams.rendered_camera import (
        add_renderer,
        add_spec_geometry,
        check_rendering,
        make_rgbd_sensor,
    )

    check_rendering()
    add_renderer(scene_graph)
    add_spec_geometry(scene_graph, render)
    body_frame = plant.GetBodyFrameIdOrThrow(camera_frame.body().index())
    sensor = builder.AddNamedSystem(
        "rgbd_sensor",
        make_rgbd_sensor(body_frame, camera_frame.GetFixedPoseInBodyFrame(), render),
    )
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    builder.ExportOutput(sensor.color_image_output_port(), "color_image")


def _connect_actuation(builder, plant, model, control_plant, diffik, joint_of: list[int],
                       gravity_compensation: bool) -> None:
    """Joint command -> the PD actuators' desired state, gravity torques -> actuation; with a
    permutation (MatrixGain) only for URDFs whose actuators are not in joint order."""
    n = len(joint_of)
    to_actuators = None if joint_of == list(range(n)) else np.eye(n)[joint_of]
    command = diffik.get_output_port()
    if to_actuators is not None:
        perm = builder.AddSystem(MatrixGain(np.kron(np.eye(2), to_actuators)))
        builder.Connect(command, perm.get_input_port())
        command = perm.get_output_port()
    builder.Connect(command, plant.get_desired_state_input_port(model))
    if gravity_compensation:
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
        if to_actuators is not None:
            perm = builder.AddSystem(MatrixGain(to_actuators))
            builder.Connect(feedforward, perm.get_input_port())
            feedforward = perm.get_output_port()
    else:
        feedforward = builder.AddSystem(ConstantVectorSource(np.zeros(n))).get_output_port()
    builder.Connect(feedforward, plant.get_actuation_input_port(model))


#: Natural frequency [rad/s] and damping ratio of the PD gains of arms without tuned gains.
PD_NATURAL_FREQUENCY, PD_DAMPING_RATIO = 80.0, 1.0


def pd_gains(control_plant, q0: np.ndarray, config: ArmConfig) -> tuple[np.ndarray, np.ndarray]:
    """The joint PD gains of the arm's actuators.

    Parameters
    ----------
    control_plant : MultibodyPlant
        The arm's :func:`~vsdrake.diagrams.arm_model.make_control_plant` plant.
    q0 : numpy.ndarray
        (n,) the initial joint positions [rad].
    config : ArmConfig
        The arm's configuration (its ``kp``, ``kd``).

    Returns
    -------
    kp : numpy.ndarray
        (n,) [N m / rad]: ``config.kp`` if given, else ``M_ii w^2`` from the diagonal of the
        mass matrix at ``q0`` (:data:`PD_NATURAL_FREQUENCY`, :data:`PD_DAMPING_RATIO`).
    kd : numpy.ndarray
        (n,) [N m s / rad]: ``config.kd`` if given, else ``2 zeta w M_ii``.

    Raises
    ------
    ValueError
        If given gains do not have one value per joint.
    """
    n = control_plant.num_positions()
    if config.kp is not None:
        if config.kp.size != n or config.kd.size != n:
            raise ValueError(f"ArmConfig: kp and kd need {n} values (arm {config.arm.name!r}), "
                             f"got {config.kp.size} and {config.kd.size}")
        return config.kp, config.kd
    context = control_plant.CreateDefaultContext()
    control_plant.SetPositions(context, q0)
    m = np.diag(control_plant.CalcMassMatrix(context))
    w, zeta = PD_NATURAL_FREQUENCY, PD_DAMPING_RATIO
    return m * w**2, 2.0 * zeta * w * m


def _filter_all_collisions(plant, scene_graph) -> None:
    """The simulation does not model contact: exclude every pair of the plant's geometries."""
    ids = [g for b in range(plant.num_bodies())
           for g in plant.GetCollisionGeometriesForBody(plant.get_body(BodyIndex(b)))]
    if ids:
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(GeometrySet(ids)))


class ArmTaskSetup(NamedTuple):
    """What :func:`arm_task_setup` gives the set-up of an arm task.

    Attributes
    ----------
    factory : ``factory(X_WC_initial) -> Diagram`` (:func:`make_arm_camera_plant`).
    X_WO : (4, 4) target pose in the world.
    path : the first candidate path the arm can follow, as given in ``candidates`` (its
        first element, e.g. a :class:`~vsdrake.setup.arm_paths.PathChoice`), or None.
    check : the :class:`~vsdrake.diagrams.arm_feasibility.ArmTaskCheck`, or None (no checks).
    """

    factory: Callable
    X_WO: np.ndarray
    path: object = None
    check: object = None


def arm_target_pose(task, config: ArmConfig | None = None, *,
                    path_O: list[np.ndarray] | None = None) -> np.ndarray:
    """The target pose ``X_WO`` of ``task`` in the arm's world: the task's ``X_WO``, or a
    placement from which the arm reaches the camera's poses.

    Parameters
    ----------
    task : vsdrake.tasks.model.Task
        The task; its ``X_WO`` is used if given, otherwise the target is placed by
        :func:`vsdrake.diagrams.arm_model.place_target` so that the arm reaches the initial
        and desired camera poses and ``path_O`` (without it: the straight path between them).
    config : ArmConfig or None
        The arm (None: the defaults, arm6).
    path_O : list of numpy.ndarray or None
        (4, 4) camera poses ``X_OC`` the camera passes through between the initial and the
        desired pose, e.g. samples of the planned path (set-up: ground truth is fine).

    Returns
    -------
    numpy.ndarray
        (4, 4) ``X_WO``.

    Raises
    ------
    UnreachableError
        No placement works (the message names the task).
    """
    if task.X_WO is not None:
        return np.asarray(task.X_WO, float)
    config = config or ArmConfig()
    try:
        poses = [task.X_OC_initial, *(path_O or []), task.X_OC_desired]
        return place_target(poses, config, samples=3 if path_O is None else 1)
    except UnreachableError as err:
        raise UnreachableError(f"task {task.name!r}: {err}") from None


def arm_task_setup(
    task,
    config: ArmConfig | None = None,
    *,
    meshcat: Meshcat | None = None,
    path_O: list[np.ndarray] | None = None,
    points_O: np.ndarray | None = None,
    candidates: Iterable | None = None,
) -> ArmTaskSetup:
    """Camera-plant factory and target pose for running ``task`` with the arm, and the arm's
    up-front checks.

    Parameters
    ----------
    task : vsdrake.tasks.model.Task
        The task; its ``X_WO`` is used if given, otherwise the target is placed
        (:func:`arm_target_pose`).
    config : ArmConfig or None
        The arm (None: the defaults, arm6).
    meshcat : pydrake.geometry.Meshcat or None
        If given, the plants the factory builds draw the arm into it (``MeshcatVisualizer``;
        see :mod:`vsdrake.diagrams.replay`).
    path_O : list of numpy.ndarray or None
        (4, 4) camera poses ``X_OC`` the camera passes through between the initial and
        desired poses, e.g. samples of the planned path; the target placement makes the arm
        reach them too (without them: the first candidate's, else the straight path). Unused
        if ``task.X_WO``.
    points_O : numpy.ndarray or None
        (N, 3) the target's points (the target board of the clearance checks).
    candidates : iterable or None
        None (no checks), or an iterable (may be lazy) of ``(key, poses X_OC, times)``, the
        camera paths the run may take in order of preference (see
        :func:`vsdrake.setup.arm_paths.arm_path_candidates`; empty: the initial and desired
        poses are checked only). The arm must reach both poses and follow one candidate
        (:func:`vsdrake.diagrams.arm_feasibility.check_arm_task`: reach, joint limits,
        singularity, clearance); the first that passes is returned as ``path``.

    Returns
    -------
    ArmTaskSetup
        ``(factory, X_WO, path, check)``; ``factory`` is picklable without a ``meshcat``.

    Raises
    ------
    UnreachableError
        No target placement works; or, with ``candidates``, an
        :class:`~vsdrake.diagrams.arm_feasibility.ArmRefusal` (a subclass) naming the task, the
        pose or path sample and why.
    """
    from vsdrake.diagrams.arm_feasibility import ArmModel, ArmRefusal, ArmScene, check_arm_task

    config = config or ArmConfig()
    pending = iter(candidates) if candidates is not None else None
    first = next(pending, None) if pending is not None else None
    if task.X_WO is None and path_O is None and first is not None:
        inner = first[1][1:-1]
        path_O = inner[:: max(1, int(np.ceil(len(inner) / 12)))]
    X_WO = arm_target_pose(task, config, path_O=path_O)
    factory = functools.partial(make_arm_camera_plant, config=config, meshcat=meshcat)
    if pending is None:
        return ArmTaskSetup(factory, X_WO)
    arm = ArmModel(config, ArmScene(X_WO, points_O))
    paths = (
        (key, [X_WO @ X for X in poses], t)
        for key, poses, t in itertools.chain([] if first is None else [first], pending)
    )
    try:
        check = check_arm_task(arm, X_WO @ task.X_OC_initial, X_WO @ task.X_OC_desired, paths)
    except ArmRefusal as err:
        raise ArmRefusal(f"task {task.name!r}: refused before moving: {err}", err.kind,
                         err.where, on_path=err.on_path, details=err.details) from None
    return ArmTaskSetup(factory, X_WO, check.label, check)
