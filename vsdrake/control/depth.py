"""On-line depth estimation for the interaction matrix (docs/method.md §5, §10; numpy only).

All laws work in normalised image coordinates ``x_n = K^{-1} p~`` with the body twist
``V = [omega; v]`` applied over the last frame. A point obeys ``dx_n/dt = rho a + b`` with
``rho = 1/Z``, ``a = (-v_x + x v_z, -v_y + y v_z)`` and ``b`` the rotational flow.

``plane`` (law L2, default)
    The coplanar points' depth ratios ``zeta_j = Z_j/d_i`` are measured every frame from the
    homography initial -> current image; only the scalar ``theta = 1/d_i`` is estimated: by
    recursive least squares on the frame-to-frame image motion (:func:`plane_rls_update`, the
    controller's default, with exact images too) or with a normalised-gradient observer
    driven by the image prediction error (:func:`plane_correct`, slow while the camera starts
    moving: docs/method.md §10, "The mirror branch").
``point`` (law L1)
    A per-point inverse-depth observer (De Luca-Oriolo-Robuffo Giordano type).

Under image noise (a known noise level ``sigma`` in normalised units, 0 = exact images) the
plane law is made noise-aware:

* the measured ratios are filtered (:func:`filter_depth_ratios`): a scalar Kalman filter on
  ``log zeta_j`` predicted with the depth kinematics, whose measurement variance grows as the
  current image shrinks (the initial -> current homography is worse conditioned for a small
  image: the ratios' relative error is about ``sigma`` over the image's RMS radius);
* ``theta`` is a recursive least-squares estimate from the frame-to-frame image motion
  (:func:`plane_rls_update`), each frame weighted by its excitation against the noise, so
  image noise at rest or at low speed does not drive ``theta`` while slow motions still add
  up.

Each observer is a pair of pure functions: ``*_correct`` (innovation of the new frame, using
the twist applied over the frame that just ended) and ``*_predict`` (propagation over the next
frame with the new command).

The controller sees them as depth laws, objects that own their state (:class:`DepthLaw`, built
by :func:`make_depth_law` from the ``depth_mode``): :class:`PlaneLaw` (``plane``, least squares;
:class:`PlaneGradientLaw` with the gradient observer), :class:`PointLaw` (``point``),
:class:`TrueDepthLaw` (``true``, an oracle) and :class:`ConstantDepthLaw` (``constant``, the
desired view's depths from the scaled reconstruction). A law holds only its settings; its state
for M tasks is a :class:`LawState` (:class:`PlaneState`, :class:`PlaneGradientState`,
:class:`PointState`, :class:`NoState`) with a leading task axis on every field.

Every function works on one task or on a stack of tasks: arrays carry optional leading task
axes (``x_n`` (..., N, 2), ``V`` (..., 6), ``zeta`` (..., N), scalars per task (...,)), and
nothing is reduced across them, so a task's estimate never depends on its batch-mates.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import ClassVar, NamedTuple

import numpy as np

from vsdrake.geometry.se3 import exp_twists
from vsdrake.vision.homography import FRAME_RATIO_FAULTS

__all__ = [
    "DEPTH_LAWS",
    "DepthFrame",
    "DepthLaw",
    "LawState",
    "PlaneLaw",
    "PlaneGradientLaw",
    "PlaneState",
    "PlaneGradientState",
    "PointLaw",
    "PointState",
    "TrueDepthLaw",
    "ConstantDepthLaw",
    "NoState",
    "make_depth_law",
    "ObserverGains",
    "translational_regressor",
    "rotational_flow",
    "plane_correct",
    "plane_predict",
    "point_correct",
    "plane_rls_update",
    "filter_depth_ratios",
    "ratio_noise_var",
    "point_predict",
]


@dataclass(frozen=True)
class ObserverGains:
    """Gains of the depth observers (defaults of docs/method.md §10).

    Attributes
    ----------
    k_s : float
        Image-prediction gain [1/s].
    gamma0 : float
        Adaptation gain [1/s^2]; ``k_s^2/4`` gives critical damping.
    eps : float
        Regulariser of the normalised gain [(m/s)^2].
    a_min : float
        Dead zone on the translational excitation ``|a|`` [m/s].
    min_depth_m, max_depth_m : float
        Projection bounds of the estimated depths [m].
    """

    k_s: float = 10.0
    gamma0: float = 25.0
    eps: float = 0.05**2
    a_min: float = 0.02
    min_depth_m: float = 0.05
    max_depth_m: float = 20.0

    def __post_init__(self):
        for key in ("k_s", "gamma0", "eps", "min_depth_m"):
            if not getattr(self, key) > 0.0:
                raise ValueError(f"ObserverGains.{key} must be > 0, got {getattr(self, key)}")
        if not self.max_depth_m > self.min_depth_m:
            raise ValueError("ObserverGains.max_depth_m must exceed min_depth_m")
        if self.a_min < 0.0:
            raise ValueError("ObserverGains.a_min must be >= 0")


def _lead(x) -> np.ndarray:
    """A per-task scalar (float or (...,) array) as an array."""
    return np.asarray(x, dtype=float)


def translational_regressor(x_n: np.ndarray, V: np.ndarray) -> np.ndarray:
    """The translational regressor ``a_j = (-v_x + x_j v_z, -v_y + y_j v_z)``.

    Parameters
    ----------
    x_n : (..., N, 2) array
        Normalised image points.
    V : (..., 6) array
        Twists ``[omega; v]`` [rad/s, m/s].

    Returns
    -------
    numpy.ndarray
        (..., N, 2) regressors [m/s] (the image motion is ``rho a + b``).
    """
    v = np.asarray(V, dtype=float)[..., None, 3:]
    a = x_n * v[..., 2:3]
    a -= v[..., :2]
    return a


def rotational_flow(x_n: np.ndarray, V: np.ndarray) -> np.ndarray:
    """The image motion ``b`` of normalised points due to the angular velocity.

    Parameters
    ----------
    x_n : (..., N, 2) array
        Normalised image points.
    V : (..., 6) array
        Twists ``[omega; v]`` [rad/s, m/s] (only ``omega`` is used).

    Returns
    -------
    numpy.ndarray
        (..., N, 2) rates [1/s].
    """
    w = np.asarray(V, dtype=float)[..., None, :3]
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    x, y = x_n[..., 0], x_n[..., 1]
    xy = x * y
    out = np.empty(x_n.shape)
    out[..., 0] = xy * wx - (1.0 + x * x) * wy + y * wz
    out[..., 1] = (1.0 + y * y) * wx - xy * wy - x * wz
    return out


def plane_rls_update(info, theta_hat, x_prev, zeta_prev, x_n, V_prev, dt, sigma, forget_s=30.0):
    """One frame of the recursive least-squares estimate of ``theta = 1/d_i`` (plane law
    under image noise).

    The previous frame's points ``P_j = (zeta_j / theta) [x_j; 1]`` moved under the twist
    ``V_prev`` held over ``dt`` (the exact rigid motion :func:`~vsdrake.geometry.se3.exp_twists`)
    predict this frame's image ``x^(theta)``; the measurement ``x_n`` gives the linearised
    regression ``x_n - x^(theta^) = h (theta - theta^)``, ``h = dx^/dtheta``, whose noise is
    the difference of two frames' noise (variance ``2 sigma^2``). Information accumulates
    over the frames (faded with the time constant ``forget_s`` [s]): slow motions contribute
    little per frame but add up, and a camera at rest adds nothing, so noise cannot drive
    the estimate.

    Parameters
    ----------
    info : float or (...,) array
        Accumulated information about ``theta`` [m^2] (a prior ``theta^`` with std
        ``theta^`` is ``1 / theta^2``).
    theta_hat : float or (...,) array
        Current estimate [1/m].
    x_prev : (..., N, 2) array
        Normalised features of the previous frame.
    zeta_prev : (..., N) array
        Depth ratios of the previous frame.
    x_n : (..., N, 2) array
        Normalised features of this frame.
    V_prev : (..., 6) array
        Twist over the frame [rad/s, m/s].
    dt : float
        Frame period [s].
    sigma : float or (...,) array
        Image noise std (normalised units, > 0).
    forget_s : float
        Time constant of the fading of the information [s].

    Returns
    -------
    info, theta_hat : (...,) arrays
        The updated information [m^2] and estimate [1/m].
    """
    R, p = exp_twists(V_prev, dt)
    th = _lead(theta_hat)
    m = np.empty(x_prev.shape[:-1] + (3,))
    m[..., :2], m[..., 2] = x_prev, 1.0
    P = (zeta_prev / th[..., None])[..., None] * m
    Q = (P - p[..., None, :]) @ R  # rows: R^T (P_j - p)
    dQ = -(P @ R) / th[..., None, None]
    pred = Q[..., :2] / Q[..., 2:]
    h = (dQ[..., :2] - pred * dQ[..., 2:]) / Q[..., 2:]
    y = x_n - pred
    w = 1.0 / (2.0 * _lead(sigma) ** 2)
    info = max(0.0, 1.0 - dt / forget_s) * _lead(info) + w * np.sum(h * h, axis=(-2, -1))
    return info, th + w * np.sum(h * y, axis=(-2, -1)) / info


def ratio_noise_var(x_n: np.ndarray, sigma, factor: float = 2.0):
    """Variance of the relative error of the measured depth ratios from one frame.

    The initial -> current homography's conditioning falls with the size of the current
    image: the relative error of ``zeta_j`` is about ``factor * sigma / r`` with ``r`` the RMS
    radius of the current normalised points about their centroid.

    Parameters
    ----------
    x_n : (..., N, 2) array
        Normalised features of the frame.
    sigma : float or (...,) array
        Image noise std (normalised units).
    factor : float
        The error's factor.

    Returns
    -------
    numpy.ndarray
        (...,) variances (of ``log zeta``, dimensionless).
    """
    d = x_n - x_n.mean(axis=-2, keepdims=True)
    r = np.sqrt(np.mean(np.sum(d * d, axis=-1), axis=-1))
    return (factor * _lead(sigma) / np.maximum(r, 1e-9)) ** 2


def filter_depth_ratios(
    zeta_prev, var_prev, zeta_meas, x_n, V_prev, theta_hat, dt, sigma, rate_noise: float = 0.05
):
    """One step of the Kalman filter of the depth ratios in ``log zeta`` (plane law, noise).

    Parameters
    ----------
    zeta_prev : (..., N) array
        Filtered ratios of the previous frame (NaN: none yet, take the measurement).
    var_prev : float or (...,) array
        Their variance (relative, i.e. of ``log zeta``).
    zeta_meas : (..., N) array or None
        Ratios measured in this frame (homography initial -> current), or None / NaN where
        the frame gives none (a noisy, inconsistent homography): prediction only.
    x_n : (..., N, 2) array
        Normalised features of this frame.
    V_prev : (..., 6) array
        Twist applied over the frame that just ended [rad/s, m/s].
    theta_hat : float or (...,) array
        Estimate of ``1/d_i`` [1/m].
    dt : float
        Frame period [s].
    sigma : float or (...,) array
        Image noise std in normalised units (0: no filtering, the measurement is returned).
    rate_noise : float
        Process noise of ``log zeta``: ``rate_noise * dt * (|v| theta / zeta + |omega|)``
        per frame (the prediction uses the uncertain ``theta``).

    Returns
    -------
    zeta : (..., N) array
        Filtered ratios.
    var : (...,) array
        Their variance.

    Raises
    ------
    ValueError
        A task with neither a measurement nor (under noise) a previous estimate.
    """
    zeta_prev = np.asarray(zeta_prev, dtype=float)
    if zeta_meas is None:
        zeta_meas = np.full(zeta_prev.shape, np.nan)
    zeta_meas = np.asarray(zeta_meas, dtype=float)
    sigma = _lead(sigma)
    have_prev = np.all(np.isfinite(zeta_prev), axis=-1)
    have_meas = np.all(np.isfinite(zeta_meas), axis=-1) & np.all(zeta_meas > 0.0, axis=-1)
    filt = (sigma > 0.0) & have_prev
    if np.any(~have_meas & ~filt):
        raise ValueError("depth ratios: no measurement and no previous estimate")
    meas = np.where(have_meas[..., None], zeta_meas, 1.0)
    R = ratio_noise_var(x_n, np.where(sigma > 0.0, sigma, 0.0))
    if not np.any(filt):
        return meas, R
    V_prev = np.asarray(V_prev, dtype=float)
    w, v = V_prev[..., :3], V_prev[..., 3:]
    prev = np.where(have_prev[..., None], zeta_prev, 1.0)
    Z = prev / _lead(theta_hat)[..., None]
    dlog = -v[..., 2:3] / Z - (x_n[..., 1] * w[..., 0:1] - x_n[..., 0] * w[..., 1:2])
    log_pred = np.log(prev) + dt * dlog
    q = (
        rate_noise
        * dt
        * (np.linalg.norm(v, axis=-1) * np.max(1.0 / Z, axis=-1) + np.linalg.norm(w, axis=-1))
    )
    var_pred = _lead(var_prev) + q * q + 1e-12
    gain = np.where(have_meas, var_pred / (var_pred + np.where(have_meas, R, 1.0)), 0.0)
    log_z = log_pred + gain[..., None] * (np.log(meas) - log_pred)
    zeta = np.where(filt[..., None], np.exp(log_z), meas)
    var = np.where(filt, (1.0 - gain) * var_pred, R)
    return zeta, var


def plane_correct(theta_hat, s_hat, x_n, zeta, V_prev, dt, gains: ObserverGains):
    """Correct ``theta^ = 1/d^_i`` with the innovation of the new frame (law L2).

    Parameters
    ----------
    theta_hat : float or (...,) array
        Current estimate of ``1/d_i`` [1/m].
    s_hat : (..., N, 2) array
        Predicted normalised features for this frame.
    x_n : (..., N, 2) array
        Measured normalised features.
    zeta : (..., N) array
        Measured depth ratios ``Z_j/d_i`` (from the homography initial -> current).
    V_prev : (..., 6) array
        Twist applied over the frame that just ended [rad/s, m/s].
    dt : float
        Frame period [s].
    gains : ObserverGains
        Gains and depth bounds.

    Returns
    -------
    theta_hat : (...,) array
        Corrected, and projected on values for which the depths ``zeta/theta^`` stay inside
        the bounds [1/m].
    innovation : (..., N, 2) array
        ``x_n - s_hat``.
    """
    innovation = x_n - s_hat
    a = translational_regressor(x_n, V_prev)
    excited = (a * a).sum(axis=-1).max(axis=-1) > gains.a_min * gains.a_min
    theta = _lead(theta_hat)
    if excited.any():
        phi = a / zeta[..., None]
        gamma = gains.gamma0 / (gains.eps + (phi * phi).sum(axis=(-2, -1)))
        step = dt * gamma * (phi * innovation).sum(axis=(-2, -1))
        theta = theta + np.where(excited, step, 0.0)
    lo = zeta.max(axis=-1) / gains.max_depth_m
    hi = zeta.min(axis=-1) / gains.min_depth_m
    return np.clip(theta, lo, np.maximum(lo, hi)), innovation


def plane_predict(theta_hat, s_hat, innovation, x_n, zeta, V, dt, gains: ObserverGains):
    """Predicted normalised features for the next frame under the new twists (law L2).

    Parameters
    ----------
    theta_hat : float or (...,) array
        Estimate of ``1/d_i`` [1/m].
    s_hat, innovation, x_n : (..., N, 2) arrays
        This frame's prediction, its innovation ``x_n - s_hat`` and the measured features.
    zeta : (..., N) array
        This frame's depth ratios.
    V : (..., 6) array
        The new twists [rad/s, m/s].
    dt : float
        Frame period [s].
    gains : ObserverGains
        Gains (``k_s``).

    Returns
    -------
    numpy.ndarray
        (..., N, 2) predicted normalised features.
    """
    flow = translational_regressor(x_n, V)
    flow *= (_lead(theta_hat)[..., None] / zeta)[..., None]
    flow += rotational_flow(x_n, V)
    flow += gains.k_s * innovation
    flow *= dt
    return s_hat + flow


def point_correct(rho_hat, s_hat, x_n, V_prev, dt, gains: ObserverGains):
    """Correct the per-point inverse depths ``rho^_j`` with a new frame (law L1).

    Parameters
    ----------
    rho_hat : (..., N) array
        Inverse depths [1/m].
    s_hat, x_n : (..., N, 2) arrays
        Predicted and measured normalised features.
    V_prev : (..., 6) array
        Twist applied over the frame that just ended [rad/s, m/s].
    dt : float
        Frame period [s].
    gains : ObserverGains
        Gains and depth bounds.

    Returns
    -------
    rho_hat : (..., N) array
        Corrected, projected on the depth bounds [1/m].
    innovation : (..., N, 2) array
        ``x_n - s_hat``.
    """
    innovation = x_n - s_hat
    a = translational_regressor(x_n, V_prev)
    a2 = np.sum(a * a, axis=-1)
    gamma = np.where(np.sqrt(a2) > gains.a_min, gains.gamma0 / (gains.eps + a2), 0.0)
    rho_hat = rho_hat + dt * gamma * np.sum(a * innovation, axis=-1)
    return np.clip(rho_hat, 1.0 / gains.max_depth_m, 1.0 / gains.min_depth_m), innovation


def point_predict(rho_hat, s_hat, innovation, x_n, V, dt, gains: ObserverGains):
    """Propagate ``(rho^, s^)`` over the next frame under the twists ``V`` (..., 6).

    Uses ``d rho/dt = rho^2 v_z + rho (y omega_x - x omega_y)``; propagated as ``Z`` (linear in
    ``Z``) for robustness at close range (docs/method.md §10).

    Parameters
    ----------
    rho_hat : (..., N) array
        Corrected inverse depths [1/m].
    s_hat, innovation, x_n : (..., N, 2) arrays
        This frame's prediction, its innovation and the measured features.
    V : (..., 6) array
        The new twists [rad/s, m/s].
    dt : float
        Frame period [s].
    gains : ObserverGains
        Gains and depth bounds.

    Returns
    -------
    rho_hat : (..., N) array
        Predicted inverse depths [1/m].
    s_hat : (..., N, 2) array
        Predicted normalised features.
    """
    V = np.asarray(V, dtype=float)
    a = translational_regressor(x_n, V)
    s_next = s_hat + dt * (
        rho_hat[..., None] * a + rotational_flow(x_n, V) + gains.k_s * innovation
    )
    Z = 1.0 / rho_hat
    dZ = -V[..., 5:6] - (x_n[..., 1] * V[..., 0:1] - x_n[..., 0] * V[..., 1:2]) * Z
    Z = np.clip(Z + dt * dZ, gains.min_depth_m, gains.max_depth_m)
    return 1.0 / Z, s_next


# ------------------------------------------------------------------ the laws, with their state


class DepthFrame(NamedTuple):
    """What a depth law sees of one camera frame, for M tasks.

    Attributes
    ----------
    p : (M, N, 2) array
        Measured image points (K's image coordinates).
    x_n : (M, N, 2) array
        The same points, normalised.
    V_prev : (M, 6) array
        Twists ``[omega; v]`` that moved the cameras since the last image [rad/s, m/s].
    sigma : (M,) array
        Assumed image noise std in normalised units (0: exact images).
    depth_true : (M, N) array or None
        True depths [m] (the oracle input), None when not given.
    """

    p: np.ndarray
    x_n: np.ndarray
    V_prev: np.ndarray
    sigma: np.ndarray
    depth_true: np.ndarray | None = None


@dataclass(frozen=True)
class LawState:
    """A depth law's state for M tasks: every field an array with a leading task axis.

    ``per_task`` gives each field's shape for one task (``"N"``: the number of points), so
    that a state can be packed in rows of numbers (:meth:`to_rows`, :meth:`from_rows`), e.g.
    in a Drake system's discrete state.
    """

    per_task: ClassVar[dict[str, tuple]] = {}

    def take(self, idx) -> LawState:
        """The tasks ``idx`` (indices or a boolean mask)."""
        return type(self)(*(getattr(self, f.name)[idx] for f in fields(self)))

    def put(self, idx, part: LawState) -> LawState:
        """A copy with the tasks ``idx`` replaced by those of ``part``."""
        out = {}
        for f in fields(self):
            a = getattr(self, f.name).copy()
            a[idx] = getattr(part, f.name)
            out[f.name] = a
        return type(self)(**out)

    @classmethod
    def row_size(cls, num_points: int) -> int:
        """Numbers per task in :meth:`to_rows`."""
        return sum(_per_task_size(shape, num_points) for shape in cls.per_task.values())

    def to_rows(self, num_tasks: int) -> np.ndarray:
        """The state as (M, :meth:`row_size`) numbers, task by task."""
        parts = [np.reshape(getattr(self, name), (num_tasks, -1)) for name in self.per_task]
        return np.concatenate(parts, axis=1) if parts else np.zeros((num_tasks, 0))

    @classmethod
    def from_rows(cls, rows: np.ndarray, num_points: int) -> LawState:
        """The state of :meth:`to_rows` ``rows`` (M, :meth:`row_size`) (views, not copies)."""
        out, i = {}, 0
        for name, shape in cls.per_task.items():
            size = _per_task_size(shape, num_points)
            dims = tuple(num_points if d == "N" else d for d in shape)
            out[name] = rows[:, i : i + size].reshape((len(rows),) + dims)
            i += size
        return cls(**out)


def _per_task_size(shape: tuple, num_points: int) -> int:
    return int(np.prod([num_points if d == "N" else d for d in shape]))


@dataclass(frozen=True)
class PlaneState(LawState):
    """State of :class:`PlaneLaw` for M tasks.

    Attributes
    ----------
    theta_hat : (M,) array
        Estimates of ``1/d_i`` [1/m].
    zeta : (M, N) array
        Depth ratios ``Z_j/d_i`` of the last frame (filtered under noise; NaN before the
        first frame).
    zeta_var : (M,) array
        Their variance (of ``log zeta``; under noise).
    x_prev : (M, N, 2) array
        Normalised features of the last frame (NaN before the first).
    rls_info : (M,) array
        Information of the least-squares estimate of ``theta`` [m^2].
    """

    per_task: ClassVar[dict[str, tuple]] = {
        "theta_hat": (),
        "zeta": ("N",),
        "zeta_var": (),
        "x_prev": ("N", 2),
        "rls_info": (),
    }

    theta_hat: np.ndarray
    zeta: np.ndarray
    zeta_var: np.ndarray
    x_prev: np.ndarray
    rls_info: np.ndarray


@dataclass(frozen=True)
class PlaneGradientState(PlaneState):
    """State of :class:`PlaneGradientLaw`: a :class:`PlaneState` and the observer's image.

    Attributes
    ----------
    s_hat : (M, N, 2) array
        The observer's predicted normalised features for the next frame.
    """

    per_task: ClassVar[dict[str, tuple]] = {**PlaneState.per_task, "s_hat": ("N", 2)}

    s_hat: np.ndarray


@dataclass(frozen=True)
class PointState(LawState):
    """State of :class:`PointLaw` for M tasks.

    Attributes
    ----------
    rho_hat : (M, N) array
        Per-point inverse depths [1/m].
    s_hat : (M, N, 2) array
        The observer's predicted normalised features for the next frame.
    """

    per_task: ClassVar[dict[str, tuple]] = {"rho_hat": ("N",), "s_hat": ("N", 2)}

    rho_hat: np.ndarray
    s_hat: np.ndarray


@dataclass(frozen=True)
class NoState(LawState):
    """The (empty) state of the laws that estimate nothing."""


class DepthLaw:
    """A depth law: ``Z^`` for the interaction matrix, from what the controller sees.

    Each frame the controller calls :meth:`correct` (the depths of that frame and the state
    corrected with it) and, once it has its new twist, :meth:`predict` (the state propagated
    over the next frame). States are :class:`LawState` objects of M tasks; the law itself only
    holds its settings, shared by the tasks.
    """

    #: The ``ControllerConfig.depth_mode`` of the law.
    name: ClassVar[str] = ""
    #: The class of the law's state.
    state_type: ClassVar[type[LawState]] = NoState
    #: True if :meth:`correct` needs :attr:`DepthFrame.depth_true` (an oracle).
    needs_true_depth: ClassVar[bool] = False

    def initial_state(self, model) -> LawState:
        """The state before the first frame.

        Parameters
        ----------
        model : vsdrake.control.servo.ServoModel
            What the controller knows of its M tasks.

        Returns
        -------
        LawState
            The law's state, M tasks.
        """
        return NoState()

    def correct(self, model, state: LawState, frame: DepthFrame):
        """Correct the state with a new frame.

        Parameters
        ----------
        model : vsdrake.control.servo.ServoModel
            What the controller knows of its M tasks.
        state : LawState
            The state predicted for this frame.
        frame : DepthFrame
            The frame.

        Returns
        -------
        Z : numpy.ndarray
            (M, N) depth estimates of the frame's points [m].
        state : LawState
            The corrected state (its prediction for the next frame still to be made).

        Raises
        ------
        ValueError
            The frame does not give what the law needs (see the law).
        """
        raise NotImplementedError

    def predict(self, state: LawState, x_n: np.ndarray, V: np.ndarray) -> LawState:
        """Propagate a corrected state over the next frame.

        Parameters
        ----------
        state : LawState
            The state that :meth:`correct` returned for this frame.
        x_n : (M, N, 2) array
            This frame's normalised features.
        V : (M, 6) array
            The new twists, held until the next image [rad/s, m/s].

        Returns
        -------
        LawState
            The state predicted for the next frame.
        """
        return state

    def inverse_distance(self, state: LawState) -> np.ndarray | None:
        """The estimate of ``1/d_i`` (M,) [1/m] if the law has one, else None."""
        return None


class PlaneLaw(DepthLaw):
    """Law L2: measured depth ratios and a least-squares estimate of ``theta = 1/d_i``.

    Every frame the ratios ``zeta`` come from the homography initial -> current image (under
    noise filtered with :func:`filter_depth_ratios`, and a frame whose homography fails is
    bridged by the filter's prediction); ``theta`` is updated by :func:`plane_rls_update` from
    the motion between the last two frames and projected on the depth bounds. ``Z^ = zeta /
    theta^``.

    Parameters
    ----------
    gains : ObserverGains
        Depth bounds.
    period_s : float
        Frame period ``T`` [s].
    distance_guess_m : float
        Prior ``d^_i`` [m].
    noisy : bool
        Images with noise (the frame's ``sigma`` > 0): filter the ratios, weigh the motion by
        the noise.
    exact_fit_std : float
        With exact images, the per-frame image error the least squares assume (normalised
        units): it only weighs the prior against the first frames of motion.
    """

    name = "plane"
    state_type = PlaneState

    def __init__(
        self,
        gains: ObserverGains,
        period_s: float,
        distance_guess_m: float,
        noisy: bool,
        exact_fit_std: float = 1e-5,
    ):
        self.gains, self.period_s = gains, float(period_s)
        self.distance_guess_m, self.noisy = float(distance_guess_m), bool(noisy)
        self.exact_fit_std = float(exact_fit_std)

    def initial_state(self, model) -> PlaneState:
        d, M, n = self.distance_guess_m, model.num_tasks, model.num_points
        return PlaneState(
            theta_hat=np.full(M, 1.0 / d),
            zeta=np.full((M, n), np.nan),
            zeta_var=np.zeros(M),
            x_prev=np.full((M, n, 2), np.nan),
            rls_info=np.full(M, d * d),
        )  # prior: theta = 1/d^, std 1/d^

    def _ratios(self, model, state: PlaneState, frame: DepthFrame):
        """``(zeta, zeta_var)`` (M, N), (M,) of the frame (module docstring); raises
        ``ValueError`` for a task whose frame gives no ratios and nothing predicts them."""
        zeta_meas, why = model.depth_ratios(frame.p, frame.x_n)
        failed = why != 0
        if failed.any():
            bad = failed & ~(self.noisy & np.isfinite(state.zeta).all(axis=1))
            if bad.any():  # no ratios and nothing to predict them from: the task cannot go on
                i = int(np.flatnonzero(bad)[0])
                raise ValueError(
                    FRAME_RATIO_FAULTS[int(why[i])]
                    + (f" (task {i} of the batch)" if len(bad) > 1 else "")
                )
            zeta_meas[failed] = np.nan  # a noisy frame's homography is inconsistent: predict
        if not self.noisy:  # exact images: the measured ratios as they are
            return zeta_meas, state.zeta_var
        return filter_depth_ratios(
            state.zeta,
            state.zeta_var,
            zeta_meas,
            frame.x_n,
            frame.V_prev,
            state.theta_hat,
            self.period_s,
            frame.sigma,
        )

    def _theta(self, state: PlaneState, frame: DepthFrame, zeta: np.ndarray):
        """``(rls_info, theta_hat)`` (M,): recursive least squares on the frame-to-frame
        motion (with exact images the motion of one frame fixes theta), projected on the
        depth bounds; tasks without a previous frame unchanged."""
        x_n, rls_info, theta_hat = frame.x_n, state.rls_info, state.theta_hat
        ready = np.all(np.isfinite(state.x_prev), axis=(1, 2))
        ready &= np.isfinite(state.zeta).all(axis=1)
        if not np.any(ready):
            return rls_info, theta_hat
        sigma = frame.sigma if self.noisy else np.full_like(frame.sigma, self.exact_fit_std)
        every = ready.all()  # (after the first frame; then no row needs a stand-in)
        x_prev = state.x_prev if every else np.where(ready[:, None, None], state.x_prev, x_n)
        z_prev = state.zeta if every else np.where(ready[:, None], state.zeta, 1.0)
        info, th = plane_rls_update(
            rls_info, theta_hat, x_prev, z_prev, x_n, frame.V_prev, self.period_s, sigma
        )
        lo = np.max(zeta, axis=1) / self.gains.max_depth_m
        hi = np.maximum(lo, np.min(zeta, axis=1) / self.gains.min_depth_m)
        th = np.minimum(np.maximum(th, lo), hi)  # np.clip(th, lo, hi), fewer calls
        if every:
            return info, th
        return np.where(ready, info, rls_info), np.where(ready, th, theta_hat)

    def correct(self, model, state: PlaneState, frame: DepthFrame):
        """``Z^ = zeta / theta^`` of the frame (:meth:`DepthLaw.correct`); raises
        ``ValueError`` when the frame gives no depth ratios (a degenerate view) and nothing
        predicts them."""
        M = len(frame.x_n)
        zeta, zeta_var = self._ratios(model, state, frame)
        rls_info, theta_hat = self._theta(state, frame, zeta)
        new = PlaneState(
            theta_hat=np.asarray(theta_hat, dtype=float).reshape(M),
            zeta=zeta,
            zeta_var=np.asarray(zeta_var, dtype=float).reshape(M),
            x_prev=frame.x_n,
            rls_info=np.asarray(rls_info, dtype=float).reshape(M),
        )
        return zeta / theta_hat[:, None], new

    def inverse_distance(self, state: PlaneState) -> np.ndarray:
        return state.theta_hat


class PlaneGradientLaw(PlaneLaw):
    """Law L2 with the normalised-gradient observer of ``theta`` (:func:`plane_correct`,
    :func:`plane_predict`; exact images only, for comparison: slow while the camera starts
    moving, docs/method.md §10). Parameters as :class:`PlaneLaw` (``noisy`` False)."""

    state_type = PlaneGradientState

    def __init__(self, gains: ObserverGains, period_s: float, distance_guess_m: float):
        super().__init__(gains, period_s, distance_guess_m, noisy=False)

    def initial_state(self, model) -> PlaneGradientState:
        s = super().initial_state(model)
        return PlaneGradientState(
            *(getattr(s, f.name) for f in fields(s)), s_hat=model.m_initial[:, :, :2].copy()
        )

    def correct(self, model, state: PlaneGradientState, frame: DepthFrame):
        """``Z^ = zeta / theta^`` of the frame (:meth:`PlaneLaw.correct`), ``theta^``
        corrected with the innovation of the observer's image."""
        M = len(frame.x_n)
        zeta, _ = self._ratios(model, state, frame)
        theta_hat, _ = plane_correct(
            state.theta_hat, state.s_hat, frame.x_n, zeta, frame.V_prev, self.period_s, self.gains
        )
        new = PlaneGradientState(
            np.asarray(theta_hat, dtype=float).reshape(M),
            zeta,
            state.zeta_var,
            frame.x_n,
            state.rls_info,
            state.s_hat,
        )
        return zeta / theta_hat[:, None], new

    def predict(
        self, state: PlaneGradientState, x_n: np.ndarray, V: np.ndarray
    ) -> PlaneGradientState:
        s_hat = plane_predict(
            state.theta_hat,
            state.s_hat,
            x_n - state.s_hat,
            x_n,
            state.zeta,
            V,
            self.period_s,
            self.gains,
        )
        return PlaneGradientState(
            state.theta_hat, state.zeta, state.zeta_var, state.x_prev, state.rls_info, s_hat
        )


class PointLaw(DepthLaw):
    """Law L1: a per-point inverse-depth observer (:func:`point_correct`,
    :func:`point_predict`).

    Parameters
    ----------
    gains : ObserverGains
        Observer gains and depth bounds.
    period_s : float
        Frame period ``T`` [s].
    distance_guess_m : float
        Prior ``d^_i`` [m]: the initial depths are those of the scaled reconstruction.
    """

    name = "point"
    state_type = PointState

    def __init__(self, gains: ObserverGains, period_s: float, distance_guess_m: float):
        self.gains, self.period_s = gains, float(period_s)
        self.distance_guess_m = float(distance_guess_m)

    def initial_state(self, model) -> PointState:
        return PointState(
            rho_hat=model._c_initial / self.distance_guess_m, s_hat=model.m_initial[:, :, :2].copy()
        )

    def correct(self, model, state: PointState, frame: DepthFrame):
        rho_hat, _ = point_correct(
            state.rho_hat, state.s_hat, frame.x_n, frame.V_prev, self.period_s, self.gains
        )
        return 1.0 / rho_hat, PointState(rho_hat, state.s_hat)

    def predict(self, state: PointState, x_n: np.ndarray, V: np.ndarray) -> PointState:
        rho_hat, s_hat = point_predict(
            state.rho_hat, state.s_hat, x_n - state.s_hat, x_n, V, self.period_s, self.gains
        )
        return PointState(rho_hat, s_hat)


class TrueDepthLaw(DepthLaw):
    """The true depths of every frame: an oracle for comparison only (needs the frame's
    ``depth_true``, the controller's ``depth`` input)."""

    name = "true"
    needs_true_depth = True

    def correct(self, model, state: NoState, frame: DepthFrame):
        if frame.depth_true is None:
            raise ValueError("controller: depth_mode 'true' needs the true depths (oracle input)")
        return np.asarray(frame.depth_true, dtype=float).reshape(frame.x_n.shape[:2]), state


class ConstantDepthLaw(DepthLaw):
    """The desired view's depths ``d^_i zeta_desired`` at every frame (no adaptation).

    Parameters
    ----------
    distance_guess_m : float
        Prior ``d^_i`` [m].
    """

    name = "constant"

    def __init__(self, distance_guess_m: float):
        self.distance_guess_m = float(distance_guess_m)

    def correct(self, model, state: NoState, frame: DepthFrame):
        return self.distance_guess_m * model.zeta_desired, state


#: The depth laws by ``depth_mode``.
DEPTH_LAWS = {law.name: law for law in (PlaneLaw, PointLaw, TrueDepthLaw, ConstantDepthLaw)}


def make_depth_law(
    mode: str,
    *,
    gains: ObserverGains,
    period_s: float,
    distance_guess_m: float,
    noise_std: float,
    theta_estimator: str = "least_squares",
    exact_fit_std: float = 1e-5,
) -> DepthLaw:
    """The depth law of a ``depth_mode``.

    Parameters
    ----------
    mode : str
        A key of :data:`DEPTH_LAWS`.
    gains : ObserverGains
        Observer gains and depth bounds.
    period_s : float
        Frame period [s].
    distance_guess_m : float
        Prior ``d^_i`` [m].
    noise_std : float
        Assumed image noise (any units; only ``> 0`` matters: noise-aware plane law).
    theta_estimator : str
        ``"least_squares"`` or ``"gradient"`` (``plane`` with exact images only).
    exact_fit_std : float
        See :class:`PlaneLaw`.

    Returns
    -------
    DepthLaw
        The law.

    Raises
    ------
    ValueError
        An unknown mode.
    """
    if mode not in DEPTH_LAWS:
        raise ValueError(f"depth_mode must be one of {tuple(DEPTH_LAWS)}, got {mode!r}")
    if mode == "plane":
        noisy = noise_std > 0.0
        if not noisy and theta_estimator == "gradient":
            return PlaneGradientLaw(gains, period_s, distance_guess_m)
        return PlaneLaw(gains, period_s, distance_guess_m, noisy, exact_fit_std)
    if mode == "point":
        return PointLaw(gains, period_s, distance_guess_m)
    if mode == "true":
        return TrueDepthLaw()
    return ConstantDepthLaw(distance_guess_m)
