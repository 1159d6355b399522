"""The adaptive IBVS controller as pure functions: configuration, state and one frame's update.

One call of :func:`servo_step` is what the controller does at each camera frame (period ``T``):

1. validate the measured features ``x`` (NaN/inf are rejected with a message);
2. depth estimates ``Z^`` by the chosen mode (``plane`` = law L2, ``point`` = law L1, ``true``
   = oracle depths, ``constant`` = desired-view depths from the scaled reconstruction);
3. ``J^ = J(x, Z^)``, ``V = J^+ (beta x_d_dot + k (x_d - x))`` within the velocity bounds, where
   ``beta`` slows the reference when the bounds would be exceeded;
4. the observer's prediction for the next frame under the new twist.

Under image noise (``config.noise_std > 0``, the noise the controller believes, in K's image
units) the plane law filters its depth ratios and weights its adaptation by the excitation
(:mod:`~vsdrake.math.depth`), and once the reference is at rest and the image error has been
within ``settle_sigma`` noise standard deviations for ``settle_hold_s``, the feedback gain
falls as ``k / (1 + n k T)`` after ``n`` more such frames (down to ``min_gain``): the camera
then moves by the running mean of the measured error instead of following each frame's noise
(back to ``k`` if the error grows beyond twice that level). Tracking a plan (the reference
twist ``V_desired_scaled`` given), the feedback ``k e`` is inverted
with :func:`~vsdrake.math.control.noise_aware_pinv` (the most likely pose correction given
the noisy error and the prior ``tracking_prior_m`` / ``tracking_prior_rad``), so the
directions that the image barely resolves (a small, far target's tilt/sideways pair) are not
driven by the noise into the target's mirror pose. With exact images (``noise_std == 0``)
nothing of this is active.

Used unchanged by the Drake controller system and by the plain numpy baseline loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import depth as dep
from .bounds import DEFAULT_VELOCITY_BOUNDS, VelocityBounds
from .control import bounded_twist, damped_pinv, noise_aware_pinv
from .homography import (
    depth_ratios,
    euclidean_homography,
    four_point_basis,
    frame_depth_ratios,
)
from .projection import interaction_matrix, normalize

__all__ = [
    "DEPTH_MODES",
    "ControllerConfig",
    "ServoModel",
    "ServoState",
    "initial_state",
    "servo_step",
    "averaging_gain",
    "sigma_normalised",
]

DEPTH_MODES = ("plane", "point", "true", "constant")


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the adaptive IBVS controller.

    Attributes
    ----------
    period_s : camera/control period ``T`` [s] (25 Hz by default).
    gain : feedback gain ``k`` [1/s].
    feedforward : use the planned image rates ``x_d_dot``.
    max_linear_speed_mps, max_angular_speed_radps : the robot's velocity bounds (defaults
        :data:`~vsdrake.math.bounds.DEFAULT_VELOCITY_BOUNDS`); time the plan for them with
        :meth:`plan_limits`.
    depth_mode : one of :data:`DEPTH_MODES`; ``true`` is an oracle for comparison only.
    distance_guess_m : prior ``d^_i`` of the distance from the initial camera to the plane.
    observer : gains of the depth observers.
    rcond, damping : pseudo-inverse settings (see :func:`~vsdrake.math.control.damped_pinv`).
    beta_ramp_s : a slowed reference regains full speed over at least this time [s].
    slow_reference : slow the reference when the bounds would be exceeded (default); if
        False the twist is only scaled into the bounds (comparison mode).
    noise_std : image noise std the controller assumes (K's image units; 0: exact images).
    settle_sigma : the error counts as at the noise level within this many noise std.
    min_gain : lower bound of the averaging gain at rest under noise [1/s].
    settle_hold_s : the full gain is kept this long after the error first reaches the noise
        level (the remaining transient dies out before the averaging starts) [s].
    tracking_prior_m, tracking_prior_rad : under noise, tracking a plan, the prior size of the pose
        correction that the feedback makes (the camera is believed within about this of its
        reference): the feedback is the most likely correction given the noisy image error
        (:func:`~vsdrake.math.control.noise_aware_pinv`), so it no longer drives the
        directions that the image barely resolves [m, rad].
    """

    period_s: float = 0.04
    gain: float = 2.0
    feedforward: bool = True
    max_linear_speed_mps: float = DEFAULT_VELOCITY_BOUNDS.linear_mps
    max_angular_speed_radps: float = DEFAULT_VELOCITY_BOUNDS.angular_radps
    depth_mode: str = "plane"
    distance_guess_m: float = 1.0
    observer: dep.ObserverGains = field(default_factory=dep.ObserverGains)
    rcond: float = 1e-9
    damping: float = 0.0
    beta_ramp_s: float = 0.5
    slow_reference: bool = True
    noise_std: float = 0.0
    settle_sigma: float = 4.0
    min_gain: float = 0.05
    settle_hold_s: float = 1.0
    tracking_prior_m: float = 0.05
    tracking_prior_rad: float = 0.05

    def __post_init__(self):
        for key in (
            "period_s",
            "gain",
            "max_linear_speed_mps",
            "max_angular_speed_radps",
            "distance_guess_m",
            "beta_ramp_s",
            "tracking_prior_m",
            "tracking_prior_rad",
        ):
            value = getattr(self, key)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"ControllerConfig.{key} must be a positive number, got {value}")
        if self.depth_mode not in DEPTH_MODES:
            raise ValueError(f"depth_mode must be one of {DEPTH_MODES}, got {self.depth_mode!r}")
        if not (np.isfinite(self.noise_std) and self.noise_std >= 0.0):
            raise ValueError(f"ControllerConfig.noise_std must be >= 0, got {self.noise_std}")
        if not (self.settle_sigma > 0.0 and self.min_gain > 0.0):
            raise ValueError("ControllerConfig.settle_sigma and min_gain must be > 0")
        if self.damping < 0.0 or self.rcond < 0.0:
            raise ValueError("ControllerConfig.damping and rcond must be >= 0")

    @property
    def velocity_bounds(self) -> VelocityBounds:
        return VelocityBounds(self.max_linear_speed_mps, self.max_angular_speed_radps)

    def plan_limits(self, duration_s: float | None = None):
        """The :class:`~vsdrake.math.planning.PlanLimits` that time a plan for this
        controller: its velocity bounds and distance guess (``duration_s`` fixes the
        duration)."""
        from .planning import PlanLimits

        return PlanLimits(
            max_linear_speed_mps=self.max_linear_speed_mps,
            max_angular_speed_radps=self.max_angular_speed_radps,
            distance_guess_m=self.distance_guess_m,
            duration_s=duration_s,
        )


