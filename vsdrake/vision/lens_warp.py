"""A lens as an image warp: a pinhole render remapped into the distorted (raw) image (numpy).

A renderer draws pinhole images; a camera with a lens (:mod:`vsdrake.geometry.distortion`,
plumb_bob) images the same rays at distorted positions. The raw image is made from a pinhole
render in two steps, both computed once per camera and lens (:func:`lens_warp_map`, cached):

1. The *render camera* (:func:`render_camera`): the pinhole camera with the raw camera's focal
   lengths whose image holds every raw pixel's ray. Each raw pixel centre is undistorted; the
   bounding box of those points, plus a pad of 2 pixels, is the render image, so its principal
   point is the raw one shifted by a whole number of pixels (barrel distortion, ``k1 < 0``,
   bends the raw image's border outwards in pinhole coordinates: the render is wider).
2. The *remap*: raw pixel ``(i, j)`` takes the render's colour at its undistorted centre,
   sampled bilinearly (:func:`warp_image`). The integer indices and fixed-point weights of the
   four taps are precomputed, so a frame is four gathers and a weighted sum.

Pixel coordinates are those of :func:`vsdrake.vision.discs.pixel_camera` (and of Drake's
renderer as the detectors read it): the origin at the image's top-left *corner*, the centre of
pixel ``[row i, column j]`` at ``(j + 0.5, i + 0.5)``. Without a lens the render camera is the
raw camera and the warp is an exact copy.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from vsdrake.geometry.distortion import (
    as_coefficients,
    check_invertible,
    monotonic_radius,
    undistort,
)

__all__ = [
    "RENDER_PAD_PX",
    "WEIGHT_ONE",
    "LensWarpMap",
    "raw_pixel_rays",
    "render_camera",
    "remap_positions",
    "bilinear_taps",
    "lens_warp_map",
    "warp_image",
]

#: Pixels of the render image beyond the outermost raw pixel ray, on each side.
RENDER_PAD_PX = 2
#: The fixed-point unit of the bilinear weights (the four weights of a pixel sum to it):
#: positions are resolved to 1/256 pixel and an 8-bit channel times a weight fits 16 bits.
WEIGHT_ONE = 256


@dataclass(frozen=True, eq=False)
class LensWarpMap:
    """A raw camera's render camera and the remap from its render to the raw image.

    Attributes
    ----------
    K_raw : numpy.ndarray, shape (3, 3)
        The raw camera's pixel intrinsics (origin at the top-left corner).
    raw_size : tuple of int
        ``(width, height)`` of the raw image [px].
    K_render : numpy.ndarray, shape (3, 3)
        The render camera's pixel intrinsics (``K_raw`` with the principal point shifted).
    render_size : tuple of int
        ``(width, height)`` of the render image [px].
    index : numpy.ndarray, shape (height * width,), intp
        Per raw pixel (row-major), the flat render index of its top-left tap.
    weights : numpy.ndarray, shape (4, height * width), uint32
        The taps' weights (top-left, top-right, bottom-left, bottom-right), summing to
        :data:`WEIGHT_ONE`.
    identity : bool
        No lens: the render is the raw image (the warp copies it).
    """

    K_raw: np.ndarray
    raw_size: tuple[int, int]
    K_render: np.ndarray
    render_size: tuple[int, int]
    index: np.ndarray
    weights: np.ndarray
    identity: bool


def raw_pixel_rays(
    K_px: ArrayLike, width: int, height: int, coeffs: ArrayLike | None
) -> np.ndarray:
    """The undistorted pixel position (pinhole image of ``K_px``) of every raw pixel centre.

    Newton's method on all pixels at once from the distorted position; the few pixels it does
    not settle to the residual tolerance (or that land beyond the lens's fold) are solved by
    the damped, checked :func:`vsdrake.geometry.distortion.undistort`.

    Parameters
    ----------
    K_px : array_like, shape (3, 3)
        Raw pixel intrinsics, origin at the top-left corner, no skew.
    width : int
        Raw image width [px].
    height : int
        Raw image height [px].
    coeffs : array_like, shape (4,) or (5,), or None
        The lens ``[k1, k2, p1, p2(, k3)]``.

    Returns
    -------
    numpy.ndarray, shape (height, width, 2)
        ``[u, v]`` [px] of pixel ``[row i, column j]`` in the pinhole image of ``K_px``.

    Raises
    ------
    vsdrake.geometry.distortion.DistortionError
        If the lens folds the image (some raw pixel has no unique ray).
    """
    K = np.asarray(K_px, dtype=float)
    c = as_coefficients(coeffs)
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    xd = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]], axis=-1)
    if np.any(c != 0.0):
        check_invertible(c, K, [[0.0, width], [0.0, height]])
        x = _newton(xd.reshape(-1, 2), c).reshape(xd.shape)
    else:
        x = xd
    return np.stack([K[0, 0] * x[..., 0] + K[0, 2], K[1, 1] * x[..., 1] + K[1, 2]], axis=-1)


def _newton(xd: np.ndarray, c: np.ndarray, max_iter: int = 20, tol: float = 1e-12):
    """Undistorted normalised points (N, 2) of ``xd``: plain Newton on all points (contiguous
    coordinate arrays), then the checked iteration for the points that did not settle."""
    tx, ty = np.ascontiguousarray(xd[:, 0]), np.ascontiguousarray(xd[:, 1])
    x, y = tx.copy(), ty.copy()
    for _ in range(max_iter):
        rx, ry, j00, j01, j11 = _residual(x, y, tx, ty, c)
        det = j00 * j11 - j01 * j01
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            x -= (j11 * rx - j01 * ry) / det
            y -= (j00 * ry - j01 * rx) / det
        if not np.nanmax(np.abs(rx)) + np.nanmax(np.abs(ry)) > 1e-3 * tol:
            break
    rx, ry, j00, j01, j11 = _residual(x, y, tx, ty, c)
    with np.errstate(invalid="ignore"):
        bad = ~(np.hypot(rx, ry) <= tol) | ~(j00 * j11 - j01 * j01 > 0.0)
        bad |= ~(np.hypot(x, y) < monotonic_radius(c))
    out = np.stack([x, y], axis=-1)
    if bad.any():
        out[bad] = undistort(xd[bad], c)
    return out


def _residual(x, y, tx, ty, c):
    """``distort(x, y) - (tx, ty)`` and the Jacobian ``(j00, j01 = j10, j11)``."""
    k1, k2, p1, p2, k3 = c
    xx, yy, xy = x * x, y * y, x * y
    r2 = xx + yy
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    g2 = 2.0 * (k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2))
    rx = x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xx) - tx
    ry = y * radial + p1 * (r2 + 2.0 * yy) + 2.0 * p2 * xy - ty
    j01 = xy * g2 + 2.0 * (p1 * x + p2 * y)
    j00 = radial + xx * g2 + 2.0 * p1 * y + 6.0 * p2 * x
    j11 = radial + yy * g2 + 6.0 * p1 * y + 2.0 * p2 * x
    return rx, ry, j00, j01, j11


def render_camera(
    K_px: ArrayLike, width: int, height: int, coeffs: ArrayLike | None, pad_px: int = RENDER_PAD_PX
):
    """The pinhole camera whose image holds every raw pixel's ray.

    Parameters
    ----------
    K_px : array_like, shape (3, 3)
        Raw pixel intrinsics, origin at the top-left corner, no skew.
    width : int
        Raw image width [px].
    height : int
        Raw image height [px].
    coeffs : array_like, shape (4,) or (5,), or None
        The lens ``[k1, k2, p1, p2(, k3)]``.
    pad_px : int
        Render pixels beyond the outermost ray on each side (>= 1 for the bilinear taps).

    Returns
    -------
    K_render : numpy.ndarray, shape (3, 3)
        ``K_px`` with the principal point shifted by whole pixels (the same focal lengths).
    width_render : int
        Render width [px].
    height_render : int
        Render height [px]. Without a lens: ``K_px``, ``width``, ``height``.
    """
    uv = raw_pixel_rays(K_px, width, height, coeffs)
    return _render_camera(np.asarray(K_px, dtype=float), uv, width, height, coeffs, pad_px)


def _render_camera(K, uv, width, height, coeffs, pad_px):
    if not np.any(as_coefficients(coeffs) != 0.0):
        return K.copy(), int(width), int(height)
    lo, hi = uv.reshape(-1, 2).min(axis=0), uv.reshape(-1, 2).max(axis=0)
    # sample index x = u + shift - 0.5 must satisfy pad <= x <= size - 1 - pad
    shift = np.ceil(pad_px + 0.5 - lo)
    size = np.ceil(hi + shift - 0.5 + pad_px).astype(int) + 1
    K_render = K.copy()
    K_render[:2, 2] += shift
    return K_render, int(size[0]), int(size[1])


def remap_positions(uv: ArrayLike, K_px: ArrayLike, K_render: ArrayLike) -> np.ndarray:
    """Where raw pixels sample the render, in render pixel *indices* (centre of ``[i, j]``
    at ``(j, i)``).

    Parameters
    ----------
    uv : array_like, shape (..., 2)
        The raw pixels' undistorted positions in the pinhole image of ``K_px`` [px]
        (:func:`raw_pixel_rays`).
    K_px : array_like, shape (3, 3)
        Raw pixel intrinsics.
    K_render : array_like, shape (3, 3)
        Render pixel intrinsics (the same focal lengths).

    Returns
    -------
    numpy.ndarray, shape (..., 2)
        ``[column, row]`` fractional positions in the render image.
    """
    shift = np.asarray(K_render, dtype=float)[:2, 2] - np.asarray(K_px, dtype=float)[:2, 2]
    return np.asarray(uv, dtype=float) + shift - 0.5


def bilinear_taps(positions: ArrayLike, render_width: int, render_height: int):
    """Integer taps and fixed-point weights of bilinear sampling at fractional positions.

    Parameters
    ----------
    positions : array_like, shape (P, 2)
        ``[column, row]`` positions in render pixel indices.
    render_width : int
        Render width [px].
    render_height : int
        Render height [px].

    Returns
    -------
    index : numpy.ndarray, shape (P,), intp
        Flat index ``row0 * render_width + column0`` of each top-left tap.
    weights : numpy.ndarray, shape (4, P), uint32
        Top-left, top-right, bottom-left, bottom-right weights summing to :data:`WEIGHT_ONE`.

    Raises
    ------
    ValueError
        If a position's taps fall outside the render image.
    """
    p = np.asarray(positions, dtype=float)
    c0 = np.floor(p)
    f = np.rint((p - c0) * WEIGHT_ONE)  # fractions in 1/256 pixel
    carry = f >= WEIGHT_ONE  # a fraction that rounds up to a whole pixel moves the tap
    c0, f = c0 + carry, np.where(carry, 0.0, f)
    last = c0 == np.array([render_width - 1, render_height - 1])  # on the last column / row:
    c0, f = c0 - last, np.where(last, float(WEIGHT_ONE), f)  # all weight on the far tap
    cols, rows = c0[:, 0].astype(np.intp), c0[:, 1].astype(np.intp)
    if (
        cols.min() < 0
        or rows.min() < 0
        or cols.max() > render_width - 2
        or rows.max() > render_height - 2
    ):
        raise ValueError(
            f"bilinear_taps: positions outside the {render_width}x{render_height} render image"
        )
    fx, fy = f[:, 0], f[:, 1]
    w11 = np.rint(fx * fy / WEIGHT_ONE)
    w01 = fx - w11  # top-right: fx (1 - fy), so each row's weights sum exactly
    w10 = fy - w11
    w00 = WEIGHT_ONE - w01 - w10 - w11
    weights = np.stack([w00, w01, w10, w11]).astype(np.uint32)
    return rows * render_width + cols, weights


@functools.lru_cache(maxsize=8)
def _cached_map(key) -> LensWarpMap:
    K_flat, width, height, coeffs, pad_px = key
    K = np.array(K_flat, dtype=float).reshape(3, 3)
    uv = raw_pixel_rays(K, width, height, coeffs)
    K_r, w_r, h_r = _render_camera(K, uv, width, height, coeffs, pad_px)
    identity = not any(coeffs)
    index, weights = bilinear_taps(remap_positions(uv, K, K_r).reshape(-1, 2), w_r, h_r)
    for a in (K, K_r, index, weights):
        a.setflags(write=False)
    return LensWarpMap(K, (int(width), int(height)), K_r, (w_r, h_r), index, weights, identity)


def lens_warp_map(
    K_px: ArrayLike, width: int, height: int, coeffs: ArrayLike | None, pad_px: int = RENDER_PAD_PX
) -> LensWarpMap:
    """The render camera and the remap of a raw camera with a lens (cached per camera+lens).

    Parameters
    ----------
    K_px : array_like, shape (3, 3)
        Raw pixel intrinsics, origin at the top-left corner, no skew.
    width : int
        Raw image width [px].
    height : int
        Raw image height [px].
    coeffs : array_like, shape (4,) or (5,), or None
        The lens ``[k1, k2, p1, p2(, k3)]``.
    pad_px : int
        See :func:`render_camera`.

    Returns
    -------
    LensWarpMap
        Read-only arrays, shared by every caller with the same camera and lens.

    Raises
    ------
    vsdrake.geometry.distortion.DistortionError
        If the lens folds the image.
    ValueError
        If ``K_px`` has skew or the size is not positive.
    """
    K = np.asarray(K_px, dtype=float)
    if K.shape != (3, 3) or abs(K[0, 1]) > 1e-12 or K[2, 2] != 1.0:
        raise ValueError("lens warp: expected pixel intrinsics without skew, K[2, 2] = 1")
    if int(width) < 2 or int(height) < 2:
        raise ValueError(f"lens warp: image size {width}x{height} px is too small")
    key = (
        tuple(K.ravel().tolist()),
        int(width),
        int(height),
        tuple(as_coefficients(coeffs).tolist()),
        int(pad_px),
    )
    return _cached_map(key)


def warp_image(render: ArrayLike, warp: LensWarpMap) -> np.ndarray:
    """The raw (distorted) image from a render of the map's render camera.

    Parameters
    ----------
    render : array_like, shape (height_render, width_render, 4), uint8
        An RGBA image of ``warp.K_render`` (``warp.render_size``).
    warp : LensWarpMap
        From :func:`lens_warp_map`.

    Returns
    -------
    numpy.ndarray, shape (height, width, 4), uint8
        Each raw pixel bilinearly sampled at its ray (rounded to the nearest level); a copy of
        ``render`` without a lens.

    Raises
    ------
    ValueError
        If ``render`` is not an RGBA uint8 image of the render size.
    """
    img = np.asarray(render)
    w_r, h_r = warp.render_size
    if img.shape != (h_r, w_r, 4) or img.dtype != np.uint8:
        raise ValueError(
            f"lens warp: expected an RGBA uint8 render of {w_r}x{h_r} px, got shape "
            f"{img.shape} of {img.dtype}"
        )
    w, h = warp.raw_size
    if warp.identity:
        return img.copy()
    flat = np.ascontiguousarray(img).view(np.uint32).reshape(-1)  # one gather per tap
    # two channels per 32-bit word in 16-bit lanes: 255 * WEIGHT_ONE + 1/2 fits a lane
    lanes = np.uint32(0x00FF00FF)
    even = np.full(w * h, 0x00800080, dtype=np.uint32)  # + 1/2: round to the nearest level
    odd = even.copy()
    for k, offset in enumerate((0, 1, w_r, w_r + 1)):
        tap = flat[warp.index + offset] if offset else flat[warp.index]
        weight = warp.weights[k]
        even += (tap & lanes) * weight
        tap >>= 8
        tap &= lanes
        tap *= weight
        odd += tap
    even >>= 8
    even &= lanes
    odd &= np.uint32(0xFF00FF00)
    even |= odd
    return even.view(np.uint8).reshape(h, w, 4)
