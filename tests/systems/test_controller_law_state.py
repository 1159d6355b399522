"""The controller system keeps its depth law's state in its Context: each context follows the
numpy controller (servo_step) bit for bit whatever the law, its discrete state holds the law's
rows task by task, two contexts of one system share nothing, and a stopped task's law state is
held."""

import numpy as np
import pytest

from tests.support.geometry import PAPER_K, random_task
from vsdrake.control.servo import ControllerConfig, ServoModel, initial_state, servo_step
from vsdrake.planning.from_images import plan_from_images
from vsdrake.systems.controller import AdaptiveIBVSController

M = 2


def _model(seed):
    models, views = [], []
    rng = np.random.default_rng(seed)
    for _ in range(M):
        _, _, _, _, p_i, p_f, p_a = random_task(rng)
        _, dec = plan_from_images(PAPER_K, p_i, p_f, p_a)
        models.append(ServoModel.from_views(PAPER_K, p_i, dec.solution.n, dec.H))
        views.append((p_i.ravel(), p_f.ravel()))
    p_i, p_f = (np.stack(v) for v in zip(*views, strict=True))
    return ServoModel.stack(models), p_i, p_f


def _fix(ctrl, ctx, x, x_d, depth, active=None):
    ctrl.GetInputPort("features").FixValue(ctx, x.ravel())
    ctrl.GetInputPort("features_desired").FixValue(ctx, x_d.ravel())
    ctrl.GetInputPort("features_desired_dot").FixValue(ctx, np.zeros(x.size))
    ctrl.GetInputPort("depth").FixValue(ctx, depth.ravel())
    if active is not None:
        ctrl.GetInputPort("active").FixValue(ctx, active)


def _observer_rows(ctrl, ctx):
    """The context's vector of [rest_frames, law state] per task."""
    return ctx.get_discrete_state(2).get_value().reshape(M, -1)


@pytest.mark.parametrize(
    "mode, noise, estimator",
    [
        ("plane", 0.0, "least_squares"),
        ("plane", 2e-5, "least_squares"),
        ("plane", 0.0, "gradient"),
        ("point", 0.0, "least_squares"),
        ("true", 0.0, "least_squares"),
        ("constant", 0.0, "least_squares"),
    ],
)
def test_each_context_holds_the_law_state_of_servo_step(mode, noise, estimator):
    model, p_i, p_f = _model(4)
    cfg = ControllerConfig(
        depth_mode=mode, noise_std=noise, distance_guess_m=1.4, theta_estimator=estimator
    )
    ctrl = AdaptiveIBVSController(model, cfg)
    a, b = ctrl.CreateDefaultContext(), ctrl.CreateDefaultContext()
    rng = np.random.default_rng(1)
    state = initial_state(model, cfg)
    law_type = cfg.depth_law.state_type
    assert _observer_rows(ctrl, a).shape == (M, 1 + law_type.row_size(4))
    for k in range(12):
        # a moving image (the controller does not care whether it follows its commands)
        x = p_i + 0.05 * (k / 12) * (p_f - p_i) + noise * rng.normal(size=p_i.shape)
        depth = np.full((M, 4), 1.0 + 0.01 * k)
        _fix(ctrl, a, x, p_f, depth)
        _fix(ctrl, b, p_i + 1e-4, p_f, depth)
        state = servo_step(model, cfg, state, x, p_f, np.zeros_like(x), depth)
        a.SetDiscreteState(ctrl.EvalUniquePeriodicDiscreteUpdate(a))
        b.SetDiscreteState(ctrl.EvalUniquePeriodicDiscreteUpdate(b))
        rows = _observer_rows(ctrl, a)
        assert np.array_equal(rows[:, 0], state.rest_frames)
        assert np.array_equal(rows[:, 1:], state.law.to_rows(M), equal_nan=True)
        held = law_type.from_rows(rows[:, 1:], 4)  # the law's state as the context holds it
        for name in law_type.per_task:
            assert np.array_equal(getattr(held, name), getattr(state.law, name), equal_nan=True), (
                name
            )
        np.testing.assert_array_equal(ctrl.GetOutputPort("V_WC_C").Eval(a), state.V_WC_C.ravel())
        np.testing.assert_array_equal(
            ctrl.GetOutputPort("depth_estimate").Eval(a), state.depth_estimate.ravel()
        )
    # the other context saw other features: its own state (nothing shared through the system)
    assert not np.array_equal(ctrl.GetOutputPort("V_WC_C").Eval(b), state.V_WC_C.ravel())
    fresh = ctrl.CreateDefaultContext()
    np.testing.assert_array_equal(ctrl.GetOutputPort("V_WC_C").Eval(fresh), 0.0)
    assert np.array_equal(
        _observer_rows(ctrl, fresh)[:, 1:], initial_state(model, cfg).law.to_rows(M), equal_nan=True
    )


@pytest.mark.parametrize("mode", ["plane", "point"])
def test_a_stopped_task_keeps_its_law_state_and_the_other_runs_alone(mode):
    model, p_i, p_f = _model(6)
    cfg = ControllerConfig(depth_mode=mode, distance_guess_m=1.2)
    ctrl = AdaptiveIBVSController(model, cfg)
    ctx = ctrl.CreateDefaultContext()
    state = initial_state(model, cfg)
    depth = np.ones((M, 4))
    for k in range(6):
        x = p_i + 0.01 * k * (p_f - p_i)
        run = np.array([1.0, 1.0 if k < 3 else 0.0])
        _fix(ctrl, ctx, x, p_f, depth, run)
        before = _observer_rows(ctrl, ctx).copy()
        ctx.SetDiscreteState(ctrl.EvalUniquePeriodicDiscreteUpdate(ctx))
        rows = _observer_rows(ctrl, ctx)
        if k < 3:
            state = servo_step(model, cfg, state, x, p_f, np.zeros_like(x))
            assert np.array_equal(rows[:, 1:], state.law.to_rows(M), equal_nan=True)
        else:  # task 1 ended: its law state held, task 0 follows servo_step on its own
            sub = servo_step(
                model.take([0]), cfg, state.take([0]), x[:1], p_f[:1], np.zeros((1, 8))
            )
            state = state.put([0], sub)
            assert np.array_equal(rows[1], before[1], equal_nan=True)
            assert np.array_equal(rows[0, 1:], sub.law.to_rows(1)[0], equal_nan=True)
            assert np.all(ctrl.GetOutputPort("V_WC_C").Eval(ctx)[6:] == 0.0)
