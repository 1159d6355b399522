"""Pinhole cameras observing the target points (the image measurement), M >= 1 tasks."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer

from vsdrake.geometry.distortion import (
    as_coefficients,
    check_invertible,
    distort_stacked_pixels,
)
from vsdrake.geometry.projection import (
    camera_image,
    camera_pose_points,
    validate_intrinsics,
    validate_target_points,
    visibility,
)
from vsdrake.vision.noise import noise_streams, seed_array, standard_normal_frames

__all__ = ["CameraProjection"]


def _task_count(name: str, value, single_ndim: int, single_shape: tuple | None = None):
    """The number of tasks M of a stacked argument, or None for one task's value."""
    ndim = np.ndim(value)
    if ndim not in (single_ndim, single_ndim + 1):
        shape = {0: "a scalar", 2: f"shape {single_shape or '(N, 3)'}"}[single_ndim]
        raise ValueError(
            f"CameraProjection: {name} must be one task's value ({shape}) or stacked per task "
            f"(a leading task axis), got shape {np.shape(value)}"
        )
    if single_shape is not None and np.shape(value)[-single_ndim:] != single_shape:
        raise ValueError(
            f"CameraProjection: {name} must have shape {single_shape} per task, "
            f"got shape {np.shape(value)}"
        )
    if ndim == single_ndim:
        return None
    if len(value) == 0:
        raise ValueError(f"CameraProjection: {name} is stacked for no task (M = 0)")
    return len(value)


class CameraProjection(LeafSystem):
    """Projects the target points into the image from the camera pose, for M >= 1 tasks.

    .. pydrake_system::

        name: CameraProjection
        input_ports:
        - X_WC
        - X_WC_vector
        output_ports:
        - features
        - depth
        - visible

    - ``X_WC`` (abstract ``RigidTransform``; M == 1 only): the camera pose in the world, used
      when ``X_WC_vector`` is not connected.
    - ``X_WC_vector`` (7M): the camera poses ``[qw, qx, qy, qz, x, y, z]`` per task (quaternion
      of any norm > 0), task-major. For M > 1 it is the only (and first) input.
    - ``features`` (2MN): measured image points, task-major ``[task0: u1 v1 ... uN vN, task1:
      ...]``, in each task's true K coordinates, plus optional Gaussian noise: task m's noise at
      camera frame ``k = round(t / period)`` is a pure function of ``(seed_m, k)``
      (:mod:`vsdrake.vision.noise`), whatever the batch.
    - ``depth`` (MN): true depths ``Z`` along the optical axis [m] — ground truth, for metrics
      and oracle modes only.
    - ``visible`` (MN): 1 when the point is in front of the camera and inside the image bounds.

    The points in the camera frame and the noise-free image are computed once per pose (a cache
    entry) for the three outputs.

    Parameters
    ----------
    Each argument is one task's value (as for a single camera) or stacked per task; the number
    of tasks M is inferred (every stacked argument must have the same M).

    K : (3, 3) or (M, 3, 3) true intrinsics.
    points_O : (N, 3) target points in the object frame [m], shared, or (M, N, 3).
    X_WO : (4, 4) or (M, 4, 4) target pose in the world.
    image_bounds : (2, 2) or (M, 2, 2) image bounds ``[[u_min, u_max], [v_min, v_max]]``.
    noise_std : scalar or (M,) std of the image noise (image units), >= 0.
    seed : int or (M,) ints >= 0, the noise seeds.
    period_s : camera frame period [s] (indexes the noise samples), shared.
    distortion : None, (5,) or (M, 5) the lens (plumb_bob ``[k1, k2, p1, p2, k3]``,
        :mod:`vsdrake.geometry.distortion`): ``features`` and ``visible`` are then those of
        the distorted (raw) image, and a point beyond the widest ray the image holds is not
        visible (a polynomial lens model folds back there). None: a pinhole camera.
    """

    def __init__(self, K, points_O, X_WO, image_bounds, *, noise_std=0.0, seed=0, period_s=0.04,
                 distortion=None):
        super().__init__()
        M, K, P, X, bounds, std, seeds = _per_task_arguments(K, points_O, X_WO, image_bounds,
                                                             noise_std, seed)
        self._M = M
        self._lens = _lens_arguments(distortion, K, bounds)
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self._period = float(period_s)
        # target points in the world per task, (M, N, 3)
        P_W = P @ np.swapaxes(X[:, :3, :3], 1, 2) + X[:, None, :3, 3]
        self._P_W_T = np.ascontiguousarray(P_W[0].T)  # for the RigidTransform input
        # the math runs on the stacks; for M == 1 on one task's shapes (same functions, fewer
        # broadcasting steps: today's single-camera cost)
        one = (lambda a: a[0]) if M == 1 else (lambda a: a)
        self._K, self._bounds, self._P_W = one(K), one(bounds), one(P_W)
        n = P.shape[1]
        self._noisy = bool(np.any(std > 0.0))
        self._noise_std = std[:, None]
        self._streams = noise_streams(seeds, 2 * n)
        self._identity = RigidTransform()
        tickets = []
        self._pose = None
        if M == 1:
            self._pose = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
            tickets.append(self._pose.ticket())
        self._pose_vector = self.DeclareVectorInputPort("X_WC_vector", 7 * M)
        tickets.append(self._pose_vector.ticket())
        # (points in the camera frame (M, N, 3), noise-free image (M, N, 2)), once per pose
        # ((N, 3) and (N, 2) for M == 1)
        shape = (n,) if M == 1 else (M, n)
        self._p_C = self.DeclareCacheEntry(
            "p_C",
            ValueProducer(
                allocate=AbstractValue.Make((np.zeros(shape + (3,)), np.zeros(shape + (2,)))).Clone,
                calc=self._calc_points_C,
            ),
            set(tickets),
        )
        self.DeclareVectorOutputPort("features", 2 * n * M, self._calc_features)
        self.DeclareVectorOutputPort("depth", n * M, self._calc_depth)
        self.DeclareVectorOutputPort("visible", n * M, self._calc_visible)

    @property
    def num_points(self) -> int:
        return self._P_W_T.shape[1]

    @property
    def num_tasks(self) -> int:
        return self._M

    def _calc_points_C(self, context, value) -> None:
        if self._pose is not None and not self._pose_vector.HasValue(context):
            X_CW = self._pose.Eval(context).InvertAndCompose(self._identity)
            p_C = X_CW.multiply(self._P_W_T).T
        else:
            x_WC = self._pose_vector.Eval(context)
            p_C = camera_pose_points(x_WC if self._M == 1 else x_WC.reshape(-1, 7), self._P_W)
        image = camera_image(self._K, p_C)
        if self._lens is not None:
            coeffs, _ = self._lens
            K = self._K if self._M > 1 else self._K[None]
            image = distort_stacked_pixels(image.reshape(len(K), -1, 2), K, coeffs)
            image = image.reshape(p_C.shape[:-1] + (2,))
        value.set_value((p_C, image))

    def _calc_features(self, context, output):
        p = self._p_C.Eval(context)[1]
        if self._noisy:
            frame = int(round(context.get_time() / self._period))
            p = p.reshape(self._M, -1)
            p = p + self._noise_std * standard_normal_frames(self._streams, frame, p.shape[1])
        output.SetFromVector(p.reshape(-1))

    def _calc_depth(self, context, output):
        Z = self._p_C.Eval(context)[0][..., 2]
        output.SetFromVector(Z if self._M == 1 else Z.reshape(-1))

    def _calc_visible(self, context, output):
        p_C, image = self._p_C.Eval(context)
        visible = visibility(self._K, p_C, self._bounds, image)
        if self._lens is not None:  # inside the widest ray of the image (before the fold)
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.hypot(p_C[..., 0], p_C[..., 1]) / p_C[..., 2]
            r_max = self._lens[1] if self._M > 1 else self._lens[1][0]
            visible = visible & (r <= r_max)
        visible = visible * 1.0
        output.SetFromVector(visible if self._M == 1 else visible.reshape(-1))