@dataclass(frozen=True)
class ServoModel:
    """What the controller knows: images and the scaled reconstruction, never ground truth.

    Attributes
    ----------
    K : (3, 3) intrinsics the controller believes.
    p_initial : (N, 2) initial image; m_initial : (N, 3) its normalised rays.
    n_i : (3,) plane normal in the initial camera frame (from the homography decomposition).
    zeta_desired : (N,) desired-view depth ratios ``Z_j^f / d_i`` (for the ``constant`` mode).
    """

    K: np.ndarray
    p_initial: np.ndarray
    m_initial: np.ndarray
    n_i: np.ndarray
    zeta_desired: np.ndarray

    def __post_init__(self):
        c = self.m_initial @ self.n_i
        if not np.all(c > 0.0):
            raise ValueError("ServoModel: a target point is behind the initial camera for n_i")
        object.__setattr__(self, "_c_initial", c)
        basis = four_point_basis(self.m_initial) if self.num_points == 4 else None
        object.__setattr__(self, "_basis_inv", None if basis is None else np.linalg.inv(basis))

    def depth_ratios(self, p: np.ndarray) -> np.ndarray:
        """``Z_j / d_i`` (N,) of the points in a current image ``p`` (N, 2), from the
        homography initial -> current (docs/method.md §5); raises ``ValueError`` on a degenerate
        view."""
        if self._basis_inv is None:
            return depth_ratios(euclidean_homography(self.K, self.p_initial, p),
                                self.m_initial, self.n_i)
        m = np.column_stack([normalize(self.K, p), np.ones(len(p))])
        return frame_depth_ratios(self._basis_inv, self.m_initial, self._c_initial, m)

    @property
    def num_points(self) -> int:
        return self.p_initial.shape[0]

    @classmethod
    def from_views(cls, K, p_initial, n_i, H_if) -> ServoModel:
        """Build from the initial image, the plane normal and the homography initial -> desired."""
        p_initial = np.asarray(p_initial, dtype=float)
        m = np.column_stack([normalize(K, p_initial), np.ones(len(p_initial))])
        return cls(
            np.asarray(K, float), p_initial, m, np.asarray(n_i, float), depth_ratios(H_if, m, n_i)
        )


