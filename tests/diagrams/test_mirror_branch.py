"""The noise-free failure class of issue 19 (docs/method.md §10, "The mirror branch").

A small target far from the camera (well beyond the distance guess ``d^_i = 1 m``), seen from
opposite sides of its normal in the initial and desired views: the planned path passes near
the frontal view, where the two poses that give nearly the same image of a planar target meet.
A camera that lags the reference there follows the mirror pose and stops 1-3 m from the goal
with a few pixels of image error. The lag came from the slow identification of ``1/d_i``; the
tests check that tasks of the class converge and that the identification is immediate.
"""

from dataclasses import replace

import numpy as np

from vsdrake.app.run import run_tasks
from vsdrake.control.servo import ControllerConfig, ServoModel, initial_state, servo_step
from vsdrake.geometry import se3
from vsdrake.geometry.projection import points_in_camera, project
from vsdrake.setup.config import RunConfig
from vsdrake.sim.metrics import plane_distance
from vsdrake.tasks.model import Task, TaskSuite
from vsdrake.tasks.suites import DEFAULT_CAMERA, DEFAULT_POINTS_O, look_at_view_pose


def mirror_class_suite(n: int, seed: int) -> TaskSuite:
    """``n`` tasks of the class: initial view 2.3-3.0 m away and 15-30 deg off the normal,
    desired view 1.8-2.8 m away, 20-50 deg off the normal on the opposite side (azimuth 180
    +- 15 deg away), any roll, the target centred (the 0.2 m square spans 55-90 px)."""
    rng = np.random.default_rng(seed)
    centre = DEFAULT_POINTS_O.mean(axis=0)
    tasks = []
    for i in range(n):
        az, roll = rng.uniform(0.0, 2.0 * np.pi), rng.uniform(-np.pi, np.pi)
        X_i = look_at_view_pose(
            centre, rng.uniform(2.3, 3.0), np.deg2rad(rng.uniform(15, 30)), az, roll, 0.0, 0.0
        )
        X_f = look_at_view_pose(
            centre,
            rng.uniform(1.8, 2.8),
            np.deg2rad(rng.uniform(20, 50)),
            az + np.pi + np.deg2rad(rng.uniform(-15, 15)),
            roll + rng.uniform(-0.3, 0.3),
            0.0,
            0.0,
        )
        tasks.append(Task(f"mirror_{seed}_{i}", X_i, X_f))
    return TaskSuite(DEFAULT_CAMERA, DEFAULT_POINTS_O, tuple(tasks))


def test_far_targets_seen_across_their_normal_converge_to_the_true_pose():
    suite = mirror_class_suite(8, seed=19)
    results = run_tasks(suite, suite.tasks, RunConfig())
    for r in results:
        assert r.status == "converged", (r.name, r.status, r.message)
        assert r.metrics.final_rotation_error_deg < 0.5
        # the reference was tracked (the failures lagged by 25-45 px before reaching the
        # frontal view; the image is 1280 x 960 px)
        assert r.metrics.max_tracking_error < 10.0, (r.name, r.metrics.max_tracking_error)


def test_exact_images_identify_the_plane_distance_within_the_first_frames():
    """With exact images the frame-to-frame motion under the known twist fixes ``1/d_i``:
    five frames of a slow, accelerating start (up to 2 cm/s, as at the start of the quintic
    law) give the true distance from a guess 2.5 times too small; the normalised-gradient
    observer has hardly moved by then (the lag that caused the class)."""
    K, P_O = DEFAULT_CAMERA.K, DEFAULT_POINTS_O
    X_OC = look_at_view_pose(P_O.mean(axis=0), 2.5, np.deg2rad(25.0), 0.3, 0.4, 0.0, 0.0)
    d_i = plane_distance(X_OC, P_O)
    n_i = X_OC[:3, :3].T @ np.array([0.0, 0.0, 1.0])  # target normal in the camera frame
    image = lambda X: project(K, points_in_camera(X, P_O))  # noqa: E731
    model = ServoModel.from_views(K, image(X_OC), n_i, np.eye(3))
    estimates = {}
    for estimator in ("least_squares", "gradient"):
        config = ControllerConfig(distance_guess_m=1.0, theta_estimator=estimator)
        state, X = initial_state(model, config), X_OC.copy()
        for k in range(6):
            p = image(X).ravel()
            state = servo_step(model, config, state, p, p, np.zeros_like(p))
            V = np.array([0.0, 0.002, 0.0, 0.004, 0.0, 0.002]) * k  # held over the frame
            state = replace(state, V_WC_C=V[None])
            R, t = se3.exp_twists(V[None], config.period_s)
            X = X @ se3.pose(R[0], t[0])
        p = image(X).ravel()
        estimates[estimator] = (
            1.0 / servo_step(model, config, state, p, p, np.zeros_like(p)).law.theta_hat[0]
        )
    assert abs(estimates["least_squares"] - d_i) < 1e-4 * d_i
    assert estimates["gradient"] < 0.5 * d_i
