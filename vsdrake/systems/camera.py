"""Pinhole cameras observing the target points (the image measurement), M >= 1 tasks."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer

from ..math.noise import noise_streams, seed_array, standard_normal_frames
from ..math.projection import (
    camera_image,
    camera_pose_points,
    validate_intrinsics,
    validate_target_points,
    visibility,
)

__all__ = ["CameraProjection"]


def _per_task(name: str, value, single_ndim: int, single_shape: tuple | None = None):
    """``(value, M or None)``: ``value`` is one task's (``None``) or stacked per task."""
    ndim = np.ndim(value)
    if ndim not in (single_ndim, single_ndim + 1):
        shape = "a scalar" if single_ndim == 0 else f"shape {single_shape}"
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
      (:mod:`vsdrake.math.noise`), whatever the batch.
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
    """

    def __init__(self, K, points_O, X_WO, image_bounds, *, noise_std=0.0, seed=0, period_s=0.04):
        super().__init__()
        seed = np.asarray(seed, dtype=object) if np.ndim(seed) else seed
        sizes = {
            "K": _per_task("K", K, 2, (3, 3)),
            "points_O": _per_task("points_O", points_O, 2),
            "X_WO": _per_task("X_WO", X_WO, 2, (4, 4)),
            "image_bounds": _per_task("image_bounds", image_bounds, 2, (2, 2)),
            "noise_std": _per_task("noise_std", noise_std, 0),
            "seed": _per_task("seed", seed, 0),
        }
        stacked = {name: m for name, m in sizes.items() if m is not None}
        if len(set(stacked.values())) > 1:
            listed = ", ".join(f"{name} has {m}" for name, m in stacked.items())
            raise ValueError(
                f"CameraProjection: the stacked arguments disagree on the number of tasks "
                f"({listed}); give each argument for one task or stacked with the same M"
            )
        self._M = M = next(iter(stacked.values()), 1)

        def tasks(name, value):  # the argument per task, with its name for messages
            if sizes[name] is None:
                return [(name, value)] * M
            return [(f"{name}[{m}]", value[m]) for m in range(M)]

        K = np.array([validate_intrinsics(k, n) for n, k in tasks("K", K)])
        P = np.array([validate_target_points(p, n) for n, p in tasks("points_O", points_O)])
        X = np.array([np.asarray(x, dtype=float) for _, x in tasks("X_WO", X_WO)])
        bounds = np.array([np.asarray(b, dtype=float) for _, b in tasks("image_bounds",
                                                                        image_bounds)])
        for name, value in (("X_WO", X), ("image_bounds", bounds)):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"CameraProjection: {name} contains NaN or inf")
        std = np.array([float(s) for _, s in tasks("noise_std", noise_std)])
        bad = [f"{n}={s}" for (n, _), s in zip(tasks("noise_std", noise_std), std, strict=True)
               if not (np.isfinite(s) and s >= 0.0)]
        if bad:
            raise ValueError(f"noise_std must be >= 0, got {', '.join(bad)}")
        try:
            seeds = seed_array([s for _, s in tasks("seed", seed)])
        except ValueError as err:
            raise ValueError(f"CameraProjection: seed: {err}") from None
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
        value.set_value((p_C, camera_image(self._K, p_C)))

    def _calc_features(self, context, output):
        p = self._p_C.Eval(context)[1].reshape(self._M, -1)
        if self._noisy:
            frame = int(round(context.get_time() / self._period))
            p = p + self._noise_std * standard_normal_frames(self._streams, frame, p.shape[1])
        output.SetFromVector(p.reshape(-1))

    def _calc_depth(self, context, output):
        output.SetFromVector(self._p_C.Eval(context)[0][..., 2].ravel())

    def _calc_visible(self, context, output):
        p_C, image = self._p_C.Eval(context)
        output.SetFromVector(visibility(self._K, p_C, self._bounds, image).ravel() * 1.0)
