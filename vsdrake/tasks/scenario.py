"""A positioning task made ready to simulate: true geometry for the plant, images for the rest.

:class:`Scenario` separates what only the plant and the metrics may know (poses, true K,
target geometry) from what the planner and the controller see (:class:`Measurements`: the
initial, desired and auxiliary images, and the intrinsics they *believe*).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsdrake.geometry import distortion
from vsdrake.geometry.projection import validate_intrinsics
from vsdrake.geometry.se3 import invert_pose
from vsdrake.tasks.model import Task, TaskSuite, synthesize_views

__all__ = ["Measurements", "Scenario", "scenario_from_task", "seen_image"]


@dataclass(frozen=True)
class Measurements:
    """What a real system has before it moves: three images and the believed intrinsics.

    Attributes
    ----------
    K : (3, 3) intrinsics the planner and controller believe (may differ from the true ones).
    p_initial, p_desired, p_auxiliary : (N, 2) images of the target (image coordinates; with a
        lens, undistorted with the believed calibration ``K``, ``distortion``).
    image_bounds : (2, 2) ``[[u_min, u_max], [v_min, v_max]]``, in the coordinates of the
        images: with a lens, the largest rectangle of undistorted points on the sensor
        (:func:`~vsdrake.geometry.distortion.undistorted_image_bounds`, believed calibration).
    pixel_size : one pixel in K's units if the camera gives it (messages in pixels), else None.
    feature_radius : how far a feature's marker extends around its point in the images, in K's
        units (0 for points; the rendered camera's discs: their largest image radius in the
        initial and desired views). A point closer than this to the border is lost.
    distortion : (5,) the believed lens ``[k1, k2, p1, p2, k3]`` that undistorts every
        measured frame (:class:`~vsdrake.systems.undistortion.FeatureUndistortion`), or None
        for a pinhole camera.
    sensor_bounds : (2, 2) the sensor's image bounds in raw (distorted) coordinates, where a
        detector works; None: ``image_bounds`` (no lens).
    """

    K: np.ndarray
    p_initial: np.ndarray
    p_desired: np.ndarray
    p_auxiliary: np.ndarray
    image_bounds: np.ndarray
    pixel_size: float | None = None
    feature_radius: float = 0.0
    distortion: np.ndarray | None = None
    sensor_bounds: np.ndarray | None = None

    @property
    def raw_image_bounds(self) -> np.ndarray:
        """The sensor's image bounds, in the raw coordinates the camera measures."""
        return self.image_bounds if self.sensor_bounds is None else self.sensor_bounds


@dataclass(frozen=True)
class Scenario:
    """One task with everything needed to build and judge a closed loop.

    Attributes
    ----------
    name : task name.
    K_true : (3, 3) the camera's true intrinsics (used by the camera projection only).
    points_O : (N, 3) target points in the object frame [m].
    X_WO : (4, 4) target pose in the world.
    X_WC_initial, X_WC_desired : (4, 4) true initial and desired camera poses (plant, metrics).
    measurements : what the planner and controller see.
    noise_std : image noise (image units) of every camera frame in the loop.
    seed : the seed of that noise.
    still_noise_std : noise (image units) of the initial and auxiliary images (taken at rest:
        ``noise_std / sqrt(still_frames)``, the mean of ``still_frames`` frames).
    desired_image : ``"exact"`` (the desired image the true camera sees at the goal, without
        noise: specified, or taught and averaged) or ``"measured"`` (one still image with
        ``still_noise_std``).
    distortion : (5,) the true lens (the camera's only), or None for a pinhole camera.
    """

    name: str
    K_true: np.ndarray
    points_O: np.ndarray
    X_WO: np.ndarray
    X_WC_initial: np.ndarray
    X_WC_desired: np.ndarray
    measurements: Measurements
    noise_std: float = 0.0
    seed: int = 0
    still_noise_std: float = 0.0
    desired_image: str = "exact"
    distortion: np.ndarray | None = None

    @property
    def X_OC_desired(self) -> np.ndarray:
        return invert_pose(self.X_WO) @ self.X_WC_desired

    @property
    def image_bounds(self) -> np.ndarray:
        """The camera's (sensor's) image bounds, in its raw image coordinates."""
        return self.measurements.raw_image_bounds


def seen_image(p, K_true, lens, K_hat, lens_hat, noisy) -> np.ndarray:
    """Pinhole image points as the estimation side has them: through the true lens, the
    sensor's noise added, undistorted with the believed calibration (no lens: only the noise).

    Parameters
    ----------
    p : numpy.ndarray, shape (N, 2)
        The true camera's pinhole image (image units of ``K_true``).
    K_true : numpy.ndarray, shape (3, 3)
        The true intrinsics (the lens's distortion is applied with them).
    lens : array_like, shape (5,) or None
        The true lens ``[k1, k2, p1, p2, k3]`` (None: a pinhole camera).
    K_hat : numpy.ndarray, shape (3, 3)
        The believed intrinsics (the undistortion uses them; unused without a lens).
    lens_hat : array_like, shape (5,) or None
        The believed lens (unused without a lens).
    noisy : callable
        ``noisy(q) -> q'``: the sensor's noise added to raw image points (N, 2).

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        The image points in the believed undistorted coordinates (image units).
    """
    if lens is None:
        return noisy(p)
    raw = noisy(distortion.distort_pixels(p, K_true, lens))
    return distortion.undistort_pixels(raw, K_hat, lens_hat)


