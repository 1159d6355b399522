"""The estimation side of a lens: detected (distorted) points undistorted with the believed
calibration, so that the controller works in pinhole image coordinates."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from vsdrake.geometry.distortion import as_coefficients, undistort_pixels_lenient
from vsdrake.geometry.projection import validate_intrinsics

__all__ = ["FeatureUndistortion"]


class FeatureUndistortion(LeafSystem):
    """Undistorts M tasks' measured image points with each task's believed lens.

    .. pydrake_system::

        name: FeatureUndistortion
        input_ports:
        - features
        output_ports:
        - features

    - ``features`` (input, 2MN): the camera's points ``[u1 v1 ...]`` per task, task-major, in
      distorted (raw) image coordinates of the true K, as detected.
    - ``features`` (output, 2MN): ``K^ [undistort(K^-1 p, d^), 1]`` with the believed
      intrinsics ``K^`` and lens ``d^`` (:func:`~vsdrake.geometry.distortion.undistort_pixels`):
      the undistorted image coordinates the planner and the controller work in. A task
      without a lens passes through; a point the believed model cannot invert (beyond its
      fold, far outside the image) keeps its raw coordinates.

    Parameters
    ----------
    K : (3, 3) or (M, 3, 3) believed intrinsics.
    distortion : (5,) or (M, 5) believed ``[k1, k2, p1, p2, k3]`` (rows of zeros: no lens).
    num_points : int
        N, the points per task.
    """

    def __init__(self, K, distortion, num_points: int):
        super().__init__()
        K = np.asarray(K, dtype=float)
        coeffs = np.asarray(distortion, dtype=float)
        K = K[None] if K.ndim == 2 else K
        coeffs = coeffs[None] if coeffs.ndim == 1 else coeffs
        if len(K) != len(coeffs):
            raise ValueError(f"FeatureUndistortion: K is given for {len(K)} tasks, the "
                             f"distortion for {len(coeffs)}")
        self._K = np.array([validate_intrinsics(k, f"K[{m}]") for m, k in enumerate(K)])
        self._coeffs = np.array([as_coefficients(c, f"distortion[{m}]")
                                 for m, c in enumerate(coeffs)])
        self._lensed = np.flatnonzero(self._coeffs.any(axis=1))
        self._n = int(num_points)
        size = 2 * self._n * len(K)
        self._features = self.DeclareVectorInputPort("features", size)
        self.DeclareVectorOutputPort("features", size, self._calc_features)

    @property
    def num_tasks(self) -> int:
        return len(self._K)

    def _calc_features(self, context, output):
        p = np.array(self._features.Eval(context)).reshape(len(self._K), self._n, 2)
        for m in self._lensed:
            p[m] = undistort_pixels_lenient(p[m], self._K[m], self._coeffs[m])
        output.SetFromVector(p.reshape(-1))
