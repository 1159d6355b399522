"""Task files: camera, planar target and start/goal camera poses (numpy + pyyaml only).

The format (the README's "Task files" section; the method in ``docs/method.md``): JSON
(``.json``) and YAML (``.yaml``/``.yml``) hold the same structure::

    camera:  {K: 3x3, image_bounds: [[u_min, u_max], [v_min, v_max]],
              pixel_size, noise_px,       # optional, see CameraModel
              distortion: [k1, k2, p1, p2, k3]}  # optional: the lens (plumb_bob)
        or   {camera_info: FILE, noise_px}  # a ROS camera_info or OpenCV calibration file
                                          # (a path relative to the task file)
    target:  {points_O: N x 3}            # 4 <= N <= MAX_TARGET_POINTS, coplanar,
                                          # no 3 collinear [m]
        or   {apriltag: {family, id, size_m}}  # points_O: the black square's corners TL,
                                          # TR, BR, BL as printed (vsdrake.tasks.target)
    tasks:   [{name,                      # see vsdrake.filenames.NAME_PATTERN
               X_OC_initial: pose, X_OC_desired: pose,  # 4x4, or see vsdrake.tasks.poses
               auxiliary_offset_C: 3      # optional, see DEFAULT_AUXILIARY_OFFSET_FRACTION
               X_WO: pose                 # optional: target pose in the world (arm plants)
               camera: {K, image_bounds}  # optional: per-task override of the file's camera
               meta: {...}}]              # optional, free-form, kept verbatim in Task.meta
    meta:    {...}                        # optional, free-form, kept verbatim in TaskSuite.meta
    arm:     {name | urdf, ...}           # optional: the arm (vsdrake.tasks.arm_spec)

Unknown keys are refused at every level (they are most likely typos: ``Camera`` for
``camera``); the allowed keys are :data:`SUITE_KEYS`, :data:`TASK_KEYS`, :data:`CAMERA_KEYS`
and :data:`TARGET_KEYS`, and anything else belongs under a ``meta``. ``X_OC`` is the camera
pose in the object frame, ``p_O = R p_C + t``; the object frame's z axis points into the
target plane. A pose is a 4x4 matrix or position + ``rpy_deg``, position +
``quaternion_wxyz``, or (camera poses) ``look_at``: see :mod:`vsdrake.tasks.poses`; files are
written with 4x4 matrices. Rotations may carry rounding errors up to
``se3.ROTATION_TOLERANCE`` (they are re-orthonormalised). Every view (initial, desired,
auxiliary) must see all points in front of the camera and no three of them collinear in the
image (an edge-on view is refused).

Everything is validated when a :class:`TaskSuite` is built (also when built in code), and a
malformed file raises :class:`TaskFileError` naming the task and the key, e.g.
``task 'paper_sim1': X_OC_initial: last row must be [0, 0, 0, 1], got [...]``.
:func:`dump_tasks` writes resolved defaults explicitly, so ``load(dump(s)) == s`` exactly
(floats are written with ``repr``, which round-trips in JSON and YAML).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vsdrake.filenames import check_task_name
from vsdrake.geometry import distortion as lens
from vsdrake.geometry import projection, se3
from vsdrake.tasks.arm_spec import ArmSpec
from vsdrake.tasks.poses import pose_from_spec
from vsdrake.tasks.scale import size_hint
from vsdrake.tasks.target import AprilTagTarget
from vsdrake.tasks.validation import (
    MAX_IMAGE_SIDE_PX,
    MAX_NOISE_PX,
    MAX_TARGET_POINTS,
    MIN_FIELD_OF_VIEW_RAD,
    TaskFileError,
    _check_camera_scale,
    _context,
    _Equal,
    _floats,
    _frozen,
    _nonnegative_number,
    _positive_number,
    _target_points,
    check_keys,
    check_required_keys,
)
from vsdrake.vision.homography import check_no_three_collinear

__all__ = [
    "CAMERA_KEYS",
    "DEFAULT_AUXILIARY_OFFSET_FRACTION",
    "MAX_IMAGE_SIDE_PX",
    "MAX_NOISE_PX",
    "MAX_TARGET_POINTS",
    "MIN_FIELD_OF_VIEW_RAD",
    "SUITE_KEYS",
    "TARGET_KEYS",
    "TASK_KEYS",
    "CameraModel",
    "Task",
    "TaskFileError",
    "TaskSuite",
    "Views",
    "auxiliary_pose",
    "default_auxiliary_offset_C",
    "started_outside_image",
    "synthesize_views",
    "view_image",
]

#: Default ``auxiliary_offset_C``: this fraction of the distance from the initial camera centre
#: to the target centroid, along the initial camera's x axis. 7% gives ~4 deg of parallax and
#: shifts the image by ~0.07 f (0.7 mm for the paper's f = 10 mm), so the auxiliary view stays
#: close to the initial one while giving a well-conditioned second view.
DEFAULT_AUXILIARY_OFFSET_FRACTION = 0.07



@dataclass(frozen=True, eq=False)
class CameraModel(_Equal):
    """Pinhole camera: intrinsics ``K`` (3, 3) and ``image_bounds`` (2, 2) in K's coordinates.

    ``image_bounds = [[u_min, u_max], [v_min, v_max]]`` with ``u_min < u_max``, ``v_min < v_max``.
    ``pixel_size`` (optional) is the size of one pixel in K's image units: 1 when K is in
    pixels, 1e-5 for the paper's camera (K = diag(0.01, 0.01, 1), 10 um pixels); it is needed
    to give noise in pixels and to render the camera (the resolution is the image size over
    the pixel size). ``noise_px`` (default 0) is the standard deviation of the image noise of
    this camera in pixels (needs ``pixel_size``).

    ``distortion`` (optional) is the lens, OpenCV's ``plumb_bob`` model ``[k1, k2, p1, p2,
    k3]`` (:mod:`vsdrake.geometry.distortion`) applied to the normalised points ``K^-1 p``:
    the camera measures distorted points, and the estimation side undistorts them with the
    believed calibration, so the planner and the controller work in undistorted (pinhole)
    image coordinates of K. ``image_bounds`` are the sensor's, in distorted (raw) coordinates.
    None, or all zeros: a pinhole camera.
    """

    K: np.ndarray
    image_bounds: np.ndarray
    pixel_size: float | None = None
    noise_px: float = 0.0
    distortion: np.ndarray | None = None

    def __post_init__(self):
        K = projection.validate_intrinsics(_floats(self.K, "K"), "K")
        b = _floats(self.image_bounds, "image_bounds")
        if b.shape != (2, 2):
            raise TaskFileError(f"image_bounds: expected shape (2, 2), got {b.shape}")
        if not np.all(np.isfinite(b)):
            raise TaskFileError("image_bounds: contains NaN or inf")
        if not (b[0, 0] < b[0, 1] and b[1, 0] < b[1, 1]):
            raise TaskFileError(
                f"image_bounds: empty or inverted, need u_min < u_max and v_min < v_max, "
                f"got {b.tolist()}"
            )
        pixel_size = self.pixel_size
        if pixel_size is not None:
            pixel_size = _positive_number(pixel_size, "pixel_size")
        noise_px = _nonnegative_number(self.noise_px, "noise_px")
        _check_camera_scale(K, b, pixel_size, noise_px)
        if noise_px > 0.0 and pixel_size is None:
            raise TaskFileError(
                f"noise_px: {noise_px} given without pixel_size (the size of one pixel in K's "
                "image units: 1 when K is in pixels)"
            )
        object.__setattr__(self, "K", _frozen(K))
        object.__setattr__(self, "image_bounds", _frozen(b))
        object.__setattr__(self, "distortion", _lens(self.distortion, K, b))
        object.__setattr__(self, "pixel_size", pixel_size)
        object.__setattr__(self, "noise_px", noise_px)

    @property
    def image_size(self) -> np.ndarray:
        """``[u_max - u_min, v_max - v_min]`` in image coordinates."""
        return self.image_bounds[:, 1] - self.image_bounds[:, 0]

    @property
    def noise_std(self) -> float:
        """The image noise standard deviation in K's image units (``noise_px * pixel_size``)."""
        return self.noise_px * self.pixel_size if self.pixel_size is not None else 0.0

    def to_dict(self) -> dict:
        d = {"K": self.K.tolist(), "image_bounds": self.image_bounds.tolist()}
        if self.pixel_size is not None:
            d["pixel_size"] = self.pixel_size
        if self.noise_px:
            d["noise_px"] = self.noise_px
        if self.distortion is not None:
            d["distortion"] = self.distortion.tolist()
        return d

    @classmethod
    def from_dict(cls, d: Any) -> CameraModel:
        if not isinstance(d, dict):
            raise TaskFileError("expected an object with keys K and image_bounds")
        check_required_keys(d, ("K", "image_bounds"), CAMERA_KEYS)
        check_keys(d, CAMERA_KEYS)
        return cls(**{k: d[k] for k in CAMERA_KEYS if k in d})


