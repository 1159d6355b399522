"""Pinhole camera observing the target points (the image measurement)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer

from ..math.projection import (
    camera_image,
    frame_noise,
    validate_intrinsics,
    validate_target_points,
    visibility,
)

__all__ = ["CameraProjection"]


class CameraProjection(LeafSystem):
    """Projects the target points into the image from the camera pose.

    .. pydrake_system::

        name: CameraProjection
        input_ports:
        - X_WC
        output_ports:
        - features
        - depth
        - visible

    - ``X_WC`` (abstract ``RigidTransform``): camera pose in the world.
    - ``features`` (2N): measured image points ``[u1, v1, ...]`` in the true K's coordinates,
      plus optional Gaussian noise (deterministic per camera frame ``round(t / period)``).
    - ``depth`` (N): true depths ``Z`` along the optical axis [m] — ground truth, for metrics
      and oracle modes only.
    - ``visible`` (N): 1 when the point is in front of the camera and inside the image bounds.

    Parameters
    ----------
    K : (3, 3) true intrinsics. points_O : (N, 3) target points in the object frame [m].
    X_WO : (4, 4) target pose in the world. image_bounds : (2, 2) image bounds.
    noise_std : std of the image noise (image units). seed : noise seed.
    period_s : camera frame period [s] (indexes the noise samples).
    """

    def __init__(self, K, points_O, X_WO, image_bounds, *, noise_std=0.0, seed=0, period_s=0.04):
        super().__init__()
        self._K = validate_intrinsics(K)
        P = validate_target_points(points_O)
        self._P_W = (np.asarray(X_WO, float)[:3, :3] @ P.T).T + np.asarray(X_WO, float)[:3, 3]
        self._P_W_T = np.ascontiguousarray(self._P_W.T)
        self._identity = RigidTransform()
        self._bounds = np.asarray(image_bounds, dtype=float)
        if noise_std < 0.0 or not np.isfinite(noise_std):
            raise ValueError(f"noise_std must be >= 0, got {noise_std}")
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self._noise_std, self._seed, self._period = float(noise_std), int(seed), float(period_s)
        n = len(P)
        self._pose = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        # (points in the camera frame, noise-free image), computed once per pose for the outputs
        self._p_C = self.DeclareCacheEntry(
            "p_C",
            ValueProducer(
                allocate=AbstractValue.Make((np.zeros((n, 3)), np.zeros((n, 2)))).Clone,
                calc=self._calc_points_C,
            ),
            {self._pose.ticket()},
        )
        self.DeclareVectorOutputPort("features", 2 * n, self._calc_features)
        self.DeclareVectorOutputPort("depth", n, self._calc_depth)
        self.DeclareVectorOutputPort("visible", n, self._calc_visible)

    @property
    def num_points(self) -> int:
        return self._P_W.shape[0]

    def _calc_points_C(self, context, value) -> None:
        X_CW = self._pose.Eval(context).InvertAndCompose(self._identity)
        p_C = X_CW.multiply(self._P_W_T).T
        value.set_value((p_C, camera_image(self._K, p_C)))

    def _points_C(self, context) -> np.ndarray:
        return self._p_C.Eval(context)[0]

    def _calc_features(self, context, output):
        p = self._p_C.Eval(context)[1].ravel()
        if self._noise_std > 0.0:
            frame = int(round(context.get_time() / self._period))
            p = p + frame_noise(self._noise_std, self._seed, frame, p.size)
        output.SetFromVector(p)

    def _calc_depth(self, context, output):
        output.SetFromVector(self._points_C(context)[:, 2])

    def _calc_visible(self, context, output):
        p_C, image = self._p_C.Eval(context)
        output.SetFromVector(visibility(self._K, p_C, self._bounds, image) * 1.0)