def scenario_from_task(
    suite: TaskSuite,
    task: Task,
    *,
    X_WO: np.ndarray | None = None,
    K_believed: np.ndarray | None = None,
    noise_std: float = 0.0,
    seed: int = 0,
    desired_image: str = "exact",
    still_frames: int = 1,
    distortion_believed: np.ndarray | None = None,
) -> Scenario:
    """Synthesise the three images of ``task`` (:func:`~vsdrake.tasks.model.synthesize_views`
    of the true camera, plus the still images' noise) and package the scenario.

    Parameters
    ----------
    suite, task : TaskSuite, Task
        The task and the file it comes from (camera, target).
    X_WO : (4, 4) array, optional
        Target pose in the world; defaults to the task's ``X_WO`` or the identity.
    K_believed : (3, 3) array, optional
        Intrinsics the planner and controller use (calibration error); defaults to the true
        ones.
    noise_std : float
        Std of the image noise (image units) of one camera frame (every frame in the loop).
    seed : int
        Seed of that noise (and of the still images' noise).
    desired_image : str
        ``"exact"`` (default: the desired image is the true camera's noise-free image at the
        goal) or ``"measured"`` (noisy like the initial image).
    still_frames : int
        The images taken at rest (initial, auxiliary, a measured desired image) are the mean
        of this many frames: noise ``noise_std / sqrt(still_frames)``.
    distortion_believed : (5,) array, optional
        The lens the planner and controller believe (calibration error); defaults to the
        camera's own. With a lens, each image is distorted by the true one, its noise added,
        and undistorted with the believed one.

    Returns
    -------
    Scenario
        The task's true geometry and its measurements.

    Raises
    ------
    ValueError
        Invalid ``desired_image`` or ``still_frames``, or a point behind a camera.
    """
    _check_image_options(desired_image, still_frames)
    still_std = float(noise_std) / float(np.sqrt(still_frames))
    camera = suite.camera_for(task)
    K_true = validate_intrinsics(camera.K)
    K_hat = K_true if K_believed is None else validate_intrinsics(K_believed, "K_believed")
    if X_WO is None:
        X_WO = task.X_WO if task.X_WO is not None else np.eye(4)
    X_WO = np.asarray(X_WO, dtype=float)
    views = synthesize_views(suite, task, K_true)
    rng = np.random.default_rng([int(seed), 7919])
    lens = camera.distortion
    lens_hat = lens if distortion_believed is None or lens is None else distortion_believed
    noisy_desired = desired_image == "measured"
    meas = _measurements(camera, views, K_true, K_hat, lens_hat, still_std, noisy_desired, rng)
    return Scenario(
        name=task.name,
        K_true=K_true,
        points_O=np.asarray(suite.points_O, dtype=float),
        X_WO=X_WO,
        X_WC_initial=X_WO @ task.X_OC_initial,
        X_WC_desired=X_WO @ task.X_OC_desired,
        measurements=meas,
        noise_std=float(noise_std),
        seed=int(seed),
        still_noise_std=still_std,
        desired_image=desired_image,
        distortion=lens,
    )


def _check_image_options(desired_image, still_frames) -> None:
    """Raise ValueError for a ``desired_image`` or ``still_frames`` :func:`scenario_from_task`
    does not know."""
    if desired_image not in ("exact", "measured"):
        raise ValueError(f"desired_image must be 'exact' or 'measured', got {desired_image!r}")
    if not (isinstance(still_frames, int | np.integer) and still_frames >= 1):
        raise ValueError(f"still_frames must be an integer >= 1, got {still_frames!r}")


def _measurements(camera, views, K_true, K_hat, lens_hat, still_std, noisy_desired, rng):
    """The task's :class:`Measurements`: its three still images (``views``: the true
    camera's pinhole images) as :func:`seen_image` (noise ``still_std``, drawn from ``rng``
    in view order: initial, desired if ``noisy_desired``, auxiliary) and the image bounds of
    the estimation side."""
    lens = camera.distortion
    sensor_bounds = np.asarray(camera.image_bounds, dtype=float)

    def still(p, std):  # the draws in view order: initial, desired (if noisy), auxiliary
        return seen_image(
            p,
            K_true,
            lens,
            K_hat,
            lens_hat,
            lambda q: q + rng.normal(0.0, std, q.shape) if std > 0.0 else q,
        )

    p_initial = still(views.initial, still_std)
    p_desired = still(views.desired, still_std if noisy_desired else 0.0)
    p_auxiliary = still(views.auxiliary, still_std)
    bounds = (
        sensor_bounds
        if lens is None
        else distortion.undistorted_image_bounds(sensor_bounds, K_hat, lens_hat)
    )
    return Measurements(
        K_hat,
        p_initial,
        p_desired,
        p_auxiliary,
        bounds,
        pixel_size=camera.pixel_size,
        distortion=None if lens is None else np.asarray(lens_hat, float),
        sensor_bounds=None if lens is None else sensor_bounds,
    )