#: The keys of a ``camera`` object (the file's or a task's).
CAMERA_KEYS = ("K", "image_bounds", "pixel_size", "noise_px", "distortion")


def _lens(value: Any, K: np.ndarray, bounds: np.ndarray) -> np.ndarray | None:
    """The camera's distortion coefficients, frozen (5,), or None for a pinhole lens; a lens
    that folds the image over itself inside the bounds is refused."""
    if value is None:
        return None
    try:
        coeffs = lens.as_coefficients(value)
    except ValueError as e:
        raise TaskFileError(str(e)) from None
    if lens.is_zero(coeffs):
        return None
    try:
        lens.check_invertible(coeffs, K, bounds)
    except lens.DistortionError as e:
        raise TaskFileError(f"distortion: {e}") from None
    return _frozen(coeffs)
#: The keys of the ``target`` object (one of them: the points, or an AprilTag).
TARGET_KEYS = ("points_O", "apriltag")


def _pose(value: Any, key: str, look_at_allowed: bool = True) -> np.ndarray:
    """A pose in any form of :mod:`vsdrake.tasks.poses`, as a frozen validated 4x4."""
    return _frozen(se3.validate_pose(pose_from_spec(value, key, look_at_allowed), key))


@dataclass(frozen=True, eq=False)
class Task(_Equal):
    """One servoing task: start and goal camera poses in the object frame.

    Attributes
    ----------
    name : unique, non-empty name.
    X_OC_initial, X_OC_desired : (4, 4) camera poses in the object frame O (given in any form
        of :mod:`vsdrake.tasks.poses`: 4x4, position + ``rpy_deg`` or ``quaternion_wxyz``,
        ``look_at``; stored as 4x4).
    auxiliary_offset_C : (3,) translation [m] of the auxiliary view from ``X_OC_initial``,
        expressed in the initial camera frame; ``None`` means "use the default rule"
        (:func:`default_auxiliary_offset_C`), which :class:`TaskSuite` resolves.
    X_WO : (4, 4) target pose in the world (any form but ``look_at``), or ``None`` (only arm
        plants need it).
    camera : per-task :class:`CameraModel` override, or ``None`` (use the suite's camera).
    meta : the task's ``meta`` object, free-form, kept verbatim (e.g. ``{"note": ...}``).
    """

    name: str
    X_OC_initial: np.ndarray
    X_OC_desired: np.ndarray
    auxiliary_offset_C: np.ndarray | None = None
    X_WO: np.ndarray | None = None
    camera: CameraModel | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        with _context(f"task {self.name!r}"):
            check_task_name(self.name)
            object.__setattr__(self, "X_OC_initial", _pose(self.X_OC_initial, "X_OC_initial"))
            object.__setattr__(self, "X_OC_desired", _pose(self.X_OC_desired, "X_OC_desired"))
            if self.auxiliary_offset_C is not None:
                a = _floats(self.auxiliary_offset_C, "auxiliary_offset_C")
                if a.shape != (3,):
                    raise ValueError(f"auxiliary_offset_C: expected shape (3,), got {a.shape}")
                if not np.all(np.isfinite(a)):
                    raise ValueError("auxiliary_offset_C: contains NaN or inf")
                if not np.any(a):
                    raise ValueError("auxiliary_offset_C: must be non-zero (no parallax)")
                object.__setattr__(self, "auxiliary_offset_C", _frozen(a))
            if self.X_WO is not None:
                X_WO = _pose(self.X_WO, "X_WO", look_at_allowed=False)
                object.__setattr__(self, "X_WO", X_WO)
            if self.camera is not None and not isinstance(self.camera, CameraModel):
                raise ValueError(f"camera: expected a CameraModel, got {type(self.camera)}")
            if not isinstance(self.meta, dict):
                raise ValueError(f"meta: expected an object, got {type(self.meta).__name__}")
        object.__setattr__(self, "meta", dict(self.meta))

    @property
    def X_OC_auxiliary(self) -> np.ndarray:
        """(4, 4) auxiliary camera pose: ``X_OC_initial`` translated by the offset in C."""
        if self.auxiliary_offset_C is None:
            raise ValueError(f"task {self.name!r}: auxiliary_offset_C is not resolved yet")
        return auxiliary_pose(self.X_OC_initial, self.auxiliary_offset_C)

    def view_poses(self) -> dict[str, np.ndarray]:
        """``{"initial": X_OC, "desired": X_OC, "auxiliary": X_OC}``."""
        return {
            "initial": self.X_OC_initial,
            "desired": self.X_OC_desired,
            "auxiliary": self.X_OC_auxiliary,
        }


