"""On-line depth estimation for the interaction matrix (docs/method.md §5, §10; numpy only).

All laws work in normalised image coordinates ``x_n = K^{-1} p~`` with the body twist
``V = [omega; v]`` applied over the last frame. A point obeys ``dx_n/dt = rho a + b`` with
``rho = 1/Z``, ``a = (-v_x + x v_z, -v_y + y v_z)`` and ``b`` the rotational flow.

``plane`` (law L2, default)
    The coplanar points' depth ratios ``zeta_j = Z_j/d_i`` are measured every frame from the
    homography initial -> current image; only the scalar ``theta = 1/d_i`` is estimated, with a
    normalised-gradient observer driven by the image prediction error.
``point`` (law L1)
    A per-point inverse-depth observer (De Luca-Oriolo-Robuffo Giordano type).

Each observer is a pair of pure functions: ``*_correct`` (innovation of the new frame, using
the twist applied over the frame that just ended) and ``*_predict`` (propagation over the next
frame with the new command).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "ObserverGains",
    "translational_regressor",
    "rotational_flow",
    "plane_correct",
    "plane_predict",
    "point_correct",
    "point_predict",
]


@dataclass(frozen=True)
class ObserverGains:
    """Gains of the depth observers (defaults of docs/method.md §10).

    Attributes
    ----------
    k_s : image-prediction gain [1/s].
    gamma0 : adaptation gain [1/s^2]; ``k_s^2/4`` gives critical damping.
    eps : regulariser of the normalised gain [(m/s)^2].
    a_min : dead zone on the translational excitation ``|a|`` [m/s].
    min_depth_m, max_depth_m : projection bounds of the estimated depths [m].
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


def translational_regressor(x_n: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``a_j = (-v_x + x_j v_z, -v_y + y_j v_z)`` (N, 2) [m/s] for a twist ``V = [omega; v]``."""
    v = V[3:]
    return np.stack([-v[0] + x_n[:, 0] * v[2], -v[1] + x_n[:, 1] * v[2]], axis=1)


def rotational_flow(x_n: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Image motion (N, 2) [1/s] of normalised points due to the angular velocity ``V[:3]``."""
    wx, wy, wz = V[:3]
    x, y = x_n[:, 0], x_n[:, 1]
    return np.stack(
        [x * y * wx - (1.0 + x * x) * wy + y * wz, (1.0 + y * y) * wx - x * y * wy - x * wz],
        axis=1,
    )


def plane_correct(theta_hat, s_hat, x_n, zeta, V_prev, dt, gains: ObserverGains):
    """Correct ``theta^ = 1/d^_i`` with the innovation of the new frame (law L2).

    Parameters
    ----------
    theta_hat : float, current estimate of ``1/d_i`` [1/m].
    s_hat : (N, 2) predicted normalised features for this frame.
    x_n : (N, 2) measured normalised features.
    zeta : (N,) measured depth ratios ``Z_j/d_i`` (from the homography initial -> current).
    V_prev : (6,) twist applied over the frame that just ended; dt : frame period [s].

    Returns
    -------
    theta_hat : float, corrected and projected on ``[1/max_depth, 1/min_depth]``-compatible
        values (the depths ``zeta/theta^`` stay inside the bounds).
    innovation : (N, 2) ``x_n - s_hat``.
    """
    innovation = x_n - s_hat
    a = translational_regressor(x_n, V_prev)
    if np.sqrt(np.max(np.sum(a * a, axis=1))) > gains.a_min:
        phi = a / zeta[:, None]
        gamma = gains.gamma0 / (gains.eps + float(np.sum(phi * phi)))
        theta_hat = theta_hat + dt * gamma * float(np.sum(phi * innovation))
    lo = float(np.max(zeta)) / gains.max_depth_m
    hi = float(np.min(zeta)) / gains.min_depth_m
    return float(np.clip(theta_hat, lo, max(lo, hi))), innovation


def plane_predict(theta_hat, s_hat, innovation, x_n, zeta, V, dt, gains: ObserverGains):
    """Predicted normalised features (N, 2) for the next frame under the new twist ``V``."""
    phi = translational_regressor(x_n, V) / zeta[:, None]
    flow = theta_hat * phi + rotational_flow(x_n, V)
    return s_hat + dt * (flow + gains.k_s * innovation)


def point_correct(rho_hat, s_hat, x_n, V_prev, dt, gains: ObserverGains):
    """Correct the per-point inverse depths ``rho^_j`` (N,) [1/m] (law L1).

    Returns the corrected ``rho^`` (projected on the depth bounds) and the innovation (N, 2).
    """
    innovation = x_n - s_hat
    a = translational_regressor(x_n, V_prev)
    a2 = np.sum(a * a, axis=1)
    gamma = np.where(np.sqrt(a2) > gains.a_min, gains.gamma0 / (gains.eps + a2), 0.0)
    rho_hat = rho_hat + dt * gamma * np.sum(a * innovation, axis=1)
    return np.clip(rho_hat, 1.0 / gains.max_depth_m, 1.0 / gains.min_depth_m), innovation


def point_predict(rho_hat, s_hat, innovation, x_n, V, dt, gains: ObserverGains):
    """Propagate ``(rho^, s^)`` over the next frame under the twist ``V``.

    Uses ``d rho/dt = rho^2 v_z + rho (y omega_x - x omega_y)``; propagated as ``Z`` (linear in
    ``Z``) for robustness at close range (docs/method.md §10).

    Returns
    -------
    rho_hat : (N,) ; s_hat : (N, 2)
    """
    a = translational_regressor(x_n, V)
    s_next = s_hat + dt * (rho_hat[:, None] * a + rotational_flow(x_n, V) + gains.k_s * innovation)
    Z = 1.0 / rho_hat
    dZ = -V[5] - (x_n[:, 1] * V[0] - x_n[:, 0] * V[1]) * Z
    Z = np.clip(Z + dt * dZ, gains.min_depth_m, gains.max_depth_m)
    return 1.0 / Z, s_next
