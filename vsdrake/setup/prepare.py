"""One set-up step per task: :func:`prepare_task` computes a :class:`PreparedTask` once, and
:func:`build_loop` wires the closed loop of one or several prepared tasks.

Preparing a task, in order:

1. the controller settings (:func:`~vsdrake.setup.settings.controller_for`: the task's
   noise level);
2. the scenario as the run's camera sees it (:func:`~vsdrake.tasks.scenario.scenario_from_task`
   with the believed K, the noise, the task's seed, the still images);
3. with the arm, the run's arm (:func:`~vsdrake.setup.arm.arm_config_for`: the task file's
   ``arm`` section, the ``--arm`` options on top) and, for a task without ``X_WO``, the
   target placed where the arm reaches the camera's poses along the plan of the task's true,
   noise-free images (a set-up decision: ground truth is fine);
4. with the rendered camera, its spec (the disc board fitted to the task's views,
   :func:`~vsdrake.setup.disc_board.fitted_board`) and factory, and the planning images
   rendered and detected (teach by showing, :func:`~vsdrake.setup.rendered.render_measurements`);
5. the plan and the homography decomposition from the scenario's images
   (:func:`~vsdrake.setup.planning.plan_scenario`), or for classical IBVS the decomposition
   only (:func:`~vsdrake.setup.planning.decompose_scenario`). When the images of step 3 are
   the run's own (pinhole camera, no noise, no calibration error), its plan is the run's plan
   and is not computed again;
6. with the arm, the checks of what it can do, before anything moves
   (:func:`~vsdrake.setup.arm.check_arm_paths`): it must reach the initial and desired
   camera poses and follow one of the candidate paths planned from the run's own images
   (the plan of step 5 first; :mod:`vsdrake.setup.arm_paths`), else the task is refused
   (:class:`~vsdrake.diagrams.arm_feasibility.ArmRefusal`: reach, joint limit, singularity,
   collision, occlusion). When another candidate passes, its plan (made from the same
   images) is the run's plan.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from vsdrake.control.servo import ControllerConfig
from vsdrake.diagrams.camera_plants import CameraPlantFactory, make_free_flying_camera
from vsdrake.diagrams.rendered_camera import RenderedCameraSpec, rendered_camera_factory
from vsdrake.diagrams.servo_loops import ServoLoop, build_classical_ibvs, build_planned_ibvs
from vsdrake.planning.plan import ImagePlan
from vsdrake.setup.config import RunConfig
from vsdrake.setup.disc_board import fitted_board
from vsdrake.setup.planning import decompose_scenario, plan_scenario, planned_path_O
from vsdrake.setup.rendered import render_measurements
from vsdrake.setup.settings import (
    believed_distortion,
    believed_K,
    controller_for,
    task_seed,
)
from vsdrake.tasks import Task, TaskSuite
from vsdrake.tasks.scenario import Scenario, scenario_from_task
from vsdrake.vision.decomposition import HomographyDecomposition

if TYPE_CHECKING:
    from pydrake.geometry import Meshcat

    from vsdrake.diagrams.arm_model import ArmConfig
    from vsdrake.setup.arm_paths import PathChoice
    from vsdrake.systems.frame_recorder import FrameSaving

__all__ = ["PreparedTask", "prepare_task", "measured_scenario", "build_loop"]

#: ``(plan, decomposition)`` of a planned task.
_Plan = tuple[ImagePlan, HomographyDecomposition]


@dataclass(frozen=True)
class PreparedTask:
    """One task made ready to build and simulate, computed once (:func:`prepare_task`).

    Attributes
    ----------
    task : Task
        The task.
    config : RunConfig
        The run's settings it was prepared for.
    controller : ControllerConfig
        The controller settings of the task (its noise level included).
    scenario : Scenario
        The true geometry (target placed in the plant's world) and what the camera saw before
        the motion (synthesised images, or the rendered and detected ones).
    decomposition : HomographyDecomposition
        The homography decomposition the controller's depth model starts from.
    plan : ImagePlan or None
        The image plan (None for classical IBVS).
    plant_factory : CameraPlantFactory
        ``factory(X_WC_initial) -> Diagram``: the free-flying camera, or the arm (with its
        ``RgbdSensor`` for the rendered camera). Picklable.
    camera_factory : callable or None
        ``factory(scenario, period_s) -> System``: the rendered camera, or None (the exact
        pinhole projection).
    render : RenderedCameraSpec or None
        The rendered camera (None with the pinhole camera).
    arm : ArmConfig or None
        The run's arm (None: the free-flying camera).
    arm_path : PathChoice or None
        The candidate path the arm's checks passed (its plan is ``plan``; None: the
        free-flying camera or classical IBVS).
    """

    task: Task
    config: RunConfig
    controller: ControllerConfig
    scenario: Scenario
    decomposition: HomographyDecomposition
    plan: ImagePlan | None
    plant_factory: CameraPlantFactory
    camera_factory: Callable | None = None
    render: RenderedCameraSpec | None = None
    arm: ArmConfig | None = None
    arm_path: PathChoice | None = None

    @property
    def name(self) -> str:
        """The task's name."""
        return self.task.name

    @property
    def X_WO(self) -> np.ndarray:
        """(4, 4) the target pose in the plant's world (the scenario's)."""
        return self.scenario.X_WO

    def plant_factory_drawn_in(self, meshcat: Meshcat) -> CameraPlantFactory:
        """The plant factory whose arm a ``MeshcatVisualizer`` draws into ``meshcat`` (the
        free-flying camera has nothing to draw: its factory as is).

        Parameters
        ----------
        meshcat : pydrake.geometry.Meshcat
            Where the arm is drawn (a replay's, :class:`vsdrake.diagrams.replay.ServoReplay`).

        Returns
        -------
        CameraPlantFactory
        """
        if self.config.plant != "arm":
            return self.plant_factory
        return functools.partial(self.plant_factory, meshcat=meshcat)