#: The keys of one task object (``meta`` is free-form).
TASK_KEYS = (
    "name", "X_OC_initial", "X_OC_desired", "auxiliary_offset_C", "X_WO", "camera", "meta",
)


def default_auxiliary_offset_C(X_OC_initial: np.ndarray, points_O: np.ndarray) -> np.ndarray:
    """Default auxiliary offset (3,) [m]: :data:`DEFAULT_AUXILIARY_OFFSET_FRACTION` times the
    distance from the initial camera centre to the target centroid, along the camera x axis."""
    d = np.linalg.norm(np.asarray(X_OC_initial)[:3, 3] - np.asarray(points_O).mean(axis=0))
    return np.array([DEFAULT_AUXILIARY_OFFSET_FRACTION * d, 0.0, 0.0])


def auxiliary_pose(X_AC_initial: np.ndarray, auxiliary_offset_C: np.ndarray) -> np.ndarray:
    """The auxiliary view's camera pose: the initial camera translated by the offset, expressed
    in the initial camera frame, without rotation (the one rule for every frame A).

    Parameters
    ----------
    X_AC_initial : (4, 4) array
        Pose of the initial camera in a frame A (``X_OC`` in the object frame, ``X_WC`` in
        the world).
    auxiliary_offset_C : (3,) array
        The task's ``auxiliary_offset_C`` [m].

    Returns
    -------
    numpy.ndarray
        (4, 4) pose of the auxiliary camera in A, ``X_AC_initial [[I, offset], [0, 1]]``.
    """
    offset = se3.pose(np.eye(3), np.asarray(auxiliary_offset_C, dtype=float))
    return np.asarray(X_AC_initial, dtype=float) @ offset


