"""IBVS control law with feedforward, velocity bounds and reference time scaling (numpy only).

The paper's law (39) is ``w = k J^+ (x_d - x)``; with feedforward of the planned image rates
(docs/method.md §9) it becomes ``V = J^+ (beta x_d_dot + k e)``. Velocity bounds are enforced
by first slowing the reference (``beta < 1``: the planner advances its time law at rate
``beta``) and only then scaling the feedback, so the tracking error does not grow when the robot
saturates.
Twists are ``V = [omega; v]`` in the camera frame.
"""

from __future__ import annotations

import numpy as np

__all__ = ["damped_pinv", "noise_aware_pinv", "largest_feasible_scale", "bounded_twist"]


def damped_pinv(J: np.ndarray, rcond: float = 1e-9, damping: float = 0.0) -> np.ndarray:
    """Pseudo-inverse by SVD, with optional damped least squares ``s / (s^2 + damping^2)``.

    Parameters
    ----------
    J : (M, 6) matrix.
    rcond : singular values below ``rcond * s_max`` are dropped.
    damping : damping factor (same units as ``J``'s singular values); 0 for the plain
        pseudo-inverse.

    Returns
    -------
    (6, M) array.
    """
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    keep = s > max(rcond * s[0], np.finfo(float).tiny)  # subnormal singular values: dropped
    inv = (
        np.where(keep, s / (s * s + damping * damping), 0.0)
        if damping
        else np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
    )
    return (Vt.T * inv) @ U.T


def noise_aware_pinv(
    J: np.ndarray,
    noise_std: float,
    prior_rad: float,
    prior_m: float,
    rcond: float = 1e-9,
) -> np.ndarray:
    """The inverse of ``J`` that gives the most likely pose correction under image noise.

    The feedback solves ``J delta = e`` for the pose correction ``delta = [dtheta; dp]``
    (the twist is ``k delta``), but the error ``e`` carries the image noise (std
    ``noise_std`` per coordinate). With the prior that the camera is within about
    ``prior_rad`` and ``prior_m`` of its reference, the maximum a-posteriori correction is::

        delta = (J^T J + sigma^2 W^2)^-1 J^T e,   W = diag(1/prior_rad (x3), 1/prior_m (x3))

    i.e. a damped least-squares inverse of the column-scaled ``J D`` (``D = W^-1``) with the
    damping ``sigma``. Directions that the image resolves well (singular value of ``J D``
    much above ``sigma``) keep the full pseudo-inverse. A direction that the image hardly
    resolves (for a small, far planar target, the tilt/sideways-translation pair of its pose
    ambiguity, singular value ``s`` with ``s D ~ sigma``) no longer turns each frame's noise
    into a correction of ``sigma / s`` (tens of centimetres for one pixel), which saturates
    the velocity bounds and walks the camera along the ambiguity into the mirror pose. The
    fixed points are those of the pseudo-inverse (``J^T e = 0``). With ``noise_std == 0`` it
    is the plain pseudo-inverse.

    Parameters
    ----------
    J : (M, 6) interaction matrix (image units per [rad, m]). noise_std : image noise std
    (same image units). prior_rad, prior_m : prior size of the pose correction [rad, m].
    rcond : as in :func:`damped_pinv`.

    Returns
    -------
    (6, M) array.
    """
    D = np.array([prior_rad] * 3 + [prior_m] * 3, dtype=float)
    return D[:, None] * damped_pinv(J * D, rcond, noise_std)


def _max_scale_in_ball(a: np.ndarray, b: np.ndarray, r: float) -> float:
    """Largest ``beta`` in ``[0, 1]`` with ``|a + beta b| <= r``, given ``|a| <= r``."""
    bb = float(b @ b)
    if bb == 0.0:
        return 1.0
    ab = float(a @ b)
    disc = ab * ab - bb * (float(a @ a) - r * r)
    root = (-ab + np.sqrt(max(disc, 0.0))) / bb
    return float(np.clip(root, 0.0, 1.0))


def largest_feasible_scale(V_fb, V_ff, max_angular, max_linear) -> float:
    """Largest ``beta`` in ``[0, 1]`` such that ``V_fb + beta V_ff`` respects both bounds.

    Returns 0 when the feedback alone already violates a bound.
    """
    w_fb, v_fb = V_fb[:3], V_fb[3:]
    if np.linalg.norm(w_fb) > max_angular or np.linalg.norm(v_fb) > max_linear:
        return 0.0
    return min(
        _max_scale_in_ball(w_fb, V_ff[:3], max_angular),
        _max_scale_in_ball(v_fb, V_ff[3:], max_linear),
    )


def bounded_twist(
    J_pinv: np.ndarray,
    error: np.ndarray,
    xd_dot: np.ndarray,
    gain: float,
    max_angular: float,
    max_linear: float,
    beta_cap: float = 1.0,
    slow_reference: bool = True,
    J_pinv_feedback: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """The IBVS twist ``V = J^+ (beta x_d_dot + k e)`` within the velocity bounds.

    Parameters
    ----------
    J_pinv : (6, 2N) pseudo-inverse of the estimated interaction matrix.
    error : (2N,) ``x_d - x`` in image coordinates.
    xd_dot : (2N,) planned image rates at the nominal time law (zeros without feedforward).
    gain : ``k`` [1/s].
    max_angular, max_linear : bounds on ``|omega|`` [rad/s] and ``|v|`` [m/s].
    beta_cap : upper bound of the time scale (e.g. a ramp limit), in ``[0, 1]``.
    slow_reference : if False, never slow the reference (``beta = 1``) and only scale the
        whole twist into the bounds (for comparison: the tracking error then grows).
    J_pinv_feedback : (6, 2N) inverse used for the feedback ``k e`` only (default
        ``J_pinv``; under image noise :func:`noise_aware_pinv`).

    Returns
    -------
    V : (6,) bounded twist ``[omega; v]``.
    beta : time scale in ``[0, beta_cap]`` applied to the reference.
    """
    V_fb = gain * ((J_pinv if J_pinv_feedback is None else J_pinv_feedback) @ error)
    V_ff = J_pinv @ xd_dot
    if slow_reference:
        beta = min(beta_cap, largest_feasible_scale(V_fb, V_ff, max_angular, max_linear))
    else:
        beta = 1.0
    V = V_fb + beta * V_ff
    if beta == 0.0 or not slow_reference:  # scale the twist into the bounds, same direction
        scale = min(
            1.0,
            max_angular / max(np.linalg.norm(V[:3]), 1e-300),
            max_linear / max(np.linalg.norm(V[3:]), 1e-300),
        )
        V = V * scale
    return V, beta