def measured_scenario(suite: TaskSuite, task: Task, config: RunConfig,
                      controller: ControllerConfig) -> Scenario:
    """The task's scenario as the run's pinhole camera sees it: the believed K, the noise the
    controller assumes, the task's noise seed, the still images of ``config``.

    Parameters
    ----------
    suite : TaskSuite
        The task file.
    task : Task
        The task (the target at its ``X_WO``, or the identity).
    config : RunConfig
        The run's settings.
    controller : ControllerConfig
        The task's controller settings (:func:`~vsdrake.setup.settings.controller_for`).

    Returns
    -------
    Scenario
    """
    return scenario_from_task(
        suite, task, K_believed=believed_K(suite, task, config),
        noise_std=controller.noise_std, seed=task_seed(config, task),
        desired_image=config.desired_image, still_frames=config.still_frames,
        distortion_believed=believed_distortion(suite, task, config),
    )


def _plan(scenario: Scenario, controller: ControllerConfig, config: RunConfig) -> _Plan:
    return plan_scenario(scenario, controller, duration_s=config.duration_s,
                         policy=config.policy, safety_margin=config.safety_margin)


def _same_views(a: Scenario, b: Scenario) -> bool:
    """Whether two scenarios' cameras saw the same images (so they plan the same)."""
    ma, mb = a.measurements, b.measurements
    arrays = ("K", "p_initial", "p_desired", "p_auxiliary", "image_bounds")
    return (all(np.array_equal(getattr(ma, k), getattr(mb, k)) for k in arrays)
            and ma.pixel_size == mb.pixel_size and ma.feature_radius == mb.feature_radius
            and a.still_noise_std == b.still_noise_std)


def _arm_placement(suite: TaskSuite, task: Task, config: RunConfig,
                   controller: ControllerConfig, arm: ArmConfig):
    """``(X_WO, placement)`` of the arm's target: the task's ``X_WO``, or placed where the arm
    reaches the path of the plan of the true, noise-free images (``placement``: that
    ``(scenario, (plan, decomposition))``, or None)."""
    from vsdrake.diagrams.arm_plant import arm_target_pose

    placement = None
    if task.X_WO is None and config.method == "planned":
        truth = scenario_from_task(suite, task)
        try:
            placement = (truth, _plan(truth, controller, config))
        except ValueError:
            placement = None  # placed along the straight path; the run says why it fails
    path = None if placement is None else planned_path_O(placement[1][0], task, suite.points_O)
    return arm_target_pose(task, arm, path_O=path), placement


def _placed(scenario: Scenario, task: Task, X_WO: np.ndarray) -> Scenario:
    """The scenario with the target at ``X_WO`` (the images do not change: they depend on
    the camera poses relative to the target only)."""
    X_WO = np.asarray(X_WO, dtype=float)
    return replace(scenario, X_WO=X_WO, X_WC_initial=X_WO @ task.X_OC_initial,
                   X_WC_desired=X_WO @ task.X_OC_desired)


