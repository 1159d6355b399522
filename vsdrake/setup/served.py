"""The controller's set-up of one task in ``vsdrake serve``: what a real controller knows.

A real controller has the camera model (the believed K, the image bounds, the pixel size),
the target (its points, for the detector), the desired view, and the images its camera takes.
From a task file:

- the **desired view** is the teach-by-showing goal: a real user shows the camera the goal
  (or gives its image or its features); from a task file it is synthesised as ``vsdrake run``
  does, the true camera's noise-free image at the task's desired pose (``--desired-image
  exact``), or with the noise of a still image (``measured``): :func:`desired_image`. This is
  the one place a task's pose is read;
- the **initial and auxiliary views** come from the camera stream, as still images (the mean
  of ``still_frames`` frames), the auxiliary one after the robot made the task's auxiliary
  move (``auxiliary_offset_C``, the move the controller asks for);
- the plan and the homography decomposition are made from these three images only
  (:func:`~vsdrake.setup.planning.plan_measurements`).

No pose of the initial view, depth or true intrinsics is read (:func:`prepare_served_task`).
The one other thing taken from the task file is the printed target: the disc board fitted to
the task (:func:`printed_board`), the board ``vsdrake run`` and ``vsdrake station`` render, so
that the detector's disc radius (its perspective-bias correction) is that of the discs seen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsdrake.control.servo import ControllerConfig
from vsdrake.geometry import distortion
from vsdrake.geometry.projection import points_in_camera, project
from vsdrake.planning.plan import ImagePlan
from vsdrake.setup.config import RunConfig
from vsdrake.setup.planning import decompose_measurements, plan_measurements
from vsdrake.setup.settings import (
    believed_distortion,
    believed_K,
    controller_for,
    task_seed,
)
from vsdrake.sim.run_options import stop_rule, task_time_limit
from vsdrake.sim.stop_rule import TerminationParams
from vsdrake.tasks import Task, TaskSuite
from vsdrake.tasks.scenario import Measurements, seen_image
from vsdrake.vision.decomposition import HomographyDecomposition

__all__ = ["ServedTask", "desired_image", "printed_board", "prepare_served_task",
           "served_stop_rule"]


@dataclass(frozen=True)
class ServedTask:
    """One task made ready for the controller process.

    Attributes
    ----------
    task : Task
        The task.
    config : RunConfig
        The controller's settings.
    controller : ControllerConfig
        The controller settings of the task (the noise it assumes).
    measurements : Measurements
        The camera model and the three images (initial and auxiliary from the stream).
    still_noise_std : float
        The noise of the still images the controller assumes (K's units).
    plan : ImagePlan or None
        The plan (None: classical IBVS).
    decomposition : HomographyDecomposition
        The homography decomposition the depth model starts from.
    board : TargetBoard or None
        The printed disc board (:func:`printed_board`; None: the default board).
    """

    task: Task
    config: RunConfig
    controller: ControllerConfig
    measurements: Measurements
    still_noise_std: float
    plan: ImagePlan | None
    decomposition: HomographyDecomposition
    board: object | None = None

    @property
    def name(self) -> str:
        """The task's name."""
        return self.task.name


def desired_image(suite: TaskSuite, task: Task, config: RunConfig) -> np.ndarray:
    """The desired view of ``task``: the teach-by-showing goal synthesised from the task file
    (the module docstring), as ``vsdrake run`` synthesises it.

    Parameters
    ----------
    suite : TaskSuite
        The task file (camera, target).
    task : Task
        The task (its ``X_OC_desired``).
    config : RunConfig
        ``desired_image`` (``exact`` or ``measured``), ``still_frames``, the noise and seed.

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        In the coordinates of the camera's K (with a lens: seen through it, then undistorted
        with the believed calibration, as every image of the loop).

    Raises
    ------
    ValueError
        A point is at or behind the desired camera (naming the task).
    """
    camera = suite.camera_for(task)
    K = np.asarray(camera.K, dtype=float)
    p_C = points_in_camera(task.X_OC_desired, suite.points_O)
    if np.any(p_C[:, 2] <= 0.0):
        raise ValueError(f"task {task.name!r}: desired view: a target point is behind the camera")
    return seen_image(
        project(K, p_C),
        K,
        camera.distortion,
        _K_believed(suite, task, config),
        believed_distortion(suite, task, config),
        _still_noise(suite, task, config),
    )


def _still_noise(suite: TaskSuite, task: Task, config: RunConfig):
    """``noisy(p)``: the noise of the desired still image (none for ``--desired-image
    exact``)."""
    if config.desired_image != "measured":
        return lambda p: p
    std = controller_for(suite, task, config).noise_std / np.sqrt(config.still_frames)
    rng = np.random.default_rng([task_seed(config, task), 104729])
    return lambda p: p + rng.normal(0.0, std, p.shape)


def _undistorted(p: np.ndarray, suite: TaskSuite, task: Task, config: RunConfig) -> np.ndarray:
    """Raw image points undistorted with the believed calibration (a camera with a lens)."""
    K = _K_believed(suite, task, config)
    return distortion.undistort_pixels(p, K, believed_distortion(suite, task, config))


def _K_believed(suite: TaskSuite, task: Task, config: RunConfig) -> np.ndarray:
    """(3, 3) the intrinsics the controller believes: with the calibration error, else the
    camera's own."""
    K = believed_K(suite, task, config)
    return np.asarray(suite.camera_for(task).K, dtype=float) if K is None else K


def printed_board(suite: TaskSuite, task: Task):
    """The disc board printed for ``task``: the one the simulated loop and the simulated
    station render (:func:`~vsdrake.setup.disc_board.fitted_board` of the task's true
    initial, desired and auxiliary views, as :func:`~vsdrake.setup.prepare.prepare_task`).

    Like the target's points, the printed target is what a real controller is given: here
    it is the task file's.

    Parameters
    ----------
    suite : TaskSuite
        The task file (camera, target).
    task : Task
        The task.

    Returns
    -------
    vsdrake.diagrams.target_geometry.TargetBoard or None
        The board; None for an AprilTag target or a camera without ``pixel_size`` (no image
        to fit the discs to: the default board).

    Raises
    ------
    ValueError
        No disc board fits the task (:class:`~vsdrake.setup.disc_board.DiscBoardError`).
    """
    from vsdrake.setup.disc_board import fitted_board
    from vsdrake.tasks.scenario import scenario_from_task

    pixel_size = suite.camera_for(task).pixel_size
    if suite.tag is not None or pixel_size is None:
        return None
    return fitted_board(scenario_from_task(suite, task), pixel_size, task.auxiliary_offset_C)


def prepare_served_task(
    suite: TaskSuite,
    task: Task,
    config: RunConfig,
    p_initial,
    p_auxiliary,
    *,
    feature_radius: float = 0.0,
    board=None,
) -> ServedTask:
    """Plan one task from the still images the camera stream gave.

    Parameters
    ----------
    suite : TaskSuite
        The task file.
    task : Task
        The task.
    config : RunConfig
        The controller's settings.
    p_initial, p_auxiliary : array_like, shape (N, 2)
        The initial and auxiliary still images (K's coordinates, raw: as the camera's lens
        images them).
    feature_radius : float
        The largest marker radius seen in the images (K's units; 0 for points).
    board : TargetBoard or None
        The printed disc board the detector sees (:func:`printed_board`; None: the default
        board, or no detector).

    Returns
    -------
    ServedTask

    Raises
    ------
    ValueError
        The task cannot be planned, or an image is not finite (naming the task).
    """
    controller = controller_for(suite, task, config)
    camera = suite.camera_for(task)
    views = {
        "initial": np.asarray(p_initial, dtype=float),
        "auxiliary": np.asarray(p_auxiliary, dtype=float),
    }
    for label, p in views.items():
        if p.shape != (len(suite.points_O), 2) or not np.all(np.isfinite(p)):
            raise ValueError(
                f"task {task.name!r}: the {label} view from the camera stream has "
                f"no whole image of the {len(suite.points_O)} points"
            )
    K = _K_believed(suite, task, config)
    bounds = np.asarray(camera.image_bounds, dtype=float)
    lens = believed_distortion(suite, task, config)
    if lens is not None:
        views = {label: _undistorted(p, suite, task, config) for label, p in views.items()}
        bounds = distortion.undistorted_image_bounds(bounds, K, lens)
    meas = Measurements(
        K,
        views["initial"],
        desired_image(suite, task, config),
        views["auxiliary"],
        bounds,
        pixel_size=camera.pixel_size,
        feature_radius=float(feature_radius),
        distortion=lens,
        sensor_bounds=None if lens is None else camera.image_bounds,
    )
    still = controller.noise_std / float(np.sqrt(config.still_frames))
    if config.method == "planned":
        plan, decomposition = plan_measurements(
            meas,
            still,
            controller,
            duration_s=config.duration_s,
            policy=config.policy,
            safety_margin=config.safety_margin,
        )
    else:
        plan, decomposition = None, decompose_measurements(meas, still)
    return ServedTask(task, config, controller, meas, still, plan, decomposition, board)


def served_stop_rule(served: ServedTask) -> TerminationParams:
    """The task's stop rule in the controller: its time limit (the plan's duration plus the
    settling time) and the image-error levels of ``vsdrake run``, with the noise it assumes.

    Parameters
    ----------
    served : ServedTask
        The task.

    Returns
    -------
    TerminationParams
    """
    options, cfg = served.config.options, served.controller
    duration = None if served.plan is None else served.plan.duration_s
    noisy = cfg.noise_std > 0.0
    t_end = task_time_limit(options, duration, noisy)
    t_end = np.ceil(t_end / cfg.period_s - 1e-9) * cfg.period_s
    K = served.measurements.K
    sigma = cfg.noise_std / min(K[0, 0], K[1, 1])
    return stop_rule(options, [t_end], [sigma], cfg.period_s)
