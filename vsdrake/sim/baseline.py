"""The same closed loop as the Drake diagram, written as a plain numpy loop.

This is the comparison baseline of ``vsdrake bench``: the same plan, the same controller step
(:func:`~vsdrake.math.servo.servo_step`), the same camera model, the same planner time
scaling (with the same one-frame lag of the time scale), the same monitor checks, the same
logging at the camera rate and the same integrator (a fixed-step third-order Runge-Kutta step
per camera period on :func:`~vsdrake.math.se3.body_twist_pose_rate`). Only Drake is missing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from vsdrake.math.planning import ImagePlan
from vsdrake.math.projection import camera_image, frame_noise, visibility
from vsdrake.math.se3 import body_twist_pose_rate, pose_vector_from_matrix, rotation_from_quaternion
from vsdrake.math.servo import ControllerConfig, ServoModel, initial_state, servo_step

__all__ = ["NumpyLoopResult", "run_numpy_loop", "rk3_step"]


@dataclass(frozen=True)
class NumpyLoopResult:
    """Logs (rows = frames) and timing of a numpy-loop run."""

    t: np.ndarray
    features: np.ndarray
    features_desired: np.ndarray
    V_WC_C: np.ndarray
    X_WC_vector: np.ndarray
    status: str
    steps: int
    wall_time_s: float


def rk3_step(x: np.ndarray, V: np.ndarray, h: float) -> np.ndarray:
    """One step of Kutta's third-order method on the pose kinematics (twist held constant).

    ``x`` (7,) or (M, 7) pose vectors, ``V`` (6,) or (M, 6) twists, ``h`` the step [s]: a stack
    steps every task as alone (bit for bit; :func:`~vsdrake.math.se3.body_twist_pose_rate`
    is element-wise per task).
    """
    k1 = body_twist_pose_rate(x, V)
    k2 = body_twist_pose_rate(x + 0.5 * h * k1, V)
    k3 = body_twist_pose_rate(x - h * k1 + 2.0 * h * k2, V)
    return x + (h / 6.0) * (k1 + 4.0 * k2 + k3)


def run_numpy_loop(
    K_true: np.ndarray,
    points_W: np.ndarray,
    X_WC_initial: np.ndarray,
    image_bounds: np.ndarray,
    model: ServoModel,
    config: ControllerConfig,
    plan: ImagePlan | None,
    features_goal: np.ndarray,
    t_end: float,
    *,
    noise_std: float = 0.0,
    seed: int = 0,
    image_tolerance: float = 1e-6,
    hold_time_s: float = 0.2,
) -> NumpyLoopResult:
    """Simulate the closed loop with plain numpy (planned if ``plan`` is given, else classical
    regulation to ``features_goal``)."""
    T = config.period_s
    n_steps = int(round(t_end / T)) + 1
    x = pose_vector_from_matrix(np.asarray(X_WC_initial, float))
    state = initial_state(model, config)
    tau, beta_prev = 0.0, 1.0
    goal = np.asarray(features_goal, float).ravel()
    zero = np.zeros_like(goal)
    if plan is not None:
        ref = plan.reference_at(0.0)
        x_d, xd_dot = ref.x_d, ref.xd_dot
    else:
        x_d, xd_dot = goal, zero
    n = goal.size // 2
    sizes = {
        "features": 2 * n,
        "features_desired": 2 * n,
        "features_desired_dot": 2 * n,
        "V": 6,
        "X": 7,
        "depth": n,
        "visible": n,
        "depth_estimate": n,
        "plan_phase": 1,
        "time_scale": 1,
    }  # the signals the diagram logs
    logs = {k: np.zeros((n_steps, d)) for k, d in sizes.items()}
    scale = 1.0 / min(model.K[0, 0], model.K[1, 1])
    status, quiet_since, k = "", None, 0
    wall0 = time.perf_counter()
    for k in range(n_steps):
        t = k * T
        q = x[:4] / np.linalg.norm(x[:4])
        R_WC = rotation_from_quaternion(q)
        p_C = (points_W - x[4:]) @ R_WC
        image = camera_image(K_true, p_C)
        features = image.ravel()
        if noise_std > 0.0:
            features = features + frame_noise(noise_std, seed, k, features.size)
        visible = visibility(K_true, p_C, image_bounds, image)
        logs["features"][k], logs["features_desired"][k] = features, x_d
        logs["features_desired_dot"][k], logs["V"][k] = xd_dot, state.V_WC_C
        logs["X"][k], logs["depth"][k], logs["visible"][k] = (
            np.concatenate([q, x[4:]]),
            p_C[:, 2],
            visible,
        )
        logs["depth_estimate"][k], logs["plan_phase"][k], logs["time_scale"][k] = (
            state.depth_estimate,
            tau if plan is not None else 1.0,
            state.time_scale,
        )
        # the monitor's checks
        if np.any(p_C[:, 2] <= 0.0) or not np.all(visible):
            status = "target_lost"
            break
        if tau >= 1.0 or plan is None:
            err = np.max(np.abs(x_d - features)) * scale
            if k > 0 and err < image_tolerance:
                quiet_since = t if quiet_since is None else quiet_since
                if t - quiet_since >= hold_time_s:
                    break
            else:
                quiet_since = None
        # controller and planner updates (simultaneous, as in the diagram)
        new_state = servo_step(model, config, state, features, x_d, xd_dot)
        if plan is not None:
            tau = 1.0 if plan.duration_s <= 0 else min(1.0, tau + beta_prev * T / plan.duration_s)
            ref = plan.reference_at(tau)
            x_d, xd_dot = ref.x_d, ref.xd_dot
        state, beta_prev = new_state, new_state.time_scale
        x = rk3_step(x, state.V_WC_C, T)
    wall = time.perf_counter() - wall0
    m = k + 1
    return NumpyLoopResult(
        np.arange(m) * T,
        logs["features"][:m],
        logs["features_desired"][:m],
        logs["V"][:m],
        logs["X"][:m],
        status,
        m,
        wall,
    )


def numpy_loop_for(loop, t_end: float) -> NumpyLoopResult:
    """Run the numpy baseline on the same scenario, plan and controller as a ServoLoop."""
    sc = loop.scenario
    P_W = sc.points_O @ sc.X_WO[:3, :3].T + sc.X_WO[:3, 3]
    model = loop.systems["controller"]._model  # the very same model object
    return run_numpy_loop(
        sc.K_true,
        P_W,
        sc.X_WC_initial,
        sc.image_bounds,
        model,
        loop.config,
        loop.plan,
        sc.measurements.p_desired,
        t_end,
        noise_std=sc.noise_std,
        seed=sc.seed,
    )
