"""The depth laws as objects that own their state (vsdrake.control.depth): what each law
estimates over seeded camera motions, the numbers of the observer functions composed as the
controller composed them before the laws were objects (bit for bit), batch-mates that do not
matter, the task rows of a state (take/put, to_rows/from_rows), and the controller's use of
the configured law."""

import numpy as np
import pytest

from tests.support.geometry import PIXEL_K, random_task, relative_geometry
from vsdrake.control import depth as dep
from vsdrake.control.servo import ControllerConfig, ServoModel, initial_state, servo_step
from vsdrake.geometry.projection import points_in_camera, project
from vsdrake.geometry.se3 import exp_twist

T = 0.04
GAINS = dep.ObserverGains()
SIGMA_PX = 0.5
SIGMA_N = SIGMA_PX / np.sqrt(PIXEL_K[0, 0] * PIXEL_K[1, 1])


def _tasks(seed, M):
    """M random tasks: the controller's model (true normal and homography) and ground truth."""
    rng = np.random.default_rng(seed)
    truth, models = [], []
    for _ in range(M):
        P, Xi, Xf, _, p_i, _, _ = random_task(rng, PIXEL_K)
        R_if, tau, n_i, d_i = relative_geometry(Xi, Xf)
        H_fi = R_if.T @ (np.eye(3) - np.outer(tau, n_i))  # R_fi + t_fi n_i^T / d_i
        models.append(ServoModel.from_views(PIXEL_K, p_i, n_i, H_fi))
        truth.append((P, Xi, d_i))
    return ServoModel.stack(models), truth


def _frames(truth, seed, n_frames=40, noise_px=0.0, scale=1.0):
    """(p (M, N, 2), depths (M, N), V_prev (M, 6), V (M, 6)) per frame: each camera moves
    under random twists (the twist of frame k is held until frame k + 1)."""
    rng = np.random.default_rng(seed)
    X = [Xi.copy() for _, Xi, _ in truth]
    V_prev = np.zeros((len(truth), 6))
    out = []
    for _ in range(n_frames):
        p_C = np.stack([points_in_camera(X[m], P) for m, (P, _, _) in enumerate(truth)])
        p = project(PIXEL_K, p_C) + noise_px * rng.normal(size=p_C.shape[:-1] + (2,))
        V = scale * rng.normal(size=(len(truth), 6)) * [0.2, 0.2, 0.2, 0.1, 0.1, 0.1]
        out.append((p, p_C[..., 2], V_prev, V))
        X = [X[m] @ exp_twist(V[m], T) for m in range(len(truth))]
        V_prev = V
    return out


def _run(law, model, frames, sigma):
    """``(Z, corrected state, predicted state)`` per frame."""
    state, out = law.initial_state(model), []
    for p, depth, V_prev, _V in frames:
        x_n = model.normalize(p)
        frame = dep.DepthFrame(p, x_n, V_prev, sigma, depth if law.needs_true_depth else None)
        Z, corrected = law.correct(model, state, frame)
        state = law.predict(corrected, x_n, _V)
        out.append((Z, corrected, state))
    return out


def _plane(noise_px=0.0, d_hat=1.0, estimator="least_squares"):
    return dep.make_depth_law(
        "plane",
        gains=GAINS,
        period_s=T,
        distance_guess_m=d_hat,
        noise_std=noise_px,
        theta_estimator=estimator,
    )


def _depth_error(out, frames):
    return np.array(
        [
            np.max(np.abs(Z / depth - 1.0))
            for (Z, _, _), (_, depth, _, _) in zip(out, frames, strict=True)
        ]
    )


# ------------------------------------------------------------------------- what they estimate


def test_the_least_squares_plane_law_finds_the_depths_in_the_first_frames_of_motion():
    model, truth = _tasks(11, 6)
    frames = _frames(truth, 12, n_frames=10)
    law = _plane(d_hat=0.5 * 1.7)
    assert type(law) is dep.PlaneLaw and not law.noisy
    err = _depth_error(_run(law, model, frames, np.zeros(6)), frames)
    assert err[0] > 0.5  # a wrong prior, and no motion yet (the first frame)
    assert err[1] < 0.01 and np.all(err[4:] < 1e-3)  # the motion of one frame fixes 1/d_i


