"""The lens as an image warp: the render camera holds every raw pixel's ray, a blob of the
pinhole render lands where the lens model says, no lens is an exact copy, bad input is
refused."""

from __future__ import annotations

import numpy as np
import pytest

from vsdrake.geometry.distortion import DistortionError, distort_pixels, undistort_pixels
from vsdrake.vision.lens_warp import (
    RENDER_PAD_PX,
    WEIGHT_ONE,
    LensWarpMap,
    bilinear_taps,
    lens_warp_map,
    raw_pixel_rays,
    remap_positions,
    render_camera,
    warp_image,
)

K_PX = np.array([[250.0, 0.0, 161.0], [0.0, 250.0, 119.0], [0.0, 0.0, 1.0]])
W, H = 320, 240
LENS = np.array([-0.28, 0.09, 0.001, -0.0005, 0.0])


def _pixel_centres(width, height):
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    return np.stack([u, v], axis=-1)


def test_raw_pixel_rays_are_the_undistorted_pixel_centres():
    uv = raw_pixel_rays(K_PX, W, H, LENS)
    expected = undistort_pixels(_pixel_centres(W, H), K_PX, LENS)
    np.testing.assert_allclose(uv, expected, atol=1e-8)
    np.testing.assert_allclose(distort_pixels(uv, K_PX, LENS), _pixel_centres(W, H), atol=1e-8)


def test_the_render_camera_holds_every_ray_with_its_pad():
    K_r, w_r, h_r = render_camera(K_PX, W, H, LENS)
    np.testing.assert_array_equal(K_r[:2, :2], K_PX[:2, :2])  # the same focal lengths
    shift = K_r[:2, 2] - K_PX[:2, 2]
    np.testing.assert_array_equal(shift, np.round(shift))  # whole pixels
    assert w_r > W and h_r > H  # barrel: the raw border bulges out in pinhole coordinates
    pos = remap_positions(raw_pixel_rays(K_PX, W, H, LENS), K_PX, K_r).reshape(-1, 2)
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    assert np.all(lo >= RENDER_PAD_PX) and np.all(lo < RENDER_PAD_PX + 1)
    assert np.all(hi <= np.array([w_r, h_r]) - 1 - RENDER_PAD_PX)
    assert np.all(hi > np.array([w_r, h_r]) - 2 - RENDER_PAD_PX)


def test_no_lens_is_the_raw_camera_and_an_exact_copy():
    K_r, w_r, h_r = render_camera(K_PX, W, H, None)
    np.testing.assert_array_equal(K_r, K_PX)
    assert (w_r, h_r) == (W, H)
    warp = lens_warp_map(K_PX, W, H, np.zeros(5))
    assert warp.identity and warp.render_size == (W, H)
    img = np.random.default_rng(1).integers(0, 256, (H, W, 4), dtype=np.uint8)
    out = warp_image(img, warp)
    np.testing.assert_array_equal(out, img)
    assert out is not img


def test_the_bilinear_gather_at_pixel_centres_is_an_exact_copy():
    # the general path (not the no-lens shortcut), taps at whole positions up to the last
    # row and column
    pos = (_pixel_centres(W, H) - 0.5).reshape(-1, 2)
    index, weights = bilinear_taps(pos, W, H)
    assert weights.sum(axis=0).tolist() == [WEIGHT_ONE] * (W * H)
    warp = LensWarpMap(K_PX, (W, H), K_PX, (W, H), index, weights, identity=False)
    img = np.random.default_rng(2).integers(0, 256, (H, W, 4), dtype=np.uint8)
    np.testing.assert_array_equal(warp_image(img, warp), img)


def test_bilinear_weights_interpolate_and_sum_to_one():
    rng = np.random.default_rng(3)
    pos = rng.uniform([0.0, 0.0], [W - 1.0, H - 1.0], size=(2000, 2))
    index, weights = bilinear_taps(pos, W, H)
    assert np.all(weights.sum(axis=0) == WEIGHT_ONE)
    # an affine image is reproduced: sum w_k * (column_k, row_k) = the position
    col, row = index % W, index // W
    cols = np.stack([col, col + 1, col, col + 1]).astype(float)
    rows = np.stack([row, row, row + 1, row + 1]).astype(float)
    got = np.stack([(weights * cols).sum(0), (weights * rows).sum(0)], axis=-1) / WEIGHT_ONE
    np.testing.assert_allclose(got, pos, atol=1.0 / WEIGHT_ONE)


def _blobs(K_r, w_r, h_r, centres_u, sigma):
    """A render (h_r, w_r, 4) with Gaussian blobs at pinhole positions ``centres_u`` (pixels
    of the raw K, undistorted)."""
    shift = K_r[:2, 2] - K_PX[:2, 2]
    u, v = np.meshgrid(np.arange(w_r) + 0.5, np.arange(h_r) + 0.5)
    g = np.zeros((h_r, w_r))
    for c in centres_u + shift:
        g += np.exp(-((u - c[0]) ** 2 + (v - c[1]) ** 2) / (2.0 * sigma**2))
    img = np.zeros((h_r, w_r, 4), dtype=np.uint8)
    img[..., 0] = np.clip(np.rint(255.0 * g), 0, 255)
    img[..., 3] = 255
    return img


def test_a_blob_lands_where_the_lens_model_puts_it():
    warp = lens_warp_map(K_PX, W, H, LENS)
    # blobs from the centre to near the corners (raw positions), in the pinhole render
    raw = np.array(
        [[160.0, 120.0], [40.0, 30.0], [285.0, 40.0], [30.0, 215.0], [290.0, 212.0], [200.0, 90.0]]
    )
    centres_u = undistort_pixels(raw, K_PX, LENS)
    out = warp_image(_blobs(warp.K_render, *warp.render_size, centres_u, 1.6), warp)
    assert out.shape == (H, W, 4) and np.all(out[..., 3] == 255)
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    I = out[..., 0].astype(float)
    for p in raw:
        box = (np.abs(u - p[0]) < 8) & (np.abs(v - p[1]) < 8)
        w = np.where(box, I, 0.0)
        centroid = np.array([(w * u).sum(), (w * v).sum()]) / w.sum()
        # the centroid of a warped blob of sigma 1.6 px: sub-pixel (the warp's curvature
        # over the blob and 8-bit levels leave a few hundredths)
        np.testing.assert_allclose(centroid, p, atol=0.05)
    # the lens moves the corner blobs by pixels: the test would see a missing warp
    assert np.linalg.norm(centres_u[1] - raw[1]) > 5.0


def test_the_map_is_computed_once_per_camera_and_lens():
    a = lens_warp_map(K_PX, W, H, LENS)
    assert lens_warp_map(K_PX.copy(), W, H, list(LENS)) is a
    assert lens_warp_map(K_PX, W, H, LENS * 0.5) is not a
    with pytest.raises(ValueError):
        a.index[0] = 0  # shared: read-only


def test_a_folding_lens_is_refused():
    with pytest.raises(DistortionError, match="cannot undistort|fold"):
        lens_warp_map(K_PX, W, H, [-0.9, 0.0, 0.0, 0.0, 0.0])


def test_a_render_of_the_wrong_size_is_refused():
    warp = lens_warp_map(K_PX, W, H, LENS)
    with pytest.raises(ValueError, match=r"expected an RGBA uint8 render of \d+x\d+ px"):
        warp_image(np.zeros((H, W, 4), dtype=np.uint8), warp)


def test_skewed_intrinsics_are_refused():
    K = K_PX.copy()
    K[0, 1] = 0.5
    with pytest.raises(ValueError, match="skew"):
        lens_warp_map(K, W, H, LENS)
