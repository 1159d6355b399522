"""Plan from three photos of a printed tag: the corners' geometry (numpy only).

Teach by showing with a real camera: the camera takes the *initial* photo, the *desired*
photo (the view to reach) and the *auxiliary* photo, taken after moving the camera from the
initial pose by a known offset ``offset_C`` (metres, in the initial camera frame: x right,
y down, z forward along the optical axis). The tag's four corners in each photo (raw pixels,
OpenCV's convention, from :func:`vsdrake.vision.apriltag.observe_tag`) are undistorted with
the calibration and handed to :func:`~vsdrake.planning.from_images.plan_from_images` with K in
pixels: the plan, the homography decomposition and every image point of the plan are in
*undistorted* pixel coordinates of the pinhole camera K.

Before planning, each photo's corners are replaced by the nearest image of a square
(:func:`square_corners`, :mod:`vsdrake.vision.square_fit`): the black square is a square, so
2 of the 8 coordinates of its corners are pure detection noise; removing it more than halves
the plan's median rotation error on far tags. The fit's residual is reported (a warning above
:data:`SQUARE_RESIDUAL_PX`: a bent tag, a wrong calibration).

Two metric things the images alone cannot give come from the user:

* **the tag's size** ``size_m`` (the black square's edge): the decomposition's scaled
  reconstruction ``X_j / d_i`` of the corners has edges ``size_m / d_i``, so
  ``d_i = size_m / mean edge`` (the distance from the initial camera to the tag's plane, which
  times the plan: :attr:`PlanLimits.distance_guess_m <vsdrake.planning.plan.PlanLimits>`);
* **the auxiliary offset**: the decomposition's auxiliary camera centre is
  ``tau_a = offset_C / d_i``, a second, independent ``d_i = |offset_C| / |tau_a|``, and the
  direction of ``tau_a`` must be that of ``offset_C``. Both are checks of what the user said
  (a wrong size, an offset in the tool's frame instead of the camera's): a warning when they
  disagree beyond :data:`DISTANCE_MISMATCH` or :data:`DIRECTION_MISMATCH_DEG`.

The image bounds the planner keeps the corners inside are :func:`undistorted_image_bounds`:
the axis-aligned rectangle of undistorted pixels whose every point is
seen by the sensor (with barrel distortion the sensor's undistorted image is a cushion larger
than the photo; with pincushion distortion, smaller).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from vsdrake.geometry import distortion
from vsdrake.planning.from_images import plan_from_images
from vsdrake.planning.plan import ImagePlan, PlanLimits
from vsdrake.vision.decomposition import HomographyDecomposition, decompose_with_auxiliary
from vsdrake.vision.square_fit import fit_square

__all__ = [
    "BOUNDS_SAFETY_PX",
    "DISTANCE_MISMATCH",
    "DIRECTION_MISMATCH_DEG",
    "SQUARE_RESIDUAL_PX",
    "MIN_CORNER_NOISE_PX",
    "square_corners",
    "square_noise_px",
    "PhotoGeometry",
    "undistorted_image_bounds",
    "auxiliary_motion",
    "photo_geometry",
    "plan_from_photos",
]

#: What :func:`undistorted_image_bounds` keeps inside the extremum of each side [px].
BOUNDS_SAFETY_PX = 0.01
#: Relative difference of the two distances (tag size, auxiliary offset) above which a
#: warning says so.
DISTANCE_MISMATCH = 0.10
#: RMS distance [px] of a photo's corners to the nearest image of a square above which a
#: warning says so (a bent tag, a wrong calibration, a wrong corner).
SQUARE_RESIDUAL_PX = 0.5
#: Least corner noise std [px] the decomposition's tests assume for fitted corners (the
#: detector's median corner error on synthetic photos; 6 degrees of freedom can show less by
#: chance).
MIN_CORNER_NOISE_PX = 0.05
#: Angle [deg] between the auxiliary camera's measured motion and ``offset_C`` above which a
#: warning says so.
DIRECTION_MISMATCH_DEG = 10.0


def undistorted_image_bounds(
    K: np.ndarray, coeffs: np.ndarray | None, image_size: tuple[int, int], samples: int = 256
) -> np.ndarray:
    """The axis-aligned rectangle of undistorted pixels seen by the whole photo: that of
    :func:`vsdrake.geometry.distortion.undistorted_image_bounds` for the photo's own bounds
    (``[-0.5, W - 0.5] x [-0.5, H - 0.5]``, OpenCV's convention), less
    :data:`BOUNDS_SAFETY_PX`.

    Parameters
    ----------
    K : numpy.ndarray, shape (3, 3)
        Intrinsics [px].
    coeffs : numpy.ndarray, shape (5,), or None
        plumb_bob ``[k1, k2, p1, p2, k3]`` (None or zeros: the photo's own bounds).
    image_size : tuple of int
        ``(W, H)`` [px].
    samples : int
        Points per side (each side's extremum is then refined).

    Returns
    -------
    numpy.ndarray, shape (2, 2)
        ``[[u_min, u_max], [v_min, v_max]]`` in undistorted pixels.

    Raises
    ------
    vsdrake.geometry.distortion.DistortionError
        If the lens model cannot be inverted at the photo's border.
    """
    w, h = image_size
    b = np.array([[-0.5, w - 0.5], [-0.5, h - 0.5]])
    if coeffs is None or distortion.is_zero(coeffs):
        return b
    inner = distortion.undistorted_image_bounds(b, K, coeffs, samples)
    return inner + BOUNDS_SAFETY_PX * np.array([[1.0, -1.0], [1.0, -1.0]])


def auxiliary_motion(dec: HomographyDecomposition) -> tuple[np.ndarray, np.ndarray]:
    """The auxiliary camera's rotation and scaled centre from the refined ``H_aux``.

    ``H_aux = R_a + T_a n^T`` with the unit normal ``n``: for every ``e`` orthogonal to ``n``,
    ``H_aux e = R_a e``, which gives ``R_a`` from two such vectors, then
    ``T_a = (H_aux - R_a) n`` and ``tau_a = -R_a^T T_a``.

    Parameters
    ----------
    dec : HomographyDecomposition
        The decomposition (its solution's normal must be known).

    Returns
    -------
    R_a : numpy.ndarray, shape (3, 3)
        ``R_ai``: initial-frame coordinates into the auxiliary frame.
    tau_a : numpy.ndarray, shape (3,)
        The auxiliary camera centre in the initial frame over ``d_i``.
    """
    n = np.asarray(dec.solution.n, dtype=float)
    if not np.any(n):
        raise ValueError("the plane normal is unknown: no auxiliary motion")
    e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)  # (e1, e2, n) right-handed
    H = np.asarray(dec.H_aux, dtype=float)
    a, b = H @ e1, H @ e2
    R_a = np.column_stack([a, b, np.cross(a, b)]) @ np.vstack([e1, e2, n])
    u, _, vt = np.linalg.svd(R_a)  # nearest rotation (exact up to round-off)
    R_a = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    T_a = (H - R_a) @ n
    return R_a, -R_a.T @ T_a


@dataclass(frozen=True)
class PhotoGeometry:
    """What the photos and the user's two lengths say about the scene.

    Attributes
    ----------
    distance_m : float
        ``d_i`` from the tag's size: the initial camera's distance to the tag's plane [m].
    distance_from_offset_m : float
        ``d_i`` from the auxiliary offset [m].
    auxiliary_direction_error_deg : float
        Angle between the auxiliary camera's measured motion and ``offset_C`` [deg].
    auxiliary_rotation_deg : float
        Rotation of the auxiliary camera from the initial one [deg] (0 for a pure
        translation, what the decomposition assumes first).
    tag_edges_m : numpy.ndarray, shape (4,)
        The tag's edges reconstructed at ``distance_m`` [m] (TL-TR, TR-BR, BR-BL, BL-TL).
    square_residual_px : tuple of float
        Per photo (initial, desired, auxiliary), the RMS distance of the detected corners to
        the nearest image of a square [px] (empty: not fitted).
    warnings : tuple of str
        Disagreements between the photos and the user's lengths.
    """

    distance_m: float
    distance_from_offset_m: float
    auxiliary_direction_error_deg: float
    auxiliary_rotation_deg: float
    tag_edges_m: np.ndarray
    square_residual_px: tuple[float, ...] = ()
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        return {
            "distance_m": self.distance_m,
            "distance_from_offset_m": self.distance_from_offset_m,
            "auxiliary_direction_error_deg": self.auxiliary_direction_error_deg,
            "auxiliary_rotation_deg": self.auxiliary_rotation_deg,
            "tag_edges_m": self.tag_edges_m.tolist(),
            "square_residual_px": list(self.square_residual_px),
        }


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def photo_geometry(
    dec: HomographyDecomposition,
    size_m: float,
    offset_C: np.ndarray,
    dec_offset: HomographyDecomposition | None = None,
) -> PhotoGeometry:
    """The distances and checks of the module docstring from a decomposition of the 4 corners.

    Parameters
    ----------
    dec : HomographyDecomposition
        The decomposition of the corners (TL, TR, BR, BL) of the three photos.
    size_m : float
        The tag's black-square edge [m].
    offset_C : numpy.ndarray, shape (3,)
        The auxiliary camera's offset from the initial one, in the initial camera frame [m].
    dec_offset : HomographyDecomposition or None
        The decomposition the auxiliary motion is read from (default ``dec``): that of the
        detected corners, whose errors two nearly equal views share, rather than of the
        corners fitted as squares view by view.

    Returns
    -------
    PhotoGeometry
    """
    X = dec.scaled_points()  # (4, 3) X_j / d_i
    edges = np.linalg.norm(np.roll(X, -1, axis=0) - X, axis=1)
    d_tag = float(size_m / edges.mean())
    R_a, tau_a = auxiliary_motion(dec if dec_offset is None else dec_offset)
    offset_C = np.asarray(offset_C, dtype=float)
    d_off = float(np.linalg.norm(offset_C) / np.linalg.norm(tau_a))
    direction = _angle_deg(tau_a, offset_C)
    rot = float(np.degrees(np.arccos(np.clip((np.trace(R_a) - 1.0) / 2.0, -1.0, 1.0))))
    notes = []
    if abs(d_off - d_tag) > DISTANCE_MISMATCH * d_tag:
        notes.append(
            f"the tag's size gives a distance of {d_tag:.3f} m to the tag's plane, the "
            f"auxiliary offset {d_off:.3f} m: check --tag's size (the black square's "
            "edge) and --auxiliary-offset's length"
        )
    if direction > DIRECTION_MISMATCH_DEG:
        notes.append(
            f"the auxiliary camera moved {direction:.1f} deg away from the direction of "
            "--auxiliary-offset: is the offset in the initial camera frame (x right, "
            "y down, z along the optical axis)?"
        )
    return PhotoGeometry(d_tag, d_off, direction, rot, edges * d_tag, warnings=tuple(notes))


def square_corners(p_px: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each photo's undistorted corners replaced by the nearest image of a square
    (:func:`vsdrake.vision.square_fit.fit_square`).

    Parameters
    ----------
    p_px : numpy.ndarray, shape (V, 4, 2)
        Undistorted corners TL, TR, BR, BL of V photos [px].
    K : numpy.ndarray, shape (3, 3)
        Intrinsics [px].

    Returns
    -------
    corners : numpy.ndarray, shape (V, 4, 2)
        The fitted squares' images [undistorted px].
    residual_px : numpy.ndarray, shape (V,)
        RMS distance of each photo's corners to its fitted square's image [px].
    """
    m = distortion.pixels_to_normalized(p_px, K, None)
    fits = [fit_square(mv) for mv in m]
    corners = distortion.normalized_to_pixels(np.array([f.corners for f in fits]), K, None)
    return corners, np.sqrt(np.mean(np.sum((corners - p_px) ** 2, axis=-1), axis=-1))


def square_noise_px(residual_px: np.ndarray) -> float:
    """The corner noise std the square fits' residuals show [px], at least
    :data:`MIN_CORNER_NOISE_PX`.

    Corners fitted as squares are exactly consistent between the photos, so the three-view
    fit of the decomposition cannot see the noise; the fits can: each photo's 8 coordinates
    minus the square's 6 pose parameters leave 2 degrees of freedom, ``sigma^2 = sum_v 4 r_v^2
    / (2 V)`` with ``r_v`` the RMS corner residual of photo ``v``.

    Parameters
    ----------
    residual_px : numpy.ndarray, shape (V,)
        Per photo, the RMS distance of the corners to the fitted square's image [px].

    Returns
    -------
    float
        The noise std per coordinate [px].
    """
    r = np.asarray(residual_px, dtype=float)
    sigma = float(np.sqrt(4.0 * np.sum(r**2) / (2.0 * r.size)))
    return max(sigma, MIN_CORNER_NOISE_PX)


def _checked_photo_inputs(corners_px, offset_C, size_m: float):
    """``(corners_px, offset_C)`` as finite arrays of their shapes, or ValueError."""
    corners_px = np.asarray(corners_px, dtype=float)
    if corners_px.shape != (3, 4, 2) or not np.all(np.isfinite(corners_px)):
        raise ValueError(f"corners_px: expected finite (3, 4, 2), got {corners_px.shape}")
    offset_C = np.asarray(offset_C, dtype=float)
    if offset_C.shape != (3,) or not np.all(np.isfinite(offset_C)) or not np.any(offset_C):
        raise ValueError(f"offset_C: expected a non-zero finite 3-vector, got {offset_C}")
    if not size_m > 0.0:
        raise ValueError(f"size_m: must be > 0, got {size_m}")
    return corners_px, offset_C


def _with_flatness_warning(geometry: PhotoGeometry) -> PhotoGeometry:
    """``geometry`` with a warning when a photo's corners are far from any square's image."""
    bent = [f"{role} {r:.2f} px" for role, r in zip(("initial", "desired", "auxiliary"),
                                                     geometry.square_residual_px, strict=False)
            if r > SQUARE_RESIDUAL_PX]  # fmt: skip
    if not bent:
        return geometry
    note = (
        f"the tag's corners are far from the image of a flat square ({', '.join(bent)} "
        "RMS): is the tag flat and square, the calibration right?"
    )
    return replace(geometry, warnings=geometry.warnings + (note,))


@dataclass(frozen=True)
class _PlanningCorners:
    """The corners a plan from photos starts from, and what their decompositions say.

    Attributes
    ----------
    p_px : numpy.ndarray, shape (3, 4, 2)
        The undistorted corners of the initial, desired and auxiliary photos, replaced by the
        fitted squares' images with the square fit [undistorted px].
    decomposition : HomographyDecomposition
        The decomposition of ``p_px``.
    detected : HomographyDecomposition
        The decomposition of the undistorted detected corners (before the square fit).
    residual_px : tuple of float
        Per photo, the square fit's RMS corner residual [px] (empty without the fit).
    noise_px : float or None
        The corner noise std of the decompositions' tests [px] (None: estimated by them).
    """

    p_px: np.ndarray
    decomposition: HomographyDecomposition
    detected: HomographyDecomposition
    residual_px: tuple[float, ...]
    noise_px: float | None


def _planning_corners(
    K, coeffs, corners_px, noise_px: float | None, square: bool
) -> _PlanningCorners:
    """The raw corners undistorted, fitted as squares if ``square``, and decomposed."""
    p = distortion.undistort_pixels(corners_px, K, coeffs)
    dec_detected = decompose_with_auxiliary(K, *p, noise_std=noise_px, pixel_size=1.0)
    dec, residual, noise = dec_detected, (), noise_px
    if square:
        p, res = square_corners(p, K)
        residual = tuple(float(r) for r in res)
        if noise is None:  # fitted corners are exactly consistent: the noise is the fits'
            noise = square_noise_px(res)
        dec = decompose_with_auxiliary(K, *p, noise_std=noise, pixel_size=1.0)
    return _PlanningCorners(p, dec, dec_detected, residual, noise)


def plan_from_photos(
    K: np.ndarray,
    coeffs: np.ndarray | None,
    image_size: tuple[int, int],
    corners_px: np.ndarray,
    size_m: float,
    offset_C: np.ndarray,
    *,
    limits: PlanLimits | None = None,
    policy: str = "margin",
    optimizer=None,
    safety_margin: float | None = None,
    noise_px: float | None = None,
    square: bool = True,
) -> tuple[ImagePlan, HomographyDecomposition, PhotoGeometry]:
    """Plan from the tag's raw corners in the initial, desired and auxiliary photos.

    Parameters
    ----------
    K : numpy.ndarray, shape (3, 3)
        Intrinsics [px].
    coeffs : numpy.ndarray, shape (5,), or None
        plumb_bob distortion of the photos.
    image_size : tuple of int
        ``(W, H)`` of the photos [px].
    corners_px : numpy.ndarray, shape (3, 4, 2)
        Raw corners TL, TR, BR, BL in the initial, desired, auxiliary photos [px, OpenCV's
        convention].
    size_m : float
        The tag's black-square edge [m].
    offset_C : numpy.ndarray, shape (3,)
        The auxiliary offset in the initial camera frame [m] (not zero).
    limits : PlanLimits or None
        Velocity bounds and timing; its ``distance_guess_m`` is replaced by the distance the
        tag's size gives.
    policy, optimizer, safety_margin
        As :func:`~vsdrake.planning.from_images.plan_from_images`.
    noise_px : float or None
        Corner noise std [px] of the decomposition's tests (None: estimated, from the square
        fits' residuals, :func:`square_noise_px`, or without them from the three-view fit).
    square : bool
        Replace each photo's corners by the nearest image of a square (:func:`square_corners`:
        the part of the detection noise no square could make is removed; default) before
        planning.

    Returns
    -------
    plan : ImagePlan
        In undistorted pixels of K (its warnings include the geometry's).
    decomposition : HomographyDecomposition
    geometry : PhotoGeometry

    Raises
    ------
    ValueError
        Bad corners or offset, a lens model not invertible at the corners, or no plan.
    """
    corners_px, offset_C = _checked_photo_inputs(corners_px, offset_C, size_m)
    corners = _planning_corners(K, coeffs, corners_px, noise_px, square)
    bounds = undistorted_image_bounds(K, coeffs, image_size)
    geometry = _with_flatness_warning(
        replace(photo_geometry(corners.decomposition, size_m, offset_C, corners.detected),
                square_residual_px=corners.residual_px))  # fmt: skip
    limits = replace(limits or PlanLimits(), distance_guess_m=geometry.distance_m)
    p = corners.p_px
    plan, dec = plan_from_images(K, p[0], p[1], p[2], image_bounds=bounds, limits=limits,
                                 policy=policy, optimizer=optimizer, safety_margin=safety_margin,
                                 noise_std=corners.noise_px, pixel_size=1.0)  # fmt: skip
    if geometry.warnings:
        plan = replace(plan, warnings=plan.warnings + geometry.warnings)
    return plan, dec, geometry