def view_image(K: np.ndarray, X_OC: np.ndarray, points_O: np.ndarray) -> np.ndarray:
    """The image of the target from a camera pose (a synthesised view, exact pinhole).

    Parameters
    ----------
    K : (3, 3) array
        Intrinsics.
    X_OC : (4, 4) array
        Camera pose in the object frame.
    points_O : (N, 3) array
        Target points in the object frame [m].

    Returns
    -------
    numpy.ndarray
        (N, 2) image points in K's coordinates.

    Raises
    ------
    ValueError
        ``point j is behind the camera (Z = ... m)`` for the first point with ``Z <= 0``.
    """
    p_C = projection.points_in_camera(X_OC, points_O)
    bad = np.flatnonzero(p_C[:, 2] <= 0.0)
    if bad.size:
        j = int(bad[0])
        raise ValueError(f"point {j} is behind the camera (Z = {p_C[j, 2]:.6g} m)")
    return projection.project(K, p_C)


def _check_view(X_OC: np.ndarray, points_O: np.ndarray, K: np.ndarray, what: str) -> None:
    """All points in front of the camera and no three collinear in the image (the test the
    homography estimation applies at run time, with the same tolerance)."""
    try:
        p = view_image(K, X_OC, points_O)
    except ValueError as e:
        raise ValueError(f"{what}: {e}") from None
    try:
        check_no_three_collinear(p, what)
    except ValueError as e:
        raise ValueError(
            f"{e}: an edge-on view (the camera (nearly) in the target plane) cannot be used"
        ) from None


