"""The disc board fitted to a task near the image border (rendered camera): the default discs
are cut by the border in the initial view, so the task was refused; the fitted discs are whole
and the loop converges."""

from __future__ import annotations

import numpy as np
import pytest

from tests.support.disc_boards import F, near_border_suite
from vsdrake.sim.run_options import RunOptions

pytestmark = pytest.mark.usefixtures("can_render")  # tests/conftest.py


def test_near_border_task_converges_with_the_fitted_discs(monkeypatch):
    from vsdrake.diagrams.target_geometry import TargetBoard

    import vsdrake.setup.prepare as prepare
    from vsdrake.app.run import run_task
    from vsdrake.setup.config import RunConfig

    suite = near_border_suite()
    config = RunConfig(camera="rendered", options=RunOptions(settle_window_s=2.0))
    with monkeypatch.context() as m:  # the fixed default board: refused
        m.setattr(prepare, "fitted_board", lambda *a, **k: TargetBoard())
        with pytest.raises(ValueError, match="initial view: disc.*not visible whole"):
            prepare.prepare_task(suite, "near_border", config)
    prepared = prepare.prepare_task(suite, "near_border", config)
    radius_px = F * prepared.render.board.disc_radius_m / 0.6
    assert 4.0 <= radius_px <= 5.0 + 1e-3  # 8 px - the 3 px margin, above the minimum
    result = run_task(suite, "near_border", config).to_json()
    assert result["status"] == "converged", result.get("message")
    assert not result["left_image"] and result["final_position_error_rel"] < 5e-3


def test_the_barrier_box_keeps_a_goal_nearer_the_border_than_the_largest_disc():
    """random_s33_0018 (tasks random seed 33, 800 x 800): discs fitted to the task, the
    largest 42.5 px in radius, a desired point nearer the border than that; the box shrunk by
    the full radius held the camera 5 px short of its goal (not converged, 0.9% off)."""
    from vsdrake.diagrams.servo_loops import _marker_box

    from vsdrake.tasks.scenario import Measurements

    bounds = np.array([[0.0, 800.0], [0.0, 800.0]])
    p_d = np.array([[400.0, 400.0], [775.0, 420.0], [500.0, 300.0], [390.0, 500.0]])
    meas = Measurements(np.eye(3), p_d, p_d, p_d, bounds, feature_radius=42.5)
    box = _marker_box(meas)
    assert np.all(p_d >= box[:, 0]) and np.all(p_d <= box[:, 1])
    np.testing.assert_allclose(box, [[25.0, 775.0], [25.0, 775.0]])
    far = Measurements(np.eye(3), p_d, p_d[[0, 0, 2, 3]], p_d, bounds, feature_radius=42.5)
    np.testing.assert_allclose(_marker_box(far), [[42.5, 757.5], [42.5, 757.5]])
