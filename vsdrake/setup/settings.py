"""Per-task settings derived from a :class:`~vsdrake.setup.config.RunConfig`: the believed
intrinsics (calibration errors), the image noise level and seed, the controller settings, and
the rendered camera's checks."""

from __future__ import annotations

import zlib
from dataclasses import replace

import numpy as np

from vsdrake.control.servo import ControllerConfig
from vsdrake.setup.config import RunConfig
from vsdrake.tasks import Task, TaskSuite

__all__ = ["believed_K", "task_seed", "task_noise_std", "controller_for",
           "check_rendered_camera", "RENDERED_NOISE_PX"]

#: Image noise the planner and controller assume for the rendered camera's detected features
#: when no noise level is given [px] (measured detection errors: 0.03-0.1 px RMS per point).
RENDERED_NOISE_PX = 0.1


def believed_K(suite: TaskSuite, task: Task, config: RunConfig) -> np.ndarray | None:
    """The intrinsics the planner and controller believe for ``task``.

    Parameters
    ----------
    suite : TaskSuite
        The task file (its camera).
    task : Task
        The task.
    config : RunConfig
        Its ``focal_error`` (relative) and ``principal_point_error`` (K's image units).

    Returns
    -------
    numpy.ndarray or None
        (3, 3) the camera's K with those errors; None without calibration error (the true K).
    """
    focal_error, pp_error = config.focal_error, config.principal_point_error
    if focal_error == 0.0 and not any(pp_error):
        return None
    K = np.array(suite.camera_for(task).K, dtype=float)
    K[0, 0] *= 1.0 + focal_error
    K[1, 1] *= 1.0 + focal_error
    K[0, 2] += pp_error[0]
    K[1, 2] += pp_error[1]
    return K


def believed_distortion(suite: TaskSuite, task: Task, config: RunConfig) -> np.ndarray | None:
    """The lens the estimation side believes for ``task``: the camera's, with its radial
    coefficients ``k1`` and ``k2`` off by the relative ``config.distortion_error``.

    Parameters
    ----------
    suite : TaskSuite
        The task file (its camera).
    task : Task
        The task.
    config : RunConfig
        Its ``distortion_error``.

    Returns
    -------
    numpy.ndarray or None
        (5,) ``[k1, k2, p1, p2, k3]``; None for a camera without a lens (nothing to believe).
    """
    lens = suite.camera_for(task).distortion
    if lens is None:
        return None
    believed = np.array(lens, dtype=float)
    believed[:2] *= 1.0 + config.distortion_error
    return believed


def task_seed(config: RunConfig, task: Task) -> int:
    """The image-noise seed of ``task``: ``config.seed`` and the task's name hashed together,
    so every task has its own noise stream, whatever the tasks run with it (batch, resume).

    Parameters
    ----------
    config : RunConfig
        Its ``seed``.
    task : Task
        The task (its ``name``).

    Returns
    -------
    int
        The CRC-32 of ``"<seed>:<name>"``.
    """
    return zlib.crc32(f"{int(config.seed)}:{task.name}".encode())


def task_noise_std(suite: TaskSuite, task: Task, config: RunConfig) -> float:
    """The image noise std of ``task`` in K's image units: ``config.noise_std`` if given (0
    means exact images); else ``config.noise_px`` times the camera's ``pixel_size``; else the
    camera's own ``noise_px`` (``camera.noise_std``, 0 if none).

    Parameters
    ----------
    suite : TaskSuite
        The task file (its camera).
    task : Task
        The task.
    config : RunConfig
        Its ``noise_std`` and ``noise_px``.

    Returns
    -------
    float
        The noise std (K's image units).

    Raises
    ------
    ValueError
        ``noise_px`` is given and the camera has no ``pixel_size`` (the message names the task).
    """
    camera = suite.camera_for(task)
    if config.noise_std is not None:
        return float(config.noise_std)
    if config.noise_px is not None:
        if camera.pixel_size is None:
            raise ValueError(
                f"task {task.name!r}: --noise-px needs the camera's pixel_size (the size of "
                "one pixel in K's image units) in the task file; give --noise in K's units "
                "instead"
            )
        return float(config.noise_px) * camera.pixel_size
    return float(camera.noise_std)


def controller_for(suite: TaskSuite, task: Task, config: RunConfig) -> ControllerConfig:
    """The controller settings of ``task``: ``config.controller`` with the task's noise level
    (what the controller assumes; 0 for exact images). With the rendered camera the images are
    never exact: a level given (``--noise``, ``--noise-px``, the camera's ``noise_px``) is the
    detection noise assumed, else :data:`RENDERED_NOISE_PX` pixels.

    Parameters
    ----------
    suite : TaskSuite
        The task file.
    task : Task
        The task.
    config : RunConfig
        The run's settings.

    Returns
    -------
    ControllerConfig
    """
    noise = task_noise_std(suite, task, config)
    pixel_size = suite.camera_for(task).pixel_size
    if config.camera == "rendered" and noise == 0.0 and pixel_size is not None:
        noise = RENDERED_NOISE_PX * pixel_size
    return replace(config.controller, noise_std=noise)


def check_rendered_camera(suite: TaskSuite) -> None:
    """Before a run with ``--camera rendered``: every task's camera has a ``pixel_size`` and a
    whole number of pixels, and this machine can render (checked once).

    Parameters
    ----------
    suite : TaskSuite
        The tasks.

    Raises
    ------
    ValueError
        A camera without ``pixel_size`` or with a fractional image size (naming the task).
    vsdrake.diagrams.rendered_camera.RenderUnavailableError
        This machine cannot render.
    """
    from vsdrake.diagrams.rendered_camera import check_rendering
    from vsdrake.vision.discs import pixel_camera

    for task in suite.tasks:
        camera = suite.camera_for(task)
        if camera.pixel_size is None:
            raise ValueError(
                f"task {task.name!r}: camera.pixel_size is needed by --camera rendered (K's "
                "image units per pixel: 1 when K is in pixels, 1e-5 for 10 um pixels)")
        try:
            pixel_camera(camera.K, camera.image_bounds, camera.pixel_size)
        except ValueError as err:
            raise ValueError(f"task {task.name!r}: {err}") from None
    check_rendering()
