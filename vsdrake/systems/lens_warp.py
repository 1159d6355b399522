"""The rendered camera's lens: a wide pinhole render warped into the distorted raw image."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from vsdrake.vision.discs import pixel_camera
from vsdrake.vision.lens_warp import LensWarpMap, lens_warp_map, warp_image

__all__ = ["LensWarp"]


class LensWarp(LeafSystem):
    """Warps the pinhole render of a lens camera's render camera into its raw image.

    .. pydrake_system::

        name: LensWarp
        input_ports:
        - color_image
        output_ports:
        - color_image

    - ``color_image`` (input, abstract ``ImageRgba8U``): the pinhole render of the render
      camera (:attr:`render_size`, :attr:`K_render_px`), which holds every raw pixel's ray
      (:func:`vsdrake.vision.lens_warp.render_camera`).
    - ``color_image`` (output, abstract ``ImageRgba8U``): the distorted raw image, the
      camera's own size: each pixel the render bilinearly sampled at its ray
      (:func:`vsdrake.vision.lens_warp.warp_image`).

    The remap is computed once per camera and lens (and shared by every ``LensWarp`` of the
    process with the same ones).

    Parameters
    ----------
    K : (3, 3) array
        The camera's true intrinsics, in K's image units.
    image_bounds : (2, 2) array
        ``[[u_min, u_max], [v_min, v_max]]`` of the raw image, in K's units.
    pixel_size : float
        K's image units per pixel.
    distortion : (4,) or (5,) array or None
        The true lens ``[k1, k2, p1, p2(, k3)]`` (:mod:`vsdrake.geometry.distortion`).
    """

    def __init__(self, K, image_bounds, pixel_size, distortion):
        super().__init__()
        K_px, width, height = pixel_camera(K, image_bounds, pixel_size)
        self._map = lens_warp_map(K_px, width, height, distortion)
        w_r, h_r = self._map.render_size
        self._image = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(w_r, h_r))
        )
        self.DeclareAbstractOutputPort(
            "color_image", lambda: AbstractValue.Make(ImageRgba8U(width, height)), self._calc
        )

    @property
    def warp_map(self) -> LensWarpMap:
        """The render camera and the remap."""
        return self._map

    @property
    def render_size(self) -> tuple[int, int]:
        """``(width, height)`` [px] the input image must have."""
        return self._map.render_size

    @property
    def K_render_px(self) -> np.ndarray:
        """(3, 3) the render camera's pixel intrinsics (origin at the top-left corner)."""
        return self._map.K_render.copy()

    def _calc(self, context, output) -> None:
        render = self._image.Eval(context)
        raw = warp_image(np.asarray(render.data), self._map)
        image = output.get_mutable_value()
        width, height = self._map.raw_size
        if image.width() != width or image.height() != height:
            image.resize(width, height)
        image.mutable_data[:] = raw
