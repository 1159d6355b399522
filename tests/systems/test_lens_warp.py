"""LensWarp: the wide pinhole render in, the raw image out (the camera's size), as the numpy
warp makes it; a render of the wrong size is refused."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.sensors import ImageRgba8U

from vsdrake.systems.lens_warp import LensWarp
from vsdrake.vision.discs import pixel_camera
from vsdrake.vision.lens_warp import lens_warp_map, warp_image

# K in metres-like image units with 10-unit pixels: the system converts to pixels
K = np.array([[2500.0, 0.0, 1600.0], [0.0, 2500.0, 1200.0], [0.0, 0.0, 1.0]])
BOUNDS = np.array([[0.0, 3200.0], [0.0, 2400.0]])
PIXEL = 20.0
LENS = np.array([-0.25, 0.08, 0.0005, -0.0003, 0.0])


def _image(width, height, seed):
    img = ImageRgba8U(width, height)
    img.mutable_data[:] = np.random.default_rng(seed).integers(
        0, 256, (height, width, 4), dtype=np.uint8
    )
    return img


def test_the_output_is_the_warped_render_of_the_camera_size():
    warp = LensWarp(K, BOUNDS, PIXEL, LENS)
    K_px, w, h = pixel_camera(K, BOUNDS, PIXEL)
    expected_map = lens_warp_map(K_px, w, h, LENS)
    assert warp.warp_map is expected_map
    assert warp.render_size == expected_map.render_size and warp.render_size > (w, h)
    np.testing.assert_array_equal(warp.K_render_px, expected_map.K_render)
    render = _image(*warp.render_size, seed=4)
    context = warp.CreateDefaultContext()
    warp.GetInputPort("color_image").FixValue(context, render)
    out = warp.GetOutputPort("color_image").Eval(context)
    assert (out.width(), out.height()) == (w, h) == (160, 120)
    np.testing.assert_array_equal(out.data, warp_image(np.asarray(render.data), expected_map))


def test_a_render_of_the_wrong_size_is_refused():
    warp = LensWarp(K, BOUNDS, PIXEL, LENS)
    context = warp.CreateDefaultContext()
    warp.GetInputPort("color_image").FixValue(context, _image(160, 120, seed=5))
    with pytest.raises(ValueError, match="expected an RGBA uint8 render"):
        warp.GetOutputPort("color_image").Eval(context)