def test_the_gradient_plane_law_and_the_point_law_are_slow_but_get_there():
    model, truth = _tasks(11, 6)
    frames = _frames(truth, 12, n_frames=150)
    for law in (
        _plane(d_hat=0.85, estimator="gradient"),
        dep.PointLaw(GAINS, T, distance_guess_m=0.85),
    ):
        err = _depth_error(_run(law, model, frames, np.zeros(6)), frames)
        assert err[0] > 0.1 and err[10] > 1e-3, type(law).__name__  # not in a few frames
        assert err[-1] < 0.1 * err[0] and err[-1] < 0.02, type(law).__name__


def test_under_noise_the_plane_law_is_not_driven_at_rest_and_converges_under_motion():
    model, truth = _tasks(13, 5)
    law = _plane(noise_px=SIGMA_PX, d_hat=1.0)
    assert law.noisy
    sigma = np.full(5, SIGMA_N)
    still = _frames(truth, 14, n_frames=60, noise_px=SIGMA_PX, scale=0.0)
    theta = _run(law, model, still, sigma)[-1][1].theta_hat
    np.testing.assert_allclose(theta, 1.0, rtol=0.02)  # noise alone hardly moves the prior
    moving = _frames(truth, 14, n_frames=100, noise_px=SIGMA_PX)
    out = _run(law, model, moving, sigma)
    d_true = np.array([d for _, _, d in truth])
    np.testing.assert_allclose(1.0 / out[-1][1].theta_hat, d_true, rtol=0.05)
    assert np.all(np.isfinite(out[-1][1].zeta)) and np.all(out[-1][1].zeta_var > 0.0)


def test_the_oracle_and_the_constant_law():
    model, truth = _tasks(5, 3)
    frames = _frames(truth, 6, n_frames=5)
    for (Z, state, _), (_, depth, _, _) in zip(
        _run(dep.TrueDepthLaw(), model, frames, np.zeros(3)), frames, strict=True
    ):
        assert np.array_equal(Z, depth) and isinstance(state, dep.NoState)
    for Z, state, _ in _run(dep.ConstantDepthLaw(1.25), model, frames, np.zeros(3)):
        assert np.array_equal(Z, 1.25 * model.zeta_desired) and isinstance(state, dep.NoState)
    p, _, V_prev, _ = frames[0]
    with pytest.raises(ValueError, match="needs the true depths"):
        dep.TrueDepthLaw().correct(
            model, dep.NoState(), dep.DepthFrame(p, model.normalize(p), V_prev, np.zeros(3))
        )


def test_a_degenerate_frame_stops_an_exact_plane_law_and_is_bridged_under_noise():
    model, truth = _tasks(15, 2)
    frames = _frames(truth, 16, n_frames=3)
    p, _, V_prev, _ = frames[-1]
    edge_on = p.copy()
    edge_on[1, 2] = 0.5 * (edge_on[1, 0] + edge_on[1, 1])  # task 1: three collinear points
    with pytest.raises(ValueError, match=r"\(task 1 of the batch\)"):
        _run(_plane(), model, frames[:-1] + [(edge_on, None, V_prev, V_prev)], np.zeros(2))
    law = _plane(noise_px=SIGMA_PX)
    sigma = np.full(2, SIGMA_N)
    _, before, _ = _run(law, model, frames[:-1], sigma)[-1]
    state = law.predict(before, model.normalize(frames[-2][0]), V_prev)
    with pytest.raises(ValueError):  # noisy, but nothing to predict the ratios from
        law.correct(
            model,
            law.initial_state(model),
            dep.DepthFrame(edge_on, model.normalize(edge_on), V_prev, sigma),
        )
    Z, after = law.correct(
        model, state, dep.DepthFrame(edge_on, model.normalize(edge_on), V_prev, sigma)
    )
    assert np.all(np.isfinite(Z)) and np.all(np.isfinite(after.zeta))
    assert after.zeta_var[1] > before.zeta_var[1]  # predicted only: less certain


# ----------------------------------------------- the numbers of the functions composed by hand


