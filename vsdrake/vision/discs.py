"""Coloured-disc feature detection in a rendered image (numpy + scipy.ndimage, no pydrake).

The target is a white board with one disc per target point, each disc its own saturated
colour (:data:`DISC_COLOURS`). A pixel of the board is ``I * (alpha c + (1 - alpha) w)``:
the local shading ``I`` (one value for the whole plane near a disc), the disc's colour ``c``,
white ``w = (1, 1, 1)`` and the fraction ``alpha`` of the pixel the disc covers (the renderer
anti-aliases edges). Every palette colour has a channel at 1, so the brightest channel is
``I``; with ``q = rgb / I`` the "missing light" ``1 - q = alpha (w - c)`` is the disc's
direction ``e = w - c`` scaled by the coverage. So the colour tells which disc (the direction)
and how much of the pixel it covers (the length): the centroid ``sum(alpha x) / sum(alpha)``
uses the fractional coverage of the edge pixels.

A disc is reported *visible* only if exactly one blob of its colour is found, it does not touch
the image border, it has at least ``min_area_px`` pixels, it does not touch another colour,
and its shape is a filled ellipse (the image of a disc): a blob whose coverage differs from the
ellipse of the same second moments by more than ``max_shape_error`` is occluded or cut. A lost
disc is ``visible = False`` with a NaN centroid, never a silently wrong point.

Pixel coordinates: ``(u, v)`` with the origin at the image's top-left *corner*, u right,
v down, so the centre of pixel ``[row i, column j]`` is ``(j + 0.5, i + 0.5)`` (Drake's
``CameraInfo`` convention). :func:`pixel_camera` and :func:`pixels_to_image` convert between
the task's image coordinates (K's units) and pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "DISC_COLOURS",
    "DetectionParams",
    "detect_discs_and_radii",
    "disc_colours",
    "pixel_camera",
    "pixels_to_image",
    "image_to_pixels",
    "detect_discs",
    "fit_homography",
    "disc_centroid_bias",
    "correct_perspective_bias",
]

#: Disc colours (RGB in [0, 1]) in target point order: saturated, each with a channel at 1 and
#: pairwise directions ``w - c`` at least 60 degrees apart.
DISC_COLOURS = np.array(
    [
        [1.0, 0.0, 0.0],  # red
        [0.0, 1.0, 0.0],  # green
        [0.0, 0.0, 1.0],  # blue
        [1.0, 1.0, 0.0],  # yellow
        [1.0, 0.0, 1.0],  # magenta
        [0.0, 1.0, 1.0],  # cyan
    ]
)


def disc_colours(n: int) -> np.ndarray:
    """The first ``n`` colours of :data:`DISC_COLOURS`, shape (n, 3); raises if ``n`` > 6."""
    if not 1 <= n <= len(DISC_COLOURS):
        raise ValueError(
            f"the rendered target has one colour per point, at most {len(DISC_COLOURS)} "
            f"points; got {n}"
        )
    return DISC_COLOURS[:n].copy()


@dataclass(frozen=True)
class DetectionParams:
    """Thresholds of :func:`detect_discs`.

    Attributes
    ----------
    min_chroma : a pixel is a candidate when (max - min channel) / max channel exceeds this.
    min_cosine : a blob's colour direction must be within ``arccos`` of a palette direction.
    min_area_px : smallest blob (coverage sum, pixels) reported visible.
    max_shape_error, shape_error_per_px : a visible blob's ``sum |alpha - ellipse| / sum
        alpha`` (against the ellipse of its own moments, edges ramped over a pixel) must be
        below ``max_shape_error + shape_error_per_px / sqrt(area)``: the renderer's
        anti-aliasing leaves a residual of the order of the rim's share of the area. Rejects a
        disc a quarter hidden or more; a smaller bite passes (and biases the centroid).
    min_brightness : darkest brightest-channel value (0..255) considered lit.
    min_peak_coverage : a blob is a disc only if some pixel is at least this saturated with
        its colour (coverage alpha); fainter tinted blobs are ignored, not counted.
    """

    min_chroma: float = 0.04
    min_cosine: float = 0.97
    min_area_px: float = 12.0
    max_shape_error: float = 0.06
    shape_error_per_px: float = 0.8
    min_brightness: float = 16.0
    min_peak_coverage: float = 0.8


def pixel_camera(K, image_bounds, pixel_size):
    """Pixel intrinsics and resolution of a camera given in K's image units.

    Parameters
    ----------
    K : (3, 3) array
        Intrinsics in image units.
    image_bounds : (2, 2) array
        ``[[u_min, u_max], [v_min, v_max]]`` in the same units.
    pixel_size : float
        Size of one pixel in those units.

    Returns
    -------
    K_px : (3, 3) intrinsics in pixels, origin at the image's top-left corner.
    width, height : int, the resolution [px].

    Raises
    ------
    ValueError if the image size is not (within 1e-3 px) a whole number of pixels.
    """
    K = np.asarray(K, dtype=float)
    b = np.asarray(image_bounds, dtype=float)
    s = float(pixel_size)
    if not s > 0.0:
        raise ValueError(f"pixel_size must be > 0, got {pixel_size}")
    size = (b[:, 1] - b[:, 0]) / s
    whole = np.round(size)
    if np.any(np.abs(size - whole) > 1e-3) or np.any(whole < 1):
        raise ValueError(
            f"camera: image size {(b[:, 1] - b[:, 0]).tolist()} is not a whole number of "
            f"pixels of pixel_size {s} ({size.tolist()} px)"
        )
    T = np.array([[1.0 / s, 0.0, -b[0, 0] / s], [0.0, 1.0 / s, -b[1, 0] / s], [0.0, 0.0, 1.0]])
    return T @ K, int(whole[0]), int(whole[1])


def pixels_to_image(uv_px, image_bounds, pixel_size) -> np.ndarray:
    """Pixel coordinates (..., 2) -> K's image coordinates (..., 2)."""
    b = np.asarray(image_bounds, dtype=float)
    return b[:, 0] + float(pixel_size) * np.asarray(uv_px, dtype=float)


