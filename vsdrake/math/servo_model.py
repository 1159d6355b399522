"""What the adaptive IBVS controller knows and holds, for M >= 1 tasks (numpy only):
:class:`ServoModel` (images, plane normals, K), :class:`ServoState` (its state between two
frames) and :func:`initial_state`. Every array has a leading task axis; one task's arrays
without it are accepted where a model is built (a batch of one)."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .homography import (
    depth_ratios,
    euclidean_homography,
    four_point_basis_batch,
    frame_depth_ratios_batch,
)
from .projection import interaction_matrix_normalized, normalize
from .servo_config import ControllerConfig

__all__ = ["ServoModel", "ServoState", "initial_state"]


def _rows(a, shape) -> np.ndarray:
    """``a`` as float with a leading task axis (a single task's value gets one)."""
    a = np.asarray(a, dtype=float)
    return a.reshape((-1,) + shape) if a.ndim == len(shape) + 1 else a.reshape((1,) + shape)


@dataclass(frozen=True)
class ServoModel:
    """What the controller knows, for M >= 1 tasks: images and the scaled reconstruction,
    never ground truth.

    Attributes
    ----------
    K : (M, 3, 3) intrinsics the controller believes.
    p_initial : (M, N, 2) initial images; m_initial : (M, N, 3) their normalised rays.
    n_i : (M, 3) plane normals in the initial camera frames (homography decomposition).
    zeta_desired : (M, N) desired-view depth ratios ``Z_j^f / d_i`` (for the ``constant`` mode).

    One task's arrays without the task axis are accepted (a batch of one).
    """

    K: np.ndarray
    p_initial: np.ndarray
    m_initial: np.ndarray
    n_i: np.ndarray
    zeta_desired: np.ndarray

    def __post_init__(self):
        n = np.asarray(self.p_initial).shape[-2]
        for name, shape in (("K", (3, 3)), ("p_initial", (n, 2)), ("m_initial", (n, 3)),
                            ("n_i", (3,)), ("zeta_desired", (n,))):
            object.__setattr__(self, name, _rows(getattr(self, name), shape))
        c = np.einsum("mnk,mk->mn", self.m_initial, self.n_i)
        if not np.all(c > 0.0):
            raise ValueError("ServoModel: a target point is behind the initial camera for n_i")
        K = self.K
        object.__setattr__(self, "_c_initial", c)
        # per-task intrinsics as (M, 1) columns, broadcast over the points
        ij = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2))
        object.__setattr__(self, "_k", tuple(K[:, i, j, None].copy() for i, j in ij))
        object.__setattr__(self, "_k3", tuple(K[:, i, j, None, None].copy() for i, j in ij))
        basis_inv = None
        if self.num_points == 4:
            basis, ok = four_point_basis_batch(self.m_initial)
            if not ok.all():
                raise ValueError("image: three collinear or repeated points (target seen "
                                 "edge-on)")
            basis_inv = np.linalg.inv(basis)
        object.__setattr__(self, "_basis_inv", basis_inv)

    @property
    def num_points(self) -> int:
        return self.p_initial.shape[1]

    @property
    def num_tasks(self) -> int:
        return self.p_initial.shape[0]

    def normalize(self, p: np.ndarray) -> np.ndarray:
        """Image points (M, N, 2) to normalised coordinates (M, N, 2), each task with its K
        (:func:`~vsdrake.math.projection.normalize`)."""
        return normalize(self.K, p)

    def interaction(self, x_n: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """Interaction matrices (M, 2N, 6) in each task's image coordinates, from normalised
        points ``x_n`` (M, N, 2) and depths ``Z`` (M, N)
        (:func:`~vsdrake.math.projection.interaction_matrix`)."""
        L = interaction_matrix_normalized(x_n, Z).reshape(self.num_tasks, -1, 2, 6)
        fx, s, _, fy, _ = self._k3
        L[:, :, 0] *= fx
        L[:, :, 0] += s * L[:, :, 1]
        L[:, :, 1] *= fy
        return L.reshape(self.num_tasks, -1, 6)

    def focal_scale(self) -> np.ndarray:
        """(M, 1, 2) ``[f_x, f_y]``: image error to normalised error."""
        return np.stack([self._k[0], self._k[3]], axis=-1)

    def depth_ratios(self, p: np.ndarray, x_n: np.ndarray | None = None):
        """``Z_j / d_i`` (M, N) of the points in current images ``p`` (M, N, 2), from the
        homography initial -> current (docs/method.md §5), and ``why`` (M,): 0 where valid,
        else a key of :data:`~vsdrake.math.homography.FRAME_RATIO_FAULTS` (degenerate view).
        ``x_n``: the images normalised already (:meth:`normalize`), if at hand."""
        x_n = self.normalize(p) if x_n is None else x_n
        m = np.ones(x_n.shape[:-1] + (3,))
        m[..., :2] = x_n
        if self._basis_inv is not None:
            return frame_depth_ratios_batch(self._basis_inv, self.m_initial, self._c_initial, m)
        zeta, why = np.ones(x_n.shape[:-1]), np.zeros(len(p), dtype=int)
        for i in range(len(p)):  # N != 4: the DLT, task by task
            try:
                H = euclidean_homography(self.K[i], self.p_initial[i], p[i])
                zeta[i] = depth_ratios(H, self.m_initial[i], self.n_i[i])
            except ValueError:
                why[i] = 3
        return zeta, why

    def take(self, idx: np.ndarray) -> ServoModel:
        """The tasks ``idx`` (indices or a boolean mask) as a model of their own (the derived
        per-task constants are sliced, not recomputed)."""
        out = object.__new__(ServoModel)
        for f in fields(self):
            object.__setattr__(out, f.name, getattr(self, f.name)[idx])
        object.__setattr__(out, "_c_initial", self._c_initial[idx])
        object.__setattr__(out, "_k", tuple(k[idx] for k in self._k))
        object.__setattr__(out, "_k3", tuple(k[idx] for k in self._k3))
        object.__setattr__(out, "_basis_inv",
                           None if self._basis_inv is None else self._basis_inv[idx])
        return out

    @classmethod
    def stack(cls, models) -> ServoModel:
        """One model of the tasks of several models (same number of points)."""
        models = list(models)
        return cls(*(np.concatenate([getattr(m, f.name) for m in models]) for f in fields(cls)))

    @classmethod
    def from_views(cls, K, p_initial, n_i, H_if) -> ServoModel:
        """One task, from the initial image, the plane normal and the homography initial ->
        desired."""
        p_initial = np.asarray(p_initial, dtype=float)
        m = np.column_stack([normalize(K, p_initial), np.ones(len(p_initial))])
        return cls(
            np.asarray(K, float), p_initial, m, np.asarray(n_i, float), depth_ratios(H_if, m, n_i)
        )


@dataclass(frozen=True)
class ServoState:
    """Discrete state of the controller between two frames, for M tasks.

    Attributes
    ----------
    V_WC_C : (M, 6) twist commands ``[omega; v]`` held over the next frame.
    time_scale : (M,) ``beta`` in ``[0, 1]``, the rate at which the reference advances.
    theta_hat : (M,) estimates of ``1/d_i`` [1/m] (``plane`` mode; kept for the others).
    rho_hat : (M, N) per-point inverse depths [1/m] (``point`` mode).
    s_hat : (M, N, 2) observer's predicted normalised features for the next frame.
    depth_estimate : (M, N) depths used at the last update [m].
    zeta : (M, N) filtered depth ratios (``plane`` mode under noise; NaN before the first
        frame).
    zeta_var : (M,) their variance (of ``log zeta``).
    rest_frames : (M,) frames since the error settled at the noise level (gain averaging).
    x_prev : (M, N, 2) normalised features of the last frame (NaN before the first).
    rls_info : (M,) information of the least-squares estimate of ``theta`` under noise [m^2].
    """

    V_WC_C: np.ndarray
    time_scale: np.ndarray
    theta_hat: np.ndarray
    rho_hat: np.ndarray
    s_hat: np.ndarray
    depth_estimate: np.ndarray
    zeta: np.ndarray
    zeta_var: np.ndarray
    rest_frames: np.ndarray
    x_prev: np.ndarray
    rls_info: np.ndarray

    def take(self, idx) -> ServoState:
        """The tasks ``idx`` (indices or a boolean mask)."""
        return ServoState(*(getattr(self, f.name)[idx] for f in fields(self)))

    def put(self, idx, part: ServoState) -> ServoState:
        """A copy with the tasks ``idx`` replaced by those of ``part``."""
        out = {}
        for f in fields(self):
            a = getattr(self, f.name).copy()
            a[idx] = getattr(part, f.name)
            out[f.name] = a
        return ServoState(**out)


def initial_state(model: ServoModel, config: ControllerConfig) -> ServoState:
    """State before the first frame: at rest, depths from the scaled reconstruction and ``d^_i``."""
    c = model._c_initial  # Z_j / d_i = 1 / c_j
    d_hat = config.distance_guess_m
    M, n = model.num_tasks, model.num_points
    return ServoState(
        V_WC_C=np.zeros((M, 6)),
        time_scale=np.ones(M),
        theta_hat=np.full(M, 1.0 / d_hat),
        rho_hat=c / d_hat,
        s_hat=model.m_initial[:, :, :2].copy(),
        depth_estimate=d_hat / c,
        zeta=np.full((M, n), np.nan),
        zeta_var=np.zeros(M),
        rest_frames=np.zeros(M),
        x_prev=np.full((M, n, 2), np.nan),
        rls_info=np.full(M, d_hat * d_hat),  # prior: theta = 1/d^ with a std of 1/d^
    )
