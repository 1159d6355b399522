"""The disc board printed for a task: the largest discs (up to the default) that stay whole,
with a margin, in the initial, desired and auxiliary views; refused only below the detector's
minimum, naming the task and the view."""

from __future__ import annotations

import numpy as np
import pytest

from vsdrake.geometry.se3 import invert_pose, pose
from vsdrake.setup import disc_board as db
from vsdrake.tasks.model import auxiliary_pose
from vsdrake.tasks.suites import square_target

F = 800.0
K = np.array([[F, 0.0, 400.0], [0.0, F, 400.0], [0.0, 0.0, 1.0]])
BOUNDS = np.array([[0.0, 800.0], [0.0, 800.0]])
P = square_target(0.2)  # spacing 0.2 m: the default radius is 0.03 m
CAP = 0.15 * 0.2


def _frontal(gap_px: float, Z: float = 1.0) -> np.ndarray:
    """X_OC of a fronto-parallel camera at depth Z whose rightmost points (x_O = 0.1 m) are
    ``gap_px`` from the right border (u = 800)."""
    t_x = 0.1 - (400.0 - gap_px) * Z / F
    return pose(np.eye(3), [t_x, 0.0, -Z])


CENTRED = pose(np.eye(3), [0.0, 0.0, -1.0])


def _fit(views, **kw):
    return db.fitted_disc_radius_m(K, BOUNDS, 1.0, P, views, task="near", **kw)


def _clearance(views, radius, margin=0.0):
    return (
        min(
            float(
                db._clearance_px(
                    db.disc_rim_pixels(K, invert_pose(X), P, radius), BOUNDS, 1.0
                ).min()
            )
            for X in views.values()
        )
        - margin
    )


def test_a_task_that_fits_keeps_the_default_radius():
    views = {"initial": CENTRED, "desired": pose(np.eye(3), [0.05, 0.0, -2.0])}
    assert _fit(views) == pytest.approx(CAP, rel=1e-12)


def test_near_the_border_the_largest_whole_disc_with_the_margin():
    views = {"initial": _frontal(10.0), "desired": CENTRED}
    r = _fit(views)
    # fronto-parallel at 1 m: the disc's image is a circle of F r px; 10 px - 3 px margin
    assert r == pytest.approx((10.0 - db.DISC_BORDER_MARGIN_PX) / F, rel=1e-3)
    assert _clearance(views, r) >= db.DISC_BORDER_MARGIN_PX - 1e-9
    assert _clearance(views, 1.01 * r) < db.DISC_BORDER_MARGIN_PX  # the largest
    # a wider margin: smaller discs
    assert _fit(views, margin_px=5.0) == pytest.approx(5.0 / F, rel=1e-3)


def test_disc_image_size_is_the_radius_of_its_area():
    rim = db.disc_rim_pixels(K, invert_pose(CENTRED), P, 0.01)
    np.testing.assert_allclose(db.disc_radius_px(rim, 1.0), F * 0.01, rtol=1e-3)
    np.testing.assert_allclose(db.disc_radius_px(rim, 2.0), F * 0.01 / 2.0, rtol=1e-3)


def test_refused_only_below_the_detectors_minimum_naming_task_and_view():
    # 3 + 4.5 px: a disc of 4.5 px fits, above the 3 px minimum
    ok = _fit({"initial": CENTRED, "auxiliary": _frontal(7.5)})
    assert F * ok == pytest.approx(4.5, rel=1e-3)
    # 3 + 2 px at 1.2 m: discs of 2 px there (2.4 px at 1 m) would be below it
    with pytest.raises(db.DiscBoardError) as err:
        _fit({"initial": CENTRED, "desired": CENTRED, "auxiliary": _frontal(5.0, Z=1.2)})
    msg = str(err.value)
    assert msg.startswith("task 'near': auxiliary view: disc ")
    assert "2.00 px" in msg and "minimum of 3 px" in msg
    assert "whole 3 px inside the auxiliary view" in msg
    # 2 px discs are fine for a detector that takes 1.5 px
    two_px = _fit({"auxiliary": _frontal(5.0)}, min_radius_px=1.5)
    assert F * two_px == pytest.approx(2.0, rel=1e-3)
    # the minimum bites in the view where the discs are smallest, not where they are cut
    with pytest.raises(db.DiscBoardError, match=r"^task 'near': desired view: disc \d would"):
        # 4 px discs at 1 m are 2 px at 2 m
        _fit({"initial": _frontal(7.0), "desired": CENTRED @ pose(np.eye(3), [0, 0, -1.0])})


def test_a_point_within_the_margin_is_refused():
    with pytest.raises(
        db.DiscBoardError, match=r"task 'near': initial view: target point [03] is within 3 px"
    ):
        _fit({"initial": _frontal(2.0), "desired": CENTRED})
    with pytest.raises(db.DiscBoardError, match="initial view: target point"):
        _fit({"initial": _frontal(-5.0), "desired": CENTRED})  # outside the image


def test_the_three_views_of_a_task():
    X_WO = pose(np.eye(3), [0.3, -0.2, 1.0])
    X_WC_i, X_WC_d = X_WO @ _frontal(50.0), X_WO @ CENTRED
    views = db.task_views_OC(X_WO, X_WC_i, X_WC_d, [0.05, 0.0, 0.0])
    np.testing.assert_allclose(views["initial"], _frontal(50.0), atol=1e-12)
    np.testing.assert_allclose(views["desired"], CENTRED, atol=1e-12)
    np.testing.assert_allclose(
        views["auxiliary"], auxiliary_pose(_frontal(50.0), [0.05, 0.0, 0.0]), atol=1e-12
    )