_VIEW_KEY = {
    "initial": "X_OC_initial",
    "desired": "X_OC_desired",
    "auxiliary": "auxiliary_offset_C",
}


@dataclass(frozen=True, eq=False)
class TaskSuite(_Equal):
    """A camera, a planar target and a tuple of tasks (what one task file holds).

    On construction every task's ``auxiliary_offset_C`` default is resolved and everything is
    validated: the target, unique names (also ignoring case: they name files), and in the
    initial, desired and auxiliary views all points in front of the camera and no three
    collinear in the image. ``meta`` is the file's ``meta`` object (free-form). ``arm`` is the
    file's ``arm`` section (:class:`~vsdrake.tasks.arm_spec.ArmSpec`), or None.

    ``tag`` (an :class:`~vsdrake.tasks.target.AprilTagTarget`, or None for a plain point
    target) makes the target a printed AprilTag; ``points_O`` are then its black square's
    corners (:meth:`~vsdrake.tasks.target.AprilTagTarget.points_O`): pass ``points_O=None``.
    """

    camera: CameraModel
    points_O: np.ndarray | None
    tasks: tuple[Task, ...]
    meta: dict = field(default_factory=dict)
    arm: ArmSpec | None = None
    tag: AprilTagTarget | None = None

    def __post_init__(self):
        if not isinstance(self.camera, CameraModel):
            raise TaskFileError(f"camera: expected a CameraModel, got {type(self.camera)}")
        if self.tag is not None:
            if not isinstance(self.tag, AprilTagTarget):
                raise TaskFileError(f"target: apriltag: expected an AprilTagTarget, got "
                                    f"{type(self.tag).__name__}")
            corners = self.tag.points_O()
            if self.points_O is not None and not np.array_equal(
                    np.asarray(self.points_O, dtype=float), corners):
                raise TaskFileError("target: give points_O or apriltag, not both (an "
                                    "AprilTag's points are its corners)")
            object.__setattr__(self, "points_O", corners)
        elif self.points_O is None:
            raise TaskFileError("target: points_O: missing")
        with _context("target"):
            P = _frozen(projection.validate_target_points(_target_points(self.points_O)))
        object.__setattr__(self, "points_O", P)
        tasks = tuple(self.tasks)
        if not tasks:
            raise TaskFileError("tasks: need at least one task")
        seen: dict[str, int] = {}
        folded: dict[str, int] = {}  # by case-folded name
        resolved = []
        for i, task in enumerate(tasks):
            if not isinstance(task, Task):
                raise TaskFileError(f"task {i}: expected a Task, got {type(task)}")
            if task.name in seen:
                raise TaskFileError(
                    f"task {task.name!r}: name: duplicate (tasks {seen[task.name]} and {i})"
                )
            j = folded.get(task.name.casefold())
            if j is not None:
                raise TaskFileError(
                    f"task {task.name!r}: name: differs only in case from task {j} "
                    f"({tasks[j].name!r}); both would write the same files on a "
                    "case-insensitive file system"
                )
            seen[task.name] = folded[task.name.casefold()] = i
            if task.auxiliary_offset_C is None:
                task = dataclasses.replace(
                    task, auxiliary_offset_C=default_auxiliary_offset_C(task.X_OC_initial, P)
                )
            K = (task.camera or self.camera).K
            with _context(f"task {task.name!r}"):
                try:
                    for view, X_OC in task.view_poses().items():
                        _check_view(X_OC, P, K, f"{_VIEW_KEY[view]}: {view} view")
                except ValueError as err:  # say so when the sizes look like mixed units
                    hint = size_hint(task.X_OC_initial, task.X_OC_desired, P)
                    raise ValueError(f"{err}{hint}") from None
            resolved.append(task)
        object.__setattr__(self, "tasks", tuple(resolved))
        if not isinstance(self.meta, dict):
            raise TaskFileError(f"meta: expected an object, got {type(self.meta).__name__}")
        object.__setattr__(self, "meta", dict(self.meta))
        if self.arm is not None and not isinstance(self.arm, ArmSpec):
            raise TaskFileError(f"arm: expected an ArmSpec, got {type(self.arm)}")

    def camera_for(self, task: Task) -> CameraModel:
        """The task's camera override, else the suite's camera."""
        return task.camera if task.camera is not None else self.camera

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.tasks)

    def task(self, name: str) -> Task:
        """The task called ``name`` (``KeyError`` if absent)."""
        for t in self.tasks:
            if t.name == name:
                return t
        raise KeyError(f"no task {name!r}; tasks: {list(self.names)}")

    def __len__(self) -> int:
        return len(self.tasks)