@dataclass(frozen=True)
class ServoState:
    """Discrete state of the controller between two frames.

    Attributes
    ----------
    V_WC_C : (6,) twist command ``[omega; v]`` held over the next frame.
    time_scale : ``beta`` in ``[0, 1]``, the rate at which the reference advances.
    theta_hat : estimate of ``1/d_i`` [1/m] (``plane`` mode; kept for the others).
    rho_hat : (N,) per-point inverse depths [1/m] (``point`` mode).
    s_hat : (N, 2) observer's predicted normalised features for the next frame.
    depth_estimate : (N,) depths used at the last update [m].
    zeta : (N,) filtered depth ratios (``plane`` mode under noise; NaN before the first frame).
    zeta_var : their variance (of ``log zeta``).
    rest_frames : frames since the error settled at the noise level (gain averaging).
    x_prev : (N, 2) normalised features of the last frame (NaN before the first).
    rls_info : information of the least-squares estimate of ``theta`` under noise [m^2].
    """

    V_WC_C: np.ndarray
    time_scale: float
    theta_hat: float
    rho_hat: np.ndarray
    s_hat: np.ndarray
    depth_estimate: np.ndarray
    zeta: np.ndarray | None = None
    zeta_var: float = 0.0
    rest_frames: float = 0.0
    x_prev: np.ndarray | None = None
    rls_info: float = 0.0


def initial_state(model: ServoModel, config: ControllerConfig) -> ServoState:
    """State before the first frame: at rest, depths from the scaled reconstruction and ``d^_i``."""
    c = model.m_initial @ model.n_i  # Z_j / d_i = 1 / c_j
    d_hat = config.distance_guess_m
    return ServoState(
        V_WC_C=np.zeros(6),
        time_scale=1.0,
        theta_hat=1.0 / d_hat,
        rho_hat=c / d_hat,
        s_hat=model.m_initial[:, :2].copy(),
        depth_estimate=d_hat / c,
        zeta=np.full(model.num_points, np.nan),
        x_prev=np.full((model.num_points, 2), np.nan),
        rls_info=d_hat * d_hat,  # prior: theta = 1/d^ with a std of 1/d^
    )


def sigma_normalised(model: ServoModel, config: ControllerConfig) -> float:
    """The assumed image noise in normalised units (``noise_std`` over the focal length)."""
    return config.noise_std / float(np.sqrt(model.K[0, 0] * model.K[1, 1]))


def averaging_gain(config: ControllerConfig, rest_frames: float) -> float:
    """Feedback gain after ``rest_frames`` frames at the noise level: ``k`` for the first
    ``settle_hold_s``, then ``k / (1 + n k T)`` after ``n`` more frames, at least
    ``min_gain``."""
    k = config.gain
    n = rest_frames - round(config.settle_hold_s / config.period_s)
    if n <= 0.0:
        return k
    return max(min(config.min_gain, k), k / (1.0 + n * k * config.period_s))


def _rest_frames(config, sigma, state, error_n, xd_dot) -> float:
    """Update of the count of frames at rest at the noise level (0 without noise)."""
    if sigma <= 0.0 or state.time_scale < 1.0 or np.any(xd_dot != 0.0):
        return 0.0
    level = config.settle_sigma * sigma
    e = float(np.max(np.abs(error_n)))
    if e < level:
        return state.rest_frames + 1.0
    return 0.0 if e > 2.0 * level else state.rest_frames