def prepare_task(suite: TaskSuite, task: Task | str, config: RunConfig) -> PreparedTask:
    """Set up one task for ``config`` (the steps in the module docstring), once.

    Parameters
    ----------
    suite : TaskSuite
        The task file (camera, target).
    task : Task or str
        The task, or its name.
    config : RunConfig
        The run's settings.

    Returns
    -------
    PreparedTask

    Raises
    ------
    ValueError
        The task cannot be set up: a bad noise setting, a view with a point behind the camera
        or a disc not visible whole, no plan (:class:`~vsdrake.planning.plan.PlanningError`),
        a target the arm cannot reach (:class:`~vsdrake.diagrams.arm_model.UnreachableError`),
        a task the arm cannot do (:class:`~vsdrake.diagrams.arm_feasibility.ArmRefusal`, a
        subclass, with the reason in its ``details``), a bad ``arm`` setting.
    """
    task = suite.task(task) if isinstance(task, str) else task
    controller = controller_for(suite, task, config)
    scenario = measured_scenario(suite, task, config, controller)
    arm, placement = None, None
    if config.plant == "arm":
        from vsdrake.setup.arm import arm_config_for

        arm = arm_config_for(suite, config)
        X_WO, placement = _arm_placement(suite, task, config, controller, arm)
        scenario = _placed(scenario, task, X_WO)
    render, camera_factory = None, None
    if config.camera == "rendered":
        render = RenderedCameraSpec.from_scenario(scenario, suite.camera_for(task).pixel_size,
                                                  tag=suite.tag)
        if render.tag is None:  # the disc board printed for the task (a set-up decision)
            render = replace(render, board=fitted_board(scenario, render.pixel_size,
                                                         task.auxiliary_offset_C))
        scenario = render_measurements(scenario, render, task.auxiliary_offset_C)
        camera_factory = rendered_camera_factory(render, with_scene=config.plant != "arm")
    if config.method != "planned":
        plan, decomposition = None, decompose_scenario(scenario)
    elif placement is not None and _same_views(placement[0], scenario):
        plan, decomposition = placement[1]
    else:
        plan, decomposition = _plan(scenario, controller, config)
    if arm is None:
        return PreparedTask(task, config, controller, scenario, decomposition, plan,
                            make_free_flying_camera, camera_factory, render)
    from vsdrake.setup.arm import check_arm_paths

    planned = None if plan is None else (plan, decomposition)
    setup = check_arm_paths(suite, task, config, controller, arm, scenario, planned)
    if setup.path is not None and setup.path.plan is not plan:  # another candidate passed
        plan, decomposition = setup.path.plan, setup.path.decomposition
    plant_factory = setup.factory
    if render is not None:  # the sensor rides on the flange, in the arm's scene
        plant_factory = functools.partial(plant_factory, render=render)
    return PreparedTask(task, config, controller, scenario, decomposition, plan,
                        plant_factory, camera_factory, render, arm, setup.path)


def build_loop(prepared: PreparedTask | Sequence[PreparedTask], *,
               plant_factory: CameraPlantFactory | None = None,
               save_frames: FrameSaving | None = None) -> ServoLoop:
    """The closed loop of one prepared task, or of several in one diagram (wiring only).

    Parameters
    ----------
    prepared : PreparedTask or sequence of PreparedTask
        The tasks; several share one diagram (the same method and controller settings, the
        free-flying pinhole camera, the same number of points).
    plant_factory : CameraPlantFactory or None
        Replaces the tasks' plant factory (e.g. wrapped by a replay's frustum animator).
    save_frames : FrameSaving or None
        Writes annotated frames of a rendered camera (one task).

    Returns
    -------
    ServoLoop

    Raises
    ------
    ValueError
        The tasks cannot share a diagram.
    """
    prepared = [prepared] if isinstance(prepared, PreparedTask) else list(prepared)
    if not prepared:
        raise ValueError("no task to build a loop for")
    first = prepared[0]
    if len({(p.config.method, p.controller) for p in prepared}) > 1:
        raise ValueError("the tasks of one loop need the same method and controller settings")
    scenarios = [p.scenario for p in prepared]
    decompositions = [p.decomposition for p in prepared]
    kw = {"camera_plant_factory": plant_factory or first.plant_factory,
          "camera_factory": first.camera_factory, "save_frames": save_frames,
          "camera_delay_frames": first.config.camera_delay_frames}
    if first.plan is None:
        return build_classical_ibvs(scenarios, decompositions, first.controller, **kw)
    return build_planned_ibvs(scenarios, [p.plan for p in prepared], decompositions,
                              first.controller, **kw)
