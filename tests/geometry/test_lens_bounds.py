"""The sensor seen through a lens in undistorted coordinates, and the stacked forward model."""

from __future__ import annotations

import numpy as np
import pytest

from vsdrake.geometry import distortion as D

K = np.array([[900.0, 0.0, 639.5], [0.0, 900.0, 479.5], [0.0, 0.0, 1.0]])
BOUNDS = np.array([[-0.5, 1279.5], [-0.5, 959.5]])
BARREL = np.array([-0.28, 0.09, 0.001, -0.0005, 0.0])
PINCUSHION = np.array([0.2, 0.0, 0.0, 0.0, 0.0])


def _inside(p, b, tol=1e-6):
    return np.all((p[..., 0] >= b[0, 0] - tol) & (p[..., 0] <= b[0, 1] + tol)
                  & (p[..., 1] >= b[1, 0] - tol) & (p[..., 1] <= b[1, 1] + tol))


@pytest.mark.parametrize("lens", [BARREL, PINCUSHION], ids=["barrel", "pincushion"])
def test_the_undistorted_rectangle_lies_on_the_sensor(lens):
    rect = D.undistorted_image_bounds(BOUNDS, K, lens)
    grid = np.stack(np.meshgrid(np.linspace(*rect[0], 41), np.linspace(*rect[1], 31)), -1)
    raw = D.distort_pixels(grid.reshape(-1, 2), K, lens)
    assert _inside(raw, BOUNDS, tol=1e-6)
    # and it is the largest such rectangle: each side touches the sensor's border
    mids = np.array([[rect[0, 0], 479.5], [rect[0, 1], 479.5], [639.5, rect[1, 0]],
                     [639.5, rect[1, 1]]])
    if lens is PINCUSHION:  # the border is pulled in at the corners: the corners touch
        mids = np.array([[rect[0, 0], rect[1, 0]], [rect[0, 1], rect[1, 1]]])
    gap = np.abs(D.distort_pixels(mids, K, lens)[:, None, :] - BOUNDS.T[None]).min(axis=(1, 2))
    assert gap.max() < 0.5  # pixels


def test_barrel_distortion_widens_and_pincushion_narrows_the_rectangle():
    wide = D.undistorted_image_bounds(BOUNDS, K, BARREL)
    narrow = D.undistorted_image_bounds(BOUNDS, K, PINCUSHION)
    assert wide[0, 0] < BOUNDS[0, 0] and wide[0, 1] > BOUNDS[0, 1]
    assert narrow[0, 0] > BOUNDS[0, 0] and narrow[1, 1] < BOUNDS[1, 1]
    np.testing.assert_array_equal(D.undistorted_image_bounds(BOUNDS, K, None), BOUNDS)


def test_stacked_distortion_matches_one_camera_at_a_time():
    rng = np.random.default_rng(4)
    Ks = np.stack([K, K * [[1.1], [0.9], [1.0]]])
    Ks[1, 0, 1] = 2.0  # skew
    lenses = np.stack([BARREL, np.zeros(5)])
    uv = rng.uniform([0, 0], [1280, 960], (2, 7, 2))
    out = D.distort_stacked_pixels(uv, Ks, lenses)
    for m in range(2):
        np.testing.assert_allclose(out[m], D.distort_pixels(uv[m], Ks[m], lenses[m]), atol=1e-9)


def test_lenient_undistortion_keeps_a_point_past_the_fold():
    lens = [-0.5, 0.0, 0.0, 0.0, 0.0]  # folds at r = 0.816: r_d at most 0.544
    inside = D.normalized_to_pixels(np.array([[0.3, 0.1]]), K, lens)
    beyond = K[:2, :2] @ [0.9, 0.0] + K[:2, 2]  # a distorted radius no ray reaches
    out = D.undistort_pixels_lenient(np.vstack([inside, beyond]), K, lens)
    np.testing.assert_allclose(out[0], D.normalized_to_pixels([[0.3, 0.1]], K, None)[0],
                               atol=1e-6)
    np.testing.assert_array_equal(out[1], beyond)
    with pytest.raises(D.DistortionError):
        D.undistort_pixels(beyond[None], K, lens)