def image_to_pixels(uv, image_bounds, pixel_size) -> np.ndarray:
    """K's image coordinates (..., 2) -> pixel coordinates (..., 2)."""
    b = np.asarray(image_bounds, dtype=float)
    return (np.asarray(uv, dtype=float) - b[:, 0]) / float(pixel_size)


def _coverage(rgb: np.ndarray, e_hat: np.ndarray, e_norm: float, min_brightness: float):
    """Coverage alpha of one disc colour (direction ``e_hat``) in an RGB patch (h, w, 3)."""
    p = rgb.astype(np.float32)
    bright = p.max(axis=-1)
    lit = bright >= min_brightness
    d = 1.0 - p / np.maximum(bright, 1.0)[..., None]  # missing light, alpha * (w - c)
    along = d @ e_hat.astype(np.float32)
    off = np.linalg.norm(d - along[..., None] * e_hat, axis=-1)
    alpha = np.clip(along / e_norm, 0.0, 1.0)
    # only light missing in the disc's direction counts (mixed with another colour: no)
    alpha[~lit | (off > 0.25 * np.maximum(along, 0.05))] = 0.0
    return alpha


def _shape_error(alpha: np.ndarray, y0: int, x0: int, mean: np.ndarray, cov: np.ndarray):
    """``sum |alpha - ellipse| / sum alpha`` with the ellipse of the moments (mean, cov) in
    pixel coordinates, its edge anti-aliased over one pixel."""
    h, w = alpha.shape
    jj, ii = np.meshgrid(np.arange(w) + x0 + 0.5, np.arange(h) + y0 + 0.5)
    dx = np.stack([jj - mean[0], ii - mean[1]], axis=-1)
    try:
        A = np.linalg.inv(4.0 * cov)  # uniform ellipse: cov = (axes^2) / 4
    except np.linalg.LinAlgError:
        return np.inf
    r = np.sqrt(np.maximum(np.einsum("...i,ij,...j->...", dx, A, dx), 0.0))
    # signed distance to the boundary ~ (r - 1) * radius along that direction
    radius = 1.0 / np.sqrt(np.maximum(np.einsum("...i,ij,...j->...", dx, A, dx), 1e-12))
    radius = radius * np.linalg.norm(dx, axis=-1)
    ellipse = np.clip(0.5 - (r - 1.0) * radius, 0.0, 1.0)
    return float(np.abs(alpha - ellipse).sum() / max(alpha.sum(), 1e-9))