def _lens_arguments(distortion, K, bounds):
    """``(coefficients (M, 5), widest ray (M, 1))`` of the cameras' lenses, or None when no
    camera has one. The widest ray is the image's largest undistorted normalised radius
    (:func:`~vsdrake.geometry.distortion.check_invertible`; raises if a lens folds the image),
    with a 1% allowance."""
    if distortion is None:
        return None
    M = len(K)
    coeffs = np.asarray(distortion, dtype=float)
    if coeffs.ndim == 1:
        coeffs = np.array([as_coefficients(coeffs)] * M)
    elif coeffs.shape[0] != M:
        raise ValueError(f"CameraProjection: distortion is stacked for {coeffs.shape[0]} tasks, "
                         f"the other arguments for {M}")
    else:
        coeffs = np.array([as_coefficients(c, f"distortion[{m}]") for m, c in enumerate(coeffs)])
    if not coeffs.any():
        return None
    r_max = np.array([[1.01 * check_invertible(c, k, b) if c.any() else np.inf]
                      for c, k, b in zip(coeffs, K, bounds, strict=True)])
    return coeffs, r_max


def _per_task_arguments(K, points_O, X_WO, image_bounds, noise_std, seed):
    """The camera's arguments checked and stacked per task: ``(M, K (M, 3, 3), points
    (M, N, 3), X_WO (M, 4, 4), bounds (M, 2, 2), noise std (M,), seeds (M,) uint64)``; M is
    inferred from the stacked arguments (``ValueError`` if they disagree)."""
    seed = np.asarray(seed, dtype=object) if np.ndim(seed) else seed
    sizes = {
        "K": _task_count("K", K, 2, (3, 3)),
        "points_O": _task_count("points_O", points_O, 2),
        "X_WO": _task_count("X_WO", X_WO, 2, (4, 4)),
        "image_bounds": _task_count("image_bounds", image_bounds, 2, (2, 2)),
        "noise_std": _task_count("noise_std", noise_std, 0),
        "seed": _task_count("seed", seed, 0),
    }
    stacked = {name: m for name, m in sizes.items() if m is not None}
    if len(set(stacked.values())) > 1:
        listed = ", ".join(f"{name} has {m}" for name, m in stacked.items())
        raise ValueError(
            f"CameraProjection: the stacked arguments disagree on the number of tasks "
            f"({listed}); give each argument for one task or stacked with the same M"
        )
    M = next(iter(stacked.values()), 1)

    def checked(name, value, check):  # (M, ...) per task; a shared value checked once
        if sizes[name] is None:
            return np.array([check(value, name)] * M)
        return np.array([check(v, f"{name}[{m}]") for m, v in enumerate(value)])

    def finite(value, name):
        value = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(value)):
            raise ValueError(f"CameraProjection: {name} contains NaN or inf")
        return value

    def std_of(value, name):
        value = float(value)
        if not (np.isfinite(value) and value >= 0.0):
            raise ValueError(f"noise_std must be >= 0, got {name}={value}")
        return value

    def seed_of(value, name):
        try:
            return seed_array(value)[0]
        except ValueError as err:
            raise ValueError(f"CameraProjection: {name}: {err}") from None

    return (M, checked("K", K, validate_intrinsics),
            checked("points_O", points_O, validate_target_points),
            checked("X_WO", X_WO, finite), checked("image_bounds", image_bounds, finite),
            checked("noise_std", noise_std, std_of),
            checked("seed", seed, seed_of).astype(np.uint64))