def servo_step(
    model: ServoModel,
    config: ControllerConfig,
    state: ServoState,
    features: np.ndarray,
    features_desired: np.ndarray,
    features_desired_dot: np.ndarray,
    depth_true: np.ndarray | None = None,
    V_desired_scaled: np.ndarray | None = None,
) -> ServoState:
    """One frame of the adaptive IBVS controller (see the module docstring).

    Parameters
    ----------
    model, config, state : the controller.
    features, features_desired, features_desired_dot : (2N,) stacked ``[u1, v1, ...]``.
    depth_true : (N,) true depths, needed only by the ``true`` (oracle) mode.
    V_desired_scaled : (6,) the plan's reference twist ``[omega; v / d_i]`` (optional). Under
        noise in the ``plane`` mode the feedforward is this twist (translation times the
        estimated ``d_i``) instead of ``J^+ x_d_dot``: image-space feedforward follows the
        noisy image along the planar pose ambiguity of small, far targets Given under noise
        (a planned loop), the feedback uses the noise-aware inverse
        (:func:`~vsdrake.math.control.noise_aware_pinv`).

    Returns
    -------
    The new :class:`ServoState`.

    Raises
    ------
    ValueError
        On NaN/inf measurements or references, or missing oracle depths.
    """
    x = np.asarray(features, dtype=float)
    if not np.all(np.isfinite(x)):
        raise ValueError(f"controller: measured features contain NaN or inf: {x.tolist()}")
    if not (np.all(np.isfinite(features_desired)) and np.all(np.isfinite(features_desired_dot))):
        raise ValueError("controller: reference features contain NaN or inf")
    K, T, g = model.K, config.period_s, config.observer
    p = x.reshape(-1, 2)
    x_n = normalize(K, p)
    mode = config.depth_mode
    theta_hat, rho_hat = state.theta_hat, state.rho_hat
    sigma = sigma_normalised(model, config)
    zeta, zeta_var = state.zeta, state.zeta_var
    rls_info = state.rls_info
    if mode == "plane":
        try:
            zeta_meas = model.depth_ratios(p)
        except ValueError:
            if not (sigma > 0.0 and np.all(np.isfinite(state.zeta))):
                raise
            zeta_meas = None  # a noisy frame's homography is inconsistent: predict only
        zeta, zeta_var = dep.filter_depth_ratios(
            state.zeta, state.zeta_var, zeta_meas, x_n, state.V_WC_C, theta_hat, T, sigma
        )
        if sigma > 0.0:  # recursive least squares on the frame-to-frame motion
            innovation = x_n - state.s_hat
            if np.all(np.isfinite(state.x_prev)) and np.all(np.isfinite(state.zeta)):
                rls_info, th = dep.plane_rls_update(
                    rls_info, theta_hat, state.x_prev, state.zeta, x_n, state.V_WC_C, T, sigma
                )
                lo = float(np.max(zeta)) / g.max_depth_m
                theta_hat = float(np.clip(th, lo, max(lo, float(np.min(zeta)) / g.min_depth_m)))
        else:
            theta_hat, innovation = dep.plane_correct(
                theta_hat, state.s_hat, x_n, zeta, state.V_WC_C, T, g
            )
        Z = zeta / theta_hat
    elif mode == "point":
        rho_hat, innovation = dep.point_correct(rho_hat, state.s_hat, x_n, state.V_WC_C, T, g)
        Z = 1.0 / rho_hat
    elif mode == "true":
        if depth_true is None:
            raise ValueError("controller: depth_mode 'true' needs the true depths (oracle input)")
        Z = np.asarray(depth_true, dtype=float)
        innovation = x_n - state.s_hat
    else:  # constant
        Z = config.distance_guess_m * model.zeta_desired
        innovation = x_n - state.s_hat

    error = np.asarray(features_desired, dtype=float) - x
    xd_dot = np.asarray(features_desired_dot, dtype=float) if config.feedforward else 0.0 * x
    beta_cap = min(1.0, state.time_scale + T / config.beta_ramp_s)
    error_n = error.reshape(-1, 2) / np.array([K[0, 0], K[1, 1]])
    rest = _rest_frames(config, sigma, state, error_n, xd_dot)
    J = interaction_matrix(K, p, Z)
    J_pinv = damped_pinv(J, config.rcond, config.damping)
    ff = xd_dot
    if (sigma > 0.0 and mode == "plane" and V_desired_scaled is not None
            and config.feedforward and np.any(xd_dot != 0.0)):
        V_ref = np.asarray(V_desired_scaled, dtype=float)
        ff = J @ np.concatenate([V_ref[:3], V_ref[3:] / theta_hat])  # J^+ (J V) = V
    k = averaging_gain(config, rest)
    J_pinv_fb = None
    if sigma > 0.0 and V_desired_scaled is not None:  # tracking a plan under noise: the
        # noise must not drive the weakly resolved directions (classical IBVS has no plan
        # whose tracking error the prior describes: its "correction" is the whole motion)
        # the prior is on the feedback twist (about gain * tracking_prior); the noise of
        # k_avg * e is k_avg * sigma, so at rest with the averaging gain k_avg the damping
        # falls with it (the noise-driven twist stays below the prior either way)
        noise = config.noise_std * k / config.gain
        J_pinv_fb = noise_aware_pinv(J, noise, config.tracking_prior_rad,
                                     config.tracking_prior_m, config.rcond)
    V, beta = bounded_twist(
        J_pinv,
        error,
        ff,
        k,
        config.max_angular_speed_radps,
        config.max_linear_speed_mps,
        beta_cap,
        config.slow_reference,
        J_pinv_fb,
    )

    if mode == "plane":
        s_hat = dep.plane_predict(theta_hat, state.s_hat, innovation, x_n, zeta, V, T, g)
    elif mode == "point":
        rho_hat, s_hat = dep.point_predict(rho_hat, state.s_hat, innovation, x_n, V, T, g)
    else:
        s_hat = x_n
    return replace(
        state,
        V_WC_C=V,
        time_scale=beta,
        theta_hat=theta_hat,
        rho_hat=rho_hat,
        s_hat=s_hat,
        depth_estimate=Z,
        zeta=zeta,
        zeta_var=zeta_var,
        rest_frames=rest,
        x_prev=x_n,
        rls_info=rls_info,
    )
