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

Batches: a :class:`ServoModel` and a :class:`ServoState` hold M >= 1 tasks (a leading task
axis on every array; :meth:`ServoModel.stack`), and :func:`servo_step` updates all of them at
once with one set of array operations; a single task is a batch of one. Tasks of one batch
share the :class:`ControllerConfig` and the number of points N; nothing is reduced across the
task axis, so a task's commands never depend on its batch-mates.

Used unchanged by the Drake controller system and by the plain numpy baseline loop.
"""

from __future__ import annotations

import numpy as np

from . import depth as dep
from .control import bound_twists, pinv_solve
from .homography import FRAME_RATIO_FAULTS
from .servo_config import DEPTH_MODES, ControllerConfig
from .servo_model import ServoModel, ServoState, initial_state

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

def sigma_normalised(model: ServoModel, config: ControllerConfig) -> np.ndarray:
    """The assumed image noise in normalised units (``noise_std`` over the focal length),
    (M,)."""
    return config.noise_std / np.sqrt(model.K[:, 0, 0] * model.K[:, 1, 1])


def averaging_gain(config: ControllerConfig, rest_frames):
    """Feedback gain after ``rest_frames`` (float or (M,)) frames at the noise level: ``k``
    for the first ``settle_hold_s``, then ``k / (1 + n k T)`` after ``n`` more frames, at
    least ``min_gain``."""
    k = config.gain
    n = np.asarray(rest_frames, dtype=float) - round(config.settle_hold_s / config.period_s)
    g = np.where(n <= 0.0, k, np.maximum(min(config.min_gain, k),
                                         k / (1.0 + np.maximum(n, 0.0) * k * config.period_s)))
    return float(g) if g.ndim == 0 else g


def _rest_frames(config, sigma, state, error, xd_dot, model) -> np.ndarray:
    """(M,) update of the count of frames at rest at the noise level (0 without noise)."""
    if config.noise_std <= 0.0:
        return np.zeros(len(error))
    error_n = error.reshape(len(error), -1, 2) / model.focal_scale()
    level = config.settle_sigma * sigma
    e = np.max(np.abs(error_n), axis=(1, 2))
    counting = (sigma > 0.0) & (state.time_scale >= 1.0) & np.all(xd_dot == 0.0, axis=1)
    rest = np.where(e < level, state.rest_frames + 1.0,
                    np.where(e > 2.0 * level, 0.0, state.rest_frames))
    return np.where(counting, rest, 0.0)


def _plane_depths(model, config, state, p, x_n, sigma):
    """Law L2: ``(Z, theta_hat, zeta, zeta_var, rls_info, innovation)`` of this frame."""
    T, g = config.period_s, config.observer
    zeta_meas, why = model.depth_ratios(p, x_n)
    noisy = config.noise_std > 0.0
    have_prev = np.isfinite(state.zeta).all(axis=1)
    failed = why != 0
    if failed.any():
        bad = failed & ~(noisy & have_prev)
        if bad.any():  # no ratios and nothing to predict them from: the task cannot go on
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(FRAME_RATIO_FAULTS[int(why[i])]
                             + (f" (task {i} of the batch)" if len(bad) > 1 else ""))
        zeta_meas[failed] = np.nan  # a noisy frame's homography is inconsistent: predict only
    theta_hat = state.theta_hat
    if noisy:
        zeta, zeta_var = dep.filter_depth_ratios(
            state.zeta, state.zeta_var, zeta_meas, x_n, state.V_WC_C, theta_hat, T, sigma
        )
    else:  # exact images: the measured ratios as they are
        zeta, zeta_var = zeta_meas, state.zeta_var
    rls_info = state.rls_info
    if config.noise_std > 0.0:  # recursive least squares on the frame-to-frame motion
        innovation = x_n - state.s_hat
        ready = np.all(np.isfinite(state.x_prev), axis=(1, 2)) & have_prev
        if np.any(ready):
            x_prev = np.where(ready[:, None, None], state.x_prev, x_n)
            z_prev = np.where(ready[:, None], state.zeta, 1.0)
            info, th = dep.plane_rls_update(rls_info, theta_hat, x_prev, z_prev, x_n,
                                            state.V_WC_C, T, sigma)
            lo = np.max(zeta, axis=1) / g.max_depth_m
            th = np.clip(th, lo, np.maximum(lo, np.min(zeta, axis=1) / g.min_depth_m))
            rls_info = np.where(ready, info, rls_info)
            theta_hat = np.where(ready, th, theta_hat)
    else:
        theta_hat, innovation = dep.plane_correct(
            theta_hat, state.s_hat, x_n, zeta, state.V_WC_C, T, g
        )
    return zeta / theta_hat[:, None], theta_hat, zeta, zeta_var, rls_info, innovation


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
    """One frame of the adaptive IBVS controller for M tasks (see the module docstring).

    Parameters
    ----------
    model, config, state : the controller (M tasks).
    features, features_desired, features_desired_dot : (M, 2N) stacked ``[u1, v1, ...]``
        per task ((2N,) for a batch of one).
    depth_true : (M, N) true depths, needed only by the ``true`` (oracle) mode.
    V_desired_scaled : (M, 6) the plans' reference twists ``[omega; v / d_i]`` (optional).
        Under noise in the ``plane`` mode the feedforward is this twist (translation times
        the estimated ``d_i``) instead of ``J^+ x_d_dot``: image-space feedforward follows the
        noisy image along the planar pose ambiguity of small, far targets. Given under noise
        (a planned loop), the feedback uses the noise-aware inverse
        (:func:`~vsdrake.math.control.noise_aware_pinv`).

    Returns
    -------
    The new :class:`ServoState`.

    Raises
    ------
    ValueError
        On NaN/inf measurements or references, missing oracle depths, or a degenerate view
        without a previous estimate (the batch stops: its tasks are rerun one by one).
    """
    M, n = model.num_tasks, model.num_points
    x = np.asarray(features, dtype=float).reshape(M, 2 * n)
    if not np.isfinite(x).all():
        raise ValueError(f"controller: measured features contain NaN or inf: {x.tolist()}")
    x_d = np.asarray(features_desired, dtype=float).reshape(M, 2 * n)
    xd_dot = np.asarray(features_desired_dot, dtype=float).reshape(M, 2 * n)
    if not (np.isfinite(x_d).all() and np.isfinite(xd_dot).all()):
        raise ValueError("controller: reference features contain NaN or inf")
    T, g = config.period_s, config.observer
    p = x.reshape(M, n, 2)
    x_n = model.normalize(p)
    mode = config.depth_mode
    sigma = sigma_normalised(model, config)
    theta_hat, rho_hat = state.theta_hat, state.rho_hat
    zeta, zeta_var, rls_info = state.zeta, state.zeta_var, state.rls_info
    if mode == "plane":
        Z, theta_hat, zeta, zeta_var, rls_info, innovation = _plane_depths(
            model, config, state, p, x_n, sigma)
    elif mode == "point":
        rho_hat, innovation = dep.point_correct(rho_hat, state.s_hat, x_n, state.V_WC_C, T, g)
        Z = 1.0 / rho_hat
    elif mode == "true":
        if depth_true is None:
            raise ValueError("controller: depth_mode 'true' needs the true depths (oracle input)")
        Z = np.asarray(depth_true, dtype=float).reshape(M, n)
        innovation = x_n - state.s_hat
    else:  # constant
        Z = config.distance_guess_m * model.zeta_desired
        innovation = x_n - state.s_hat

    error = x_d - x
    if not config.feedforward:
        xd_dot = np.zeros_like(x)
    beta_cap = np.minimum(1.0, state.time_scale + T / config.beta_ramp_s)
    rest = _rest_frames(config, sigma, state, error, xd_dot, model)
    J = model.interaction(x_n, Z)
    ff = xd_dot
    noisy = config.noise_std > 0.0
    if noisy and mode == "plane" and V_desired_scaled is not None and config.feedforward:
        V_ref = np.asarray(V_desired_scaled, dtype=float).reshape(M, 6)
        V_ff = np.concatenate([V_ref[:, :3], V_ref[:, 3:] / theta_hat[:, None]], axis=1)
        moving = np.any(xd_dot != 0.0, axis=1)  # J^+ (J V) = V
        ff = np.where(moving[:, None], np.einsum("mij,mj->mi", J, V_ff), xd_dot)
    k = averaging_gain(config, rest) if noisy else np.full(M, config.gain)
    if noisy and V_desired_scaled is not None:  # tracking a plan under noise: the
        # noise must not drive the weakly resolved directions (classical IBVS has no plan
        # whose tracking error the prior describes: its "correction" is the whole motion)
        # the prior is on the feedback twist (about gain * tracking_prior); the noise of
        # k_avg * e is k_avg * sigma, so at rest with the averaging gain k_avg the damping
        # falls with it (the noise-driven twist stays below the prior either way)
        V_ff = pinv_solve(J, ff[:, :, None], config.rcond, config.damping)[:, :, 0]
        D = np.array([config.tracking_prior_rad] * 3 + [config.tracking_prior_m] * 3)
        V_fb = k[:, None] * pinv_solve(J, error[:, :, None], config.rcond,
                                       config.noise_std * k / config.gain, D)[:, :, 0]
    else:
        rhs = np.empty(error.shape + (2,))
        rhs[..., 0], rhs[..., 1] = error, ff
        X = pinv_solve(J, rhs, config.rcond, config.damping)
        V_fb, V_ff = k[:, None] * X[:, :, 0], X[:, :, 1]
    V, beta = bound_twists(V_fb, V_ff, config.max_angular_speed_radps,
                           config.max_linear_speed_mps, beta_cap, config.slow_reference)
    if mode == "plane":
        s_hat = dep.plane_predict(theta_hat, state.s_hat, innovation, x_n, zeta, V, T, g)
    elif mode == "point":
        rho_hat, s_hat = dep.point_predict(rho_hat, state.s_hat, innovation, x_n, V, T, g)
    else:
        s_hat = x_n
    return ServoState(
        V_WC_C=V,
        time_scale=np.asarray(beta, dtype=float).reshape(M),
        theta_hat=np.asarray(theta_hat, dtype=float).reshape(M),
        rho_hat=rho_hat,
        s_hat=s_hat,
        depth_estimate=Z,
        zeta=zeta,
        zeta_var=np.asarray(zeta_var, dtype=float).reshape(M),
        rest_frames=rest,
        x_prev=x_n,
        rls_info=np.asarray(rls_info, dtype=float).reshape(M),
    )