def _by_hand_plane(model, frames, d_hat, sigma, gradient=False):
    """Law L2 composed from the observer functions as servo_step composed it before the laws
    were objects: ``(Z, theta_hat)`` per frame."""
    M, n = model.num_tasks, model.num_points
    theta, s_hat = np.full(M, 1.0 / d_hat), model.m_initial[:, :, :2].copy()
    zeta, zeta_var = np.full((M, n), np.nan), np.zeros(M)
    x_prev, rls = np.full((M, n, 2), np.nan), np.full(M, d_hat * d_hat)
    out = []
    for p, _, V_prev, V in frames:
        x_n = model.normalize(p)
        z, _ = model.depth_ratios(p, x_n)
        if sigma is not None:
            z, zeta_var = dep.filter_depth_ratios(zeta, zeta_var, z, x_n, V_prev, theta, T, sigma)
        if gradient:
            theta, _ = dep.plane_correct(theta, s_hat, x_n, z, V_prev, T, GAINS)
            s_hat = dep.plane_predict(theta, s_hat, x_n - s_hat, x_n, z, V, T, GAINS)
        else:
            ready = np.all(np.isfinite(x_prev), axis=(1, 2)) & np.isfinite(zeta).all(axis=1)
            if np.any(ready):
                info, th = dep.plane_rls_update(
                    rls,
                    theta,
                    np.where(ready[:, None, None], x_prev, x_n),
                    np.where(ready[:, None], zeta, 1.0),
                    x_n,
                    V_prev,
                    T,
                    np.full(M, 1e-5) if sigma is None else sigma,
                )
                lo = np.max(z, axis=1) / GAINS.max_depth_m
                th = np.clip(th, lo, np.maximum(lo, np.min(z, axis=1) / GAINS.min_depth_m))
                rls, theta = np.where(ready, info, rls), np.where(ready, th, theta)
        zeta, x_prev = z, x_n
        out.append((zeta / theta[:, None], theta.copy()))
    return out


@pytest.mark.parametrize(
    "noise_px, estimator",
    [(0.0, "least_squares"), (SIGMA_PX, "least_squares"), (0.0, "gradient")],
)
def test_the_plane_laws_give_the_numbers_of_the_functions_composed_by_hand(noise_px, estimator):
    model, truth = _tasks(1, 6)
    frames = _frames(truth, 2, noise_px=noise_px)
    sigma = np.full(6, SIGMA_N) if noise_px else None
    law = _plane(noise_px, 1.7, estimator)
    new = _run(law, model, frames, np.zeros(6) if sigma is None else sigma)
    for (Z, state, _), (Z_old, theta_old) in zip(
        new, _by_hand_plane(model, frames, 1.7, sigma, estimator == "gradient"), strict=True
    ):
        assert np.array_equal(Z, Z_old) and np.array_equal(state.theta_hat, theta_old)
        assert np.array_equal(law.inverse_distance(state), theta_old)


def test_the_point_law_gives_the_numbers_of_the_functions_composed_by_hand():
    model, truth = _tasks(3, 5)
    frames = _frames(truth, 4)
    rho, s_hat = model._c_initial / 0.8, model.m_initial[:, :, :2].copy()
    law = dep.PointLaw(GAINS, T, 0.8)
    for (Z, state, ahead), (p, _, V_prev, V) in zip(
        _run(law, model, frames, np.zeros(5)), frames, strict=True
    ):
        x_n = model.normalize(p)
        rho, _ = dep.point_correct(rho, s_hat, x_n, V_prev, T, GAINS)
        assert np.array_equal(Z, 1.0 / rho) and np.array_equal(state.rho_hat, rho)
        rho, s_hat = dep.point_predict(rho, s_hat, x_n - s_hat, x_n, V, T, GAINS)
        assert np.array_equal(ahead.rho_hat, rho) and np.array_equal(ahead.s_hat, s_hat)
    assert law.inverse_distance(state) is None


# ------------------------------------------------------------------------- tasks of a state


def _laws():
    return {
        "plane": (_plane(), 0.0),
        "plane_noise": (_plane(noise_px=SIGMA_PX), SIGMA_N),
        "plane_gradient": (_plane(estimator="gradient"), 0.0),
        "point": (dep.PointLaw(GAINS, T, 1.1), 0.0),
        "true": (dep.TrueDepthLaw(), 0.0),
        "constant": (dep.ConstantDepthLaw(1.1), 0.0),
    }