#: The top-level keys of a task file (``meta`` is free-form).
SUITE_KEYS = ("camera", "target", "tasks", "meta", "arm")


@dataclass(frozen=True, eq=False)
class Views(_Equal):
    """Synthesised images of the target: (N, 2) image points each, in K's coordinates."""

    initial: np.ndarray
    desired: np.ndarray
    auxiliary: np.ndarray


def synthesize_views(suite: TaskSuite, task: Task, K: np.ndarray | None = None) -> Views:
    """Project the target into the initial, desired and auxiliary views of ``task``
    (:func:`view_image` of each of :meth:`Task.view_poses`).

    Parameters
    ----------
    suite, task : TaskSuite, Task
        The task and the file it comes from (camera, target).
    K : (3, 3) array, optional
        Intrinsics; default ``suite.camera_for(task).K``.

    Returns
    -------
    Views
        The three (N, 2) images in K's coordinates.

    Raises
    ------
    TaskFileError
        A point behind the camera (depth <= 0) in a view (the task and view named).
    """
    K = suite.camera_for(task).K if K is None else projection.validate_intrinsics(K)
    views = {}
    for view, X_OC in task.view_poses().items():
        with _context(f"task {task.name!r}"):
            try:
                views[view] = view_image(K, X_OC, suite.points_O)
            except ValueError as e:
                raise ValueError(f"{view} view: {e}") from None
    return Views(**views)


def started_outside_image(suite: TaskSuite, task: Task) -> bool:
    """True if a target point of the initial view lies outside the task's image bounds."""
    cam = suite.camera_for(task)
    p = view_image(cam.K, task.X_OC_initial, suite.points_O)
    return not bool(np.all(projection.inside_bounds(p, cam.image_bounds)))