def _candidates(img: np.ndarray, params: DetectionParams) -> np.ndarray:
    """Coloured pixels of an RGB image: ``(max - min) / max(max, floor) > min_chroma``."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]  # channel-wise: ~10x faster than axis=-1
    hi = np.maximum(np.maximum(r, g), b)
    lo = np.minimum(np.minimum(r, g), b)
    floor = np.uint8(min(255, int(params.min_brightness)))
    return (hi - lo).astype(np.int32) * 1000 > np.maximum(hi, floor).astype(np.int32) * int(
        1000 * params.min_chroma)


def detect_discs(rgb: np.ndarray, colours: np.ndarray, params: DetectionParams | None = None):
    """Find each coloured disc in an RGB image and its sub-pixel centroid.

    (:func:`detect_discs_and_radii` also returns each disc's size in the image.)

    Parameters
    ----------
    rgb : (H, W, 3) or (H, W, 4) uint8 image (alpha channel ignored).
    colours : (N, 3) the discs' colours in [0, 1] (:func:`disc_colours`), in point order.
    params : thresholds (:class:`DetectionParams`).

    Returns
    -------
    centroids_px : (N, 2) coverage-weighted centroids in pixel coordinates (NaN if lost).
    visible : (N,) bool.
    reasons : list of N strings, ``""`` for a visible disc, else why it was rejected
        (``"not found"``, ``"several blobs"``, ``"touches the image border"``, ``"too small"``,
        ``"touches another disc"``, ``"not an ellipse (occluded or cut)"``).
    """
    return detect_discs_and_radii(rgb, colours, params)[:3]


def detect_discs_and_radii(rgb: np.ndarray, colours: np.ndarray,
                           params: DetectionParams | None = None):
    """:func:`detect_discs` plus ``radii_px`` (N,): each visible disc's largest semi-axis in
    the image [px] (``2 sqrt(lambda_max)`` of its coverage covariance; NaN if not visible).

    A disc is reported visible only whole, so a point closer to the image border than its
    disc's radius is lost to the detector: planning keeps the points this far inside."""
    params = params or DetectionParams()
    img = np.asarray(rgb)[..., :3]
    colours = np.asarray(colours, dtype=float)
    n = len(colours)
    E = 1.0 - colours
    E_norm = np.linalg.norm(E, axis=1)
    blobs, mixed = _find_blobs(img, E / E_norm[:, None], E_norm, params)
    centroids = np.full((n, 2), np.nan)
    visible = np.zeros(n, dtype=bool)
    radii = np.full(n, np.nan)
    reasons = []
    for c in range(n):
        reason, mean, radius = _judge_disc(blobs[c], mixed[c], params)
        if not reason:
            centroids[c], visible[c], radii[c] = mean, True, radius
        reasons.append(reason)
    return centroids, visible, reasons, radii


def _find_blobs(img, E_hat, E_norm, params: DetectionParams):
    """The blobs of each disc colour: ``blobs[c]`` a list of ``(alpha, y0, x0, touches)``
    (coverage in its box, the box's corner, whether it touches the image border), and
    ``mixed`` (N,) bool: a blob had this colour and another.

    1. coloured blobs on a 2x-subsampled image (4x fewer pixels; a disc too small to show
    there is below min_area_px anyway), 2. each blob at full resolution in its box."""
    from scipy import ndimage  # deferred: a 1-2 s import that only image detection needs

    H, W = img.shape[:2]
    labels, _ = ndimage.label(_candidates(img[::2, ::2], params))
    blobs: list[list[tuple]] = [[] for _ in range(len(E_hat))]
    mixed = np.zeros(len(E_hat), dtype=bool)
    for k, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        ys, xs, mask = _full_resolution_blob(img, labels, k, sl, params)
        if not mask.any():
            continue
        patch = img[ys, xs]
        found, one_colour = _blob_colours(patch[mask].astype(float), E_hat, params)
        if len(found) == 0:
            continue  # grey (board edge against the background): no disc
        if len(found) > 1 or not one_colour:  # several colours in one blob
            mixed[found] = True
            continue
        c = int(found[0])
        # coverage over the blob's box grown by one pixel (keeps the faint anti-aliased rim)
        grow = ndimage.binary_dilation(mask)
        alpha = _coverage(patch, E_hat[c], E_norm[c], params.min_brightness) * grow
        if alpha.max() < params.min_peak_coverage:
            continue  # a tinted surface (e.g. a grey-blue robot link), not a saturated disc
        rows, cols = np.flatnonzero(alpha.any(axis=1)), np.flatnonzero(alpha.any(axis=0))
        touches = (ys.start + rows[0] == 0 or xs.start + cols[0] == 0
                   or ys.start + rows[-1] == H - 1 or xs.start + cols[-1] == W - 1)
        blobs[c].append((alpha, ys.start, xs.start, touches))
    return blobs, mixed


def _full_resolution_blob(img, labels, k, sl, params: DetectionParams):
    """``(ys, xs, mask)``: the box (slices) of blob ``k`` of the subsampled ``labels`` in the
    full image, grown by 2 px, and the full-resolution candidate pixels connected to it."""
    from scipy import ndimage  # deferred (see _find_blobs)

    H, W = img.shape[:2]
    ys = slice(max(2 * sl[0].start - 2, 0), min(2 * sl[0].stop + 2, H))
    xs = slice(max(2 * sl[1].start - 2, 0), min(2 * sl[1].stop + 2, W))
    seed = np.repeat(np.repeat(labels[sl] == k, 2, axis=0), 2, axis=1)
    seed_box = np.zeros((ys.stop - ys.start, xs.stop - xs.start), dtype=bool)
    y0, x0 = 2 * sl[0].start - ys.start, 2 * sl[1].start - xs.start
    seed = seed[: seed_box.shape[0] - y0, : seed_box.shape[1] - x0]
    seed_box[y0 : y0 + seed.shape[0], x0 : x0 + seed.shape[1]] = seed
    box_labels, _ = ndimage.label(_candidates(img[ys, xs], params))
    keep = np.unique(box_labels[seed_box & (box_labels > 0)])
    return ys, xs, np.isin(box_labels, keep) & (box_labels > 0)


def _blob_colours(p, E_hat, params: DetectionParams):
    """The disc colours (indices) of a blob's pixels ``p`` (m, 3), from their strongest half,
    and whether every such pixel is close to one of them (``min_cosine``)."""
    d = 1.0 - p / np.maximum(p.max(axis=1), 1.0)[:, None]
    strength = np.linalg.norm(d, axis=1)
    core = strength > 0.5 * strength.max()
    cos = (d[core] / np.maximum(strength[core], 1e-9)[:, None]) @ E_hat.T  # (m, N)
    best = np.argmax(cos, axis=1)
    ok = cos[np.arange(len(best)), best] >= params.min_cosine
    return np.unique(best[ok]), bool(np.all(ok))


def _judge_disc(blobs, mixed: bool, params: DetectionParams):
    """``(reason, centroid (2,), radius)`` of one disc from its blobs: ``reason`` is ``""``
    for a visible disc (:func:`detect_discs`), else why not (centroid and radius None)."""
    if mixed:
        return "touches another disc", None, None
    if not blobs:
        return "not found", None, None
    if len(blobs) > 1:
        return "several blobs", None, None
    alpha, y0, x0, touches = blobs[0]
    area = alpha.sum()
    if touches:
        return "touches the image border", None, None
    if area < params.min_area_px:
        return "too small", None, None
    h, w = alpha.shape
    u = np.arange(w) + x0 + 0.5
    v = np.arange(h) + y0 + 0.5
    au, av = alpha.sum(axis=0), alpha.sum(axis=1)
    mean = np.array([au @ u, av @ v]) / area
    du, dv = u - mean[0], v - mean[1]
    cov = np.array(
        [
            [au @ du**2, du @ alpha.T @ dv],
            [du @ alpha.T @ dv, av @ dv**2],
        ]
    ) / area + np.eye(2) / 12.0  # each pixel's own extent (a unit box)
    limit = params.max_shape_error + params.shape_error_per_px / np.sqrt(area)
    if _shape_error(alpha, y0, x0, mean, cov) > limit:
        return "not an ellipse (occluded or cut)", None, None
    return "", mean, 2.0 * np.sqrt(np.linalg.eigvalsh(cov)[-1])


def fit_homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Plane-to-image homography ``dst ~ H [src; 1]`` from >= 4 point pairs (normalised DLT).

    src, dst : (M, 2). Returns (3, 3) with ``H[2, 2]`` scaled to 1 when possible.
    """
    src, dst = np.asarray(src, float), np.asarray(dst, float)

    def norm(p):
        c = p.mean(axis=0)
        s = np.sqrt(2.0) / max(np.mean(np.linalg.norm(p - c, axis=1)), 1e-12)
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])

    Ts, Td = norm(src), norm(dst)
    a = (Ts @ np.c_[src, np.ones(len(src))].T).T
    b = (Td @ np.c_[dst, np.ones(len(dst))].T).T
    rows = []
    for (x, y, w), (u, v, t) in zip(a, b, strict=True):
        rows.append([0, 0, 0, -t * x, -t * y, -t * w, v * x, v * y, v * w])
        rows.append([t * x, t * y, t * w, 0, 0, 0, -u * x, -u * y, -u * w])
    Hn = np.linalg.svd(np.asarray(rows))[2][-1].reshape(3, 3)
    Hm = np.linalg.solve(Td, Hn @ Ts)
    return Hm / Hm[2, 2] if abs(Hm[2, 2]) > 1e-12 else Hm


def _apply(H, p):
    q = np.c_[p, np.ones(len(p))] @ H.T
    return q[:, :2] / q[:, 2:3]


def disc_centroid_bias(H: np.ndarray, centres: np.ndarray, radius: float, samples: int = 72):
    """Image centroid of each disc minus the image of its centre, under the homography H.

    The image of a disc is an ellipse whose centroid is not the image of the disc's centre
    (perspective bias, growing with the tilt and with (radius / depth)^2). The disc boundary
    is mapped through H and the centroid of the polygon taken.

    Parameters
    ----------
    H : (3, 3) array
        Board-plane to image homography.
    centres : (M, 2) array
        Disc centres on the board plane.
    radius : float
        Disc radius (board units).
    samples : int
        Points on each disc's boundary.

    Returns
    -------
    (M, 2) bias in image units.
    """
    th = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    ring = radius * np.c_[np.cos(th), np.sin(th)]
    out = np.empty((len(centres), 2))
    for k, c in enumerate(np.asarray(centres, float)):
        poly = _apply(H, c + ring)
        x, y = poly[:, 0], poly[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        area = cross.sum() / 2.0
        cen = np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)
        out[k] = cen - _apply(H, c[None])[0]
    return out


def correct_perspective_bias(
    centroids: np.ndarray, visible: np.ndarray, centres: np.ndarray, radius: float,
    iterations: int = 2,
) -> np.ndarray:
    """Remove the perspective bias of disc centroids (needs >= 4 visible discs).

    The board-to-image homography is fitted to the (corrected) centroids, the bias of every
    visible disc computed with :func:`disc_centroid_bias` and subtracted; repeated
    ``iterations`` times (the first pass already leaves a second-order residual).

    Parameters
    ----------
    centroids : (N, 2) array
        Image centroids.
    visible : (N,) bool array
        The discs found whole.
    centres : (N, 2) array
        Disc centres on the board plane (the target's model).
    radius : float
        Disc radius (board units).
    iterations : int
        Passes of the correction.

    Returns
    -------
    (N, 2) corrected centroids (unchanged where not visible, or all if < 4 visible).
    """
    out = np.array(centroids, dtype=float)
    vis = np.asarray(visible, dtype=bool)
    if vis.sum() < 4:
        return out
    raw = out[vis].copy()
    cur = raw.copy()
    for _ in range(iterations):
        H = fit_homography(centres[vis], cur)
        cur = raw - disc_centroid_bias(H, centres[vis], radius)
    out[vis] = cur
    return out