@pytest.mark.parametrize("name", list(_laws()))
def test_a_task_does_not_depend_on_its_batch_mates(name):
    law, sigma = _laws()[name]
    model, truth = _tasks(9, 7)
    frames = _frames(truth, 10, noise_px=SIGMA_PX if sigma else 0.0)
    full = _run(law, model, frames, np.full(7, sigma))
    idx = np.array([4, 0, 6])
    part = _run(
        law,
        model.take(idx),
        [(p[idx], d[idx], Vp[idx], V[idx]) for p, d, Vp, V in frames],
        np.full(3, sigma),
    )
    for (Z, _, state), (Z_part, _, state_part) in zip(full, part, strict=True):
        assert np.array_equal(Z[idx], Z_part)
        assert np.array_equal(state.take(idx).to_rows(3), state_part.to_rows(3), equal_nan=True)


@pytest.mark.parametrize("name", list(_laws()))
def test_take_put_and_rows_round_trip(name):
    law, sigma = _laws()[name]
    model, truth = _tasks(17, 5)
    frames = _frames(truth, 18, n_frames=4, noise_px=SIGMA_PX if sigma else 0.0)
    state = _run(law, model, frames, np.full(5, sigma))[-1][2]
    assert type(state) is law.state_type
    rows = state.to_rows(5)
    assert rows.shape == (5, law.state_type.row_size(model.num_points))
    back = law.state_type.from_rows(rows, model.num_points)
    assert np.array_equal(back.to_rows(5), rows, equal_nan=True)
    for name_, shape in law.state_type.per_task.items():  # the fields' shapes come back
        assert getattr(back, name_).shape == getattr(state, name_).shape, name_
    idx = np.array([3, 1])
    assert np.array_equal(state.put(idx, state.take(idx)).to_rows(5), rows, equal_nan=True)
    other = law.initial_state(model)
    mixed = state.put(idx, other.take(idx)).to_rows(5)
    keep = np.array([0, 2, 4])
    assert np.array_equal(mixed[keep], rows[keep], equal_nan=True)
    assert np.array_equal(mixed[idx], other.to_rows(5)[idx], equal_nan=True)
    assert np.array_equal(state.take(np.arange(5) == 2).to_rows(1), rows[2:3], equal_nan=True)


# ------------------------------------------------------------------------- in the controller


def test_the_config_builds_its_law_once():
    for mode, noise, estimator, kind in (
        ("plane", 0.0, "least_squares", dep.PlaneLaw),
        ("plane", 0.0, "gradient", dep.PlaneGradientLaw),
        ("plane", 0.1, "gradient", dep.PlaneLaw),  # under noise always least squares
        ("point", 0.1, "least_squares", dep.PointLaw),
        ("true", 0.1, "least_squares", dep.TrueDepthLaw),
        ("constant", 0.1, "least_squares", dep.ConstantDepthLaw),
    ):
        cfg = ControllerConfig(depth_mode=mode, noise_std=noise, theta_estimator=estimator)
        assert type(cfg.depth_law) is kind and cfg.depth_law is cfg.depth_law
        assert cfg.depth_law.name == mode
    assert ControllerConfig(noise_std=0.1).depth_law.noisy
    assert not ControllerConfig().depth_law.noisy
    with pytest.raises(ValueError, match="depth_mode must be one of"):
        dep.make_depth_law("magic", gains=GAINS, period_s=T, distance_guess_m=1.0, noise_std=0.0)


@pytest.mark.parametrize("mode", ["plane", "point", "true", "constant"])
def test_servo_step_corrects_with_the_law_and_keeps_its_prediction(mode):
    model, truth = _tasks(7, 4)
    cfg = ControllerConfig(depth_mode=mode, distance_guess_m=0.8)
    law, state = cfg.depth_law, initial_state(model, cfg)
    assert type(state.law) is law.state_type
    for p, depth, _, _ in _frames(truth, 8, 3):
        x = p.reshape(4, -1)
        new = servo_step(model, cfg, state, x, x + 1.0, np.zeros_like(x), depth)
        x_n = model.normalize(p)
        Z, corrected = law.correct(
            model, state.law, dep.DepthFrame(p, x_n, state.V_WC_C, np.zeros(4), depth)
        )
        assert np.array_equal(new.depth_estimate, Z)
        predicted = law.predict(corrected, x_n, new.V_WC_C)
        assert np.array_equal(new.law.to_rows(4), predicted.to_rows(4), equal_nan=True)
        state = new
    assert np.array_equal(state.take([2]).law.to_rows(1), state.law.to_rows(4)[2:3])
