"""Synthetic photos of a printed tag, made independently of the Drake renderer (numpy + scipy).

A photo is formed the way a camera forms it, in this order:

1. **Geometry.** The tag lies in the plane ``z = 0`` of its object frame O (x to the right and
   y down as printed, z into the tag; origin at the tag's centre). Every pixel's footprint is
   traced back through the lens: the pixel *corners* are undistorted exactly
   (:func:`vsdrake.geometry.distortion.undistort`) and intersected with the plane.
2. **Area antialiasing.** A pixel whose four corners fall in one cell of the tag's bitmap (or
   all on the white board, or all on the background) takes that cell's reflectance. Every
   other pixel is integrated by ``supersample x supersample`` jittered samples (stratified, one
   random point per stratum, so the area estimate has no bias, unlike a regular grid on an
   axis-aligned edge); inside one pixel the undistorted coordinates are interpolated
   bilinearly between its corners (the lens map is smooth: the error is ~1e-4 px).
3. **Light and sensor.** Reflectance to 8-bit levels (black ink, white paper, a grey
   background beyond the board), a smooth illumination gradient, a Gaussian point spread
   (``blur_px``), additive Gaussian noise (``noise_dn`` levels), rounding to ``uint8``.

The ground truth is exact: the black square's corners projected by the same camera model. Pixel
convention: OpenCV's, the centre of the top-left pixel is ``(0, 0)`` and pixel ``(row i,
column j)`` covers ``[j - 0.5, j + 0.5] x [i - 0.5, i + 0.5]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from vsdrake.geometry import distortion
from vsdrake.geometry.se3 import invert_pose, pose, rotation_from_axis_angle, rotation_z

__all__ = [
    "PhotoSettings",
    "TagPhoto",
    "tag_corners_O",
    "render_tag_photo",
    "project_points",
    "random_tag_pose",
    "random_photo_settings",
]


@dataclass(frozen=True)
class PhotoSettings:
    """How a synthetic photo is exposed (8-bit levels are ``DN``, 0..255).

    Attributes
    ----------
    supersample : int
        Samples per side of a pixel on an edge (``supersample**2`` jittered samples).
    blur_px : float
        Standard deviation of the Gaussian point spread [px] (0: none).
    noise_dn : float
        Standard deviation of the additive sensor noise [DN].
    black_dn, white_dn : float
        Levels of the ink and of the paper under the mean illumination [DN].
    background_dn : float
        Level of what lies beyond the board [DN].
    board_scale : float
        Edge of the white board over the edge of the black square.
    shading : float
        Relative change of the illumination across the image (a linear gradient in a random
        direction; 0: uniform).
    """

    supersample: int = 16
    blur_px: float = 0.6
    noise_dn: float = 2.0
    black_dn: float = 25.0
    white_dn: float = 225.0
    background_dn: float = 90.0
    board_scale: float = 2.5
    shading: float = 0.1


@dataclass(frozen=True)
class TagPhoto:
    """A synthetic photo and its exact ground truth.

    Attributes
    ----------
    image : numpy.ndarray, shape (H, W), uint8
        The photo.
    corners_px : numpy.ndarray, shape (4, 2)
        The black square's corners top-left, top-right, bottom-right, bottom-left as printed,
        in OpenCV's pixel convention [px].
    X_OC : numpy.ndarray, shape (4, 4)
        The camera's pose in the tag's frame.
    """

    image: np.ndarray
    corners_px: np.ndarray
    X_OC: np.ndarray


def tag_corners_O(size_m: float) -> np.ndarray:
    """The black square's corners in the tag frame O.

    Parameters
    ----------
    size_m : float
        Edge of the black square [m].

    Returns
    -------
    numpy.ndarray, shape (4, 3)
        Top-left, top-right, bottom-right, bottom-left as printed (x right, y down, z = 0) [m].
    """
    h = 0.5 * float(size_m)
    return np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])


def project_points(
    p_O: ArrayLike, X_OC: ArrayLike, K: ArrayLike, coeffs: ArrayLike | None = None
) -> np.ndarray:
    """Pixels of points of the tag frame seen from ``X_OC`` (with the lens distortion).

    Parameters
    ----------
    p_O : array_like, shape (..., 3)
        Points in the tag frame [m].
    X_OC : array_like, shape (4, 4)
        Camera pose in the tag frame.
    K : array_like, shape (3, 3)
        Intrinsics [px].
    coeffs : array_like, shape (5,), optional
        plumb_bob coefficients.

    Returns
    -------
    numpy.ndarray, shape (..., 2)
        Pixel coordinates (OpenCV's convention); NaN for points not in front of the camera.
    """
    X_CO = invert_pose(np.asarray(X_OC, dtype=float))
    p_C = np.asarray(p_O, dtype=float) @ X_CO[:3, :3].T + X_CO[:3, 3]
    z = np.where(p_C[..., 2] > 0.0, p_C[..., 2], np.nan)
    return distortion.normalized_to_pixels(p_C[..., :2] / z[..., None], K, coeffs)


def _plane_points(m: np.ndarray, X_OC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Intersections of rays ``[m, 1]`` (camera frame) with the plane ``z_O = 0``: (x, y) in O
    and whether the ray hits it in front of the camera."""
    R, p = X_OC[:3, :3], X_OC[:3, 3]
    d = m[..., 0, None] * R[:, 0] + m[..., 1, None] * R[:, 1] + R[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -p[2] / d[..., 2]
    hit = np.isfinite(s) & (s > 0.0)
    xy = p[:2] + s[..., None] * d[..., :2]
    return np.where(hit[..., None], xy, np.inf), hit


class _Scene:
    """The tag's bitmap on a white board on a background: reflectance and region labels."""

    def __init__(self, bitmap: np.ndarray, size_m: float, black_cells: int, board_scale: float):
        self.bitmap = np.asarray(bitmap, dtype=float)
        n = self.bitmap.shape[0]
        if self.bitmap.shape != (n, n) or black_cells > n:
            raise ValueError(f"bitmap: expected a square of at least {black_cells} cells, got "
                             f"shape {self.bitmap.shape}")
        self.n = n
        self.cell = float(size_m) / black_cells
        self.half_tag = 0.5 * n * self.cell
        self.half_board = max(0.5 * board_scale * size_m, self.half_tag)
        self.reflectance = np.concatenate([self.bitmap.ravel(), [1.0]])  # cells, board

    def labels(self, xy: np.ndarray) -> np.ndarray:
        """Region of each plane point: bitmap cell ``0..n^2-1``, board ``n^2``, bg ``n^2+1``."""
        n = self.n
        with np.errstate(invalid="ignore"):
            col = np.floor((xy[..., 0] + self.half_tag) / self.cell)
            row = np.floor((xy[..., 1] + self.half_tag) / self.cell)
        in_tag = (col >= 0) & (col < n) & (row >= 0) & (row < n)
        on_board = np.all(np.abs(xy) < self.half_board, axis=-1)
        cell = np.where(in_tag, row * n + col, 0).astype(np.int64)
        return np.where(in_tag, cell, np.where(on_board, n * n, n * n + 1))


def render_tag_photo(
    bitmap: ArrayLike,
    size_m: float,
    X_OC: ArrayLike,
    K: ArrayLike,
    image_size: tuple[int, int],
    coeffs: ArrayLike | None = None,
    settings: PhotoSettings = PhotoSettings(),
    rng: np.random.Generator | None = None,
    black_cells: int | None = None,
) -> TagPhoto:
    """Render a photo of a printed tag (see the module docstring for the image formation).

    Parameters
    ----------
    bitmap : array_like, shape (n, n)
        Reflectance of the printed tag's cells in [0, 1] (0 ink, 1 paper), row 0 at the top as
        printed; the black square is the central ``black_cells`` cells.
    size_m : float
        Edge of the black square [m].
    X_OC : array_like, shape (4, 4)
        Camera pose in the tag's frame.
    K : array_like, shape (3, 3)
        Intrinsics [px] (OpenCV's pixel convention).
    image_size : tuple of int
        ``(width, height)`` [px].
    coeffs : array_like, shape (4,) or (5,), optional
        plumb_bob distortion ``[k1, k2, p1, p2(, k3)]``.
    settings : PhotoSettings
        Exposure, blur, noise.
    rng : numpy.random.Generator, optional
        Source of the jitter, shading direction and noise (default: seed 0).
    black_cells : int, optional
        Cells of the black square per side (default ``n - 2``: a one-cell white border).

    Returns
    -------
    TagPhoto
        The 8-bit image and the exact corners.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    X_OC = np.asarray(X_OC, dtype=float)
    bitmap = np.asarray(bitmap, dtype=float)
    scene = _Scene(bitmap, size_m, bitmap.shape[0] - 2 if black_cells is None else black_cells,
                   settings.board_scale)
    w, h = int(image_size[0]), int(image_size[1])
    uu, vv = np.meshgrid(np.arange(w + 1) - 0.5, np.arange(h + 1) - 0.5)
    m = distortion.pixels_to_normalized(np.stack([uu, vv], axis=-1), K, coeffs)  # (h+1, w+1, 2)
    refl, bg_frac = _antialiased_reflectance(scene, m, X_OC, settings.supersample, rng)
    image = _expose(refl, bg_frac, settings, rng)
    corners = project_points(tag_corners_O(size_m), X_OC, K, coeffs)
    return TagPhoto(image=image, corners_px=corners, X_OC=X_OC)


def _antialiased_reflectance(scene: _Scene, m: np.ndarray, X_OC: np.ndarray, ss: int,
                             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel: the mean of the reflectance over its area (background counted as 0) and the
    fraction of its area that is background, from the undistorted corner lattice ``m``."""
    lab = scene.labels(_plane_points(m, X_OC)[0])
    c00, c01, c10, c11 = lab[:-1, :-1], lab[:-1, 1:], lab[1:, :-1], lab[1:, 1:]
    uniform = (c00 == c01) & (c00 == c10) & (c00 == c11)
    bg = scene.n * scene.n + 1
    refl = np.where(c00 == bg, 0.0, scene.reflectance[np.minimum(c00, bg - 1)])
    bg_frac = (c00 == bg).astype(float)
    rows, cols = np.nonzero(~uniform)
    step = max(1, 2**16 // (ss * ss))
    for start in range(0, len(rows), step):  # edge pixels in chunks (bounded memory)
        r, c = rows[start:start + step], cols[start:start + step]
        a = ((np.arange(ss)[None, :, None] + rng.random((len(r), ss, ss))) / ss)[..., None]
        b = ((np.arange(ss)[None, None, :] + rng.random((len(r), ss, ss))) / ss)[..., None]
        corner = [m[r + i, c + j][:, None, None] for i in (0, 1) for j in (0, 1)]
        mm = ((1 - a) * (1 - b) * corner[0] + a * (1 - b) * corner[1]
              + (1 - a) * b * corner[2] + a * b * corner[3])
        sub = scene.labels(_plane_points(mm, X_OC)[0])
        is_bg = sub == bg
        vals = np.where(is_bg, 0.0, scene.reflectance[np.minimum(sub, bg - 1)])
        refl[r, c] = vals.mean(axis=(1, 2))
        bg_frac[r, c] = is_bg.mean(axis=(1, 2))
    return refl, bg_frac


def _expose(refl: np.ndarray, bg_frac: np.ndarray, s: PhotoSettings,
            rng: np.random.Generator) -> np.ndarray:
    """8-bit image: ink/paper levels, background, shading, blur, noise, rounding."""
    h, w = refl.shape
    dn = (bg_frac * s.background_dn + (1.0 - bg_frac) * s.black_dn
          + (s.white_dn - s.black_dn) * refl)
    if s.shading:
        ang = rng.uniform(0.0, 2.0 * np.pi)
        jj, ii = np.meshgrid((np.arange(w) - 0.5 * w) / w, (np.arange(h) - 0.5 * h) / h)
        dn = dn * (1.0 + s.shading * (np.cos(ang) * jj + np.sin(ang) * ii))
    if s.blur_px > 0.0:
        from scipy import ndimage  # deferred: a 1-2 s import that only blurred photos need

        dn = ndimage.gaussian_filter(dn, s.blur_px, mode="nearest")
    if s.noise_dn > 0.0:
        dn = dn + rng.normal(0.0, s.noise_dn, dn.shape)
    return np.clip(np.rint(dn), 0, 255).astype(np.uint8)


def _rotation_taking(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b`` (not opposite)."""
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    if s < 1e-15:
        return np.eye(3)
    return rotation_from_axis_angle(axis / s, np.arctan2(s, float(np.dot(a, b))))


def random_tag_pose(
    rng: np.random.Generator,
    K: ArrayLike,
    image_size: tuple[int, int],
    size_m: float,
    coeffs: ArrayLike | None = None,
    distance_m: tuple[float, float] = (0.35, 0.9),
    cone_deg: float = 45.0,
    roll_deg: float = 180.0,
    margin_px: float = 12.0,
    outline_scale: float = 1.25,
    max_tries: int = 1000,
) -> np.ndarray:
    """A random camera pose that sees the whole printed tag.

    The camera's centre is at ``distance_m`` from the tag's centre, in a cone of half-angle
    ``cone_deg`` about the tag's normal (uniform on the spherical cap); it is rolled uniformly
    by up to ``roll_deg`` about its optical axis, and turned so that the tag's centre lands on a
    uniformly random pixel. Poses whose printed tag (``outline_scale`` times the black square:
    1.25 is tag36h11's one-cell white border) comes closer than ``margin_px`` to the image
    border are drawn again.

    Parameters
    ----------
    rng : numpy.random.Generator
        Random source.
    K : array_like, shape (3, 3)
        Intrinsics [px].
    image_size : tuple of int
        ``(width, height)`` [px].
    size_m : float
        Edge of the black square [m].
    coeffs : array_like, shape (5,), optional
        plumb_bob distortion (the visibility check uses the distorted image).
    distance_m : tuple of float
        Range of the camera-to-tag distance [m].
    cone_deg : float
        Half-angle of the cone of viewing directions about the tag's normal [deg].
    roll_deg : float
        Roll range ``[-roll_deg, roll_deg]`` about the optical axis [deg].
    margin_px : float
        Least distance of the printed tag to the image border [px].
    outline_scale : float
        Edge of the printed tag over the edge of the black square.
    max_tries : int
        Draws before giving up.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        ``X_OC``, the camera pose in the tag frame.

    Raises
    ------
    ValueError
        If no pose in ``max_tries`` draws sees the whole tag.
    """
    w, h = image_size
    outline = _printed_outline(outline_scale * size_m)
    for _ in range(max_tries):
        p_OC, R_OC0 = _random_view_of_centre(rng, distance_m, cone_deg, roll_deg)
        target = np.array([rng.uniform(0.0, w - 1.0), rng.uniform(0.0, h - 1.0)])
        try:
            ray = np.append(distortion.pixels_to_normalized(target, K, coeffs), 1.0)
        except distortion.DistortionError:
            continue
        R_OC = R_OC0 @ _rotation_taking(ray / np.linalg.norm(ray), np.array([0.0, 0.0, 1.0]))
        X_OC = pose(R_OC, p_OC)
        if _inside_margin(project_points(outline, X_OC, K, coeffs), w, h, margin_px):
            return X_OC
    raise ValueError(f"no pose in {max_tries} draws sees the whole tag")


def _printed_outline(edge_m: float) -> np.ndarray:
    """(64, 3) points along the border of a printed square of edge ``edge_m`` [m] in the
    tag's frame O, 16 per side from each corner on."""
    t = np.linspace(0.0, 1.0, 16, endpoint=False)
    ring = tag_corners_O(edge_m)
    return np.concatenate([ring[i] + t[:, None] * (ring[(i + 1) % 4] - ring[i]) for i in range(4)])


def _random_view_of_centre(
    rng: np.random.Generator, distance_m: tuple[float, float], cone_deg: float, roll_deg: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(p_OC, R_OC)``: a camera centre [m] drawn on the spherical cap of half-angle
    ``cone_deg`` about the tag's normal at a distance ``~ U(distance_m)`` from its centre,
    and an orientation whose optical axis points at the centre, rolled ``~ U(+-roll_deg)``
    about it (four draws of ``rng``)."""
    d = rng.uniform(*distance_m)
    cos_t = rng.uniform(np.cos(np.deg2rad(cone_deg)), 1.0)
    phi = rng.uniform(0.0, 2.0 * np.pi)
    sin_t = np.sqrt(1.0 - cos_t**2)
    p_OC = d * np.array([sin_t * np.cos(phi), sin_t * np.sin(phi), -cos_t])
    z = -p_OC / d  # optical axis towards the tag's centre
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    R_OC = np.column_stack([x, np.cross(z, x), z]) @ rotation_z(
        np.deg2rad(rng.uniform(-roll_deg, roll_deg))
    )
    return p_OC, R_OC


def _inside_margin(uv: np.ndarray, w: int, h: int, margin_px: float) -> bool:
    """Whether every point ``uv`` (P, 2) [px] is finite and at least ``margin_px`` inside a
    ``w`` x ``h`` image."""
    return bool(
        np.all(np.isfinite(uv))
        and np.all(uv >= margin_px)
        and np.all(uv[:, 0] <= w - 1 - margin_px)
        and np.all(uv[:, 1] <= h - 1 - margin_px)
    )


def random_photo_settings(rng: np.random.Generator, base: PhotoSettings = PhotoSettings()
                          ) -> PhotoSettings:
    """Settings varied around ``base``: blur 0.3..1.0 px, noise 1..3 DN, contrast and
    background levels, shading up to 0.2.

    Parameters
    ----------
    rng : numpy.random.Generator
        Random source.
    base : PhotoSettings
        The settings kept (supersampling, board size).

    Returns
    -------
    PhotoSettings
        The varied settings.
    """
    black = rng.uniform(10.0, 60.0)
    return PhotoSettings(
        supersample=base.supersample,
        blur_px=rng.uniform(0.3, 1.0),
        noise_dn=rng.uniform(1.0, 3.0),
        black_dn=black,
        white_dn=rng.uniform(black + 120.0, 245.0),
        background_dn=rng.uniform(40.0, 160.0),
        board_scale=base.board_scale,
        shading=rng.uniform(0.0, 0.2),
    )
