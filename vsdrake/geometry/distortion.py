"""Lens distortion: OpenCV's ``plumb_bob`` model (numpy only).

The model maps an *undistorted* normalised point ``x = [X/Z, Y/Z]`` (a pinhole ray) to the
*distorted* normalised point ``x_d`` that the lens images, with ``r^2 = x^2 + y^2``::

    radial = 1 + k1 r^2 + k2 r^4 + k3 r^6
    x_d = x radial + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y radial + p1 (r^2 + 2 y^2) + 2 p2 x y

and a pixel is ``K [x_d, y_d, 1]^T``. This is OpenCV's model with 4 or 5 coefficients
``[k1, k2, p1, p2(, k3)]`` (``cv2.projectPoints``, ROS ``camera_info`` ``plumb_bob``); the
coefficient vector is always stored as 5 numbers (``k3 = 0`` when 4 are given).

Points are batched: any leading axes ``(..., 2)``. :func:`undistort` inverts the model by a
damped Newton iteration with a convergence check; points it cannot invert (coefficients that
fold the image over itself, or a point beyond the fold) raise :class:`DistortionError` rather
than returning a wrong ray. :func:`check_invertible` checks coefficients over a whole image.

Pixel coordinates follow OpenCV's convention (the centre of the top-left pixel is ``(0, 0)``)
when ``K`` comes from an OpenCV or ROS calibration; the functions here only apply ``K``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "DistortionError",
    "as_coefficients",
    "is_zero",
    "distort",
    "distort_jacobian",
    "undistort",
    "monotonic_radius",
    "check_invertible",
    "distort_pixels",
    "undistort_pixels",
    "pixels_to_normalized",
    "normalized_to_pixels",
    "undistorted_image_bounds",
    "distort_stacked_pixels",
    "undistort_pixels_lenient",
]

#: Convergence tolerance of :func:`undistort` on the distorted residual (normalised units; at
#: f = 1000 px this is 1e-9 px).
UNDISTORT_TOL = 1e-12
#: Iteration cap of :func:`undistort`.
UNDISTORT_MAX_ITER = 60


class DistortionError(ValueError):
    """Distortion coefficients that are not usable (not finite, wrong length), or points the
    model cannot invert (the coefficients fold the image over itself there)."""


def as_coefficients(coeffs: ArrayLike | None, name: str = "distortion") -> np.ndarray:
    """The plumb_bob coefficients as a float array ``[k1, k2, p1, p2, k3]``.

    Parameters
    ----------
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2]`` or ``[k1, k2, p1, p2, k3]`` (dimensionless); ``None`` is no
        distortion. A trailing run of zeros beyond 5 (OpenCV's 8-coefficient vectors of a
        plumb_bob calibration) is accepted.
    name : str
        What the coefficients are, for the error message.

    Returns
    -------
    numpy.ndarray, shape (5,)
        The coefficients (float, finite).

    Raises
    ------
    DistortionError
        On a wrong length, non-zero coefficients beyond the 5th, or NaN/inf.
    """
    if coeffs is None:
        return np.zeros(5)
    try:
        c = np.asarray(coeffs, dtype=float).ravel()
    except (TypeError, ValueError):
        raise DistortionError(f"{name}: expected 4 or 5 numbers, got {coeffs!r}") from None
    if c.size > 5 and np.all(c[5:] == 0.0):
        c = c[:5]
    if c.size not in (4, 5):
        raise DistortionError(
            f"{name}: expected 4 or 5 coefficients [k1, k2, p1, p2(, k3)] of the plumb_bob "
            f"model, got {c.size}"
        )
    if not np.all(np.isfinite(c)):
        raise DistortionError(f"{name}: contains NaN or inf")
    return np.concatenate([c, np.zeros(5 - c.size)])


def is_zero(coeffs: ArrayLike | None) -> bool:
    """Whether ``coeffs`` (see :func:`as_coefficients`) describe no distortion at all."""
    return bool(np.all(as_coefficients(coeffs) == 0.0))


def _points(x: ArrayLike, name: str = "points") -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[-1] != 2:
        raise ValueError(f"{name}: expected shape (..., 2), got {x.shape}")
    return x


def distort(x_n: ArrayLike, coeffs: ArrayLike | None) -> np.ndarray:
    """Distort undistorted normalised points (the forward plumb_bob model).

    Parameters
    ----------
    x_n : array_like, shape (..., 2)
        Undistorted normalised image points ``[X/Z, Y/Z]`` (dimensionless).
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2(, k3)]``.

    Returns
    -------
    numpy.ndarray, shape (..., 2)
        The distorted normalised points ``x_d``.
    """
    x_n = _points(x_n)
    k1, k2, p1, p2, k3 = as_coefficients(coeffs)
    x, y = x_n[..., 0], x_n[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def distort_jacobian(x_n: ArrayLike, coeffs: ArrayLike | None) -> np.ndarray:
    """Jacobian of :func:`distort` with respect to the undistorted point.

    Parameters
    ----------
    x_n : array_like, shape (..., 2)
        Undistorted normalised points.
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2(, k3)]``.

    Returns
    -------
    numpy.ndarray, shape (..., 2, 2)
        ``J[..., i, j] = d x_d[i] / d x_n[j]``.
    """
    x_n = _points(x_n)
    k1, k2, p1, p2, k3 = as_coefficients(coeffs)
    x, y = x_n[..., 0], x_n[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    g = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d(r^2)
    J = np.empty(x_n.shape[:-1] + (2, 2))
    J[..., 0, 0] = radial + 2.0 * x * x * g + 2.0 * p1 * y + 6.0 * p2 * x
    J[..., 0, 1] = 2.0 * x * y * g + 2.0 * p1 * x + 2.0 * p2 * y
    J[..., 1, 0] = 2.0 * x * y * g + 2.0 * p1 * x + 2.0 * p2 * y
    J[..., 1, 1] = radial + 2.0 * y * y * g + 6.0 * p1 * y + 2.0 * p2 * x
    return J


def monotonic_radius(coeffs: ArrayLike | None) -> float:
    """The radius up to which the radial part ``r (1 + k1 r^2 + k2 r^4 + k3 r^6)`` increases.

    Beyond it the model folds: two rays image to the same point, so no undistortion is right.

    Parameters
    ----------
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2(, k3)]``.

    Returns
    -------
    float
        The smallest positive root of ``1 + 3 k1 r^2 + 5 k2 r^4 + 7 k3 r^6`` (normalised
        radius), or ``inf`` if there is none.
    """
    k1, k2, _, _, k3 = as_coefficients(coeffs)
    poly = [1.0, 3.0 * k1, 5.0 * k2, 7.0 * k3]  # in s = r^2, lowest degree first
    while len(poly) > 1 and abs(poly[-1]) < 1e-14:  # a term this small only bends at r >> 100
        poly.pop()
    roots = np.polynomial.polynomial.polyroots(poly) if len(poly) > 1 else np.array([])
    s = [z.real for z in np.atleast_1d(roots) if abs(z.imag) <= 1e-9 * max(1.0, abs(z)) and
         z.real > 0.0]
    return float(np.sqrt(min(s))) if s else float("inf")


def undistort(
    x_d: ArrayLike,
    coeffs: ArrayLike | None,
    tol: float = UNDISTORT_TOL,
    max_iter: int = UNDISTORT_MAX_ITER,
) -> np.ndarray:
    """Invert :func:`distort`: the undistorted normalised points whose images are ``x_d``.

    A damped Newton iteration from ``x = x_d``: every step solves ``J dx = x_d - distort(x)``
    and is halved until the residual decreases. A point has converged when its residual is
    below ``tol``; the solution must also lie where the model is locally invertible
    (``det J > 0``) and inside :func:`monotonic_radius`, so a spurious root beyond the fold is
    never returned.

    Parameters
    ----------
    x_d : array_like, shape (..., 2)
        Distorted normalised points (``K^{-1}`` applied to pixels).
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2(, k3)]``.
    tol : float
        Residual tolerance, normalised units.
    max_iter : int
        Iteration cap.

    Returns
    -------
    numpy.ndarray, shape (..., 2)
        Undistorted normalised points ``x`` with ``|distort(x) - x_d| <= tol``.

    Raises
    ------
    DistortionError
        If some point does not converge or converges beyond the fold (the message says how
        many and the first such point).
    """
    x_d = _points(x_d)
    c = as_coefficients(coeffs)
    if not np.all(c == 0.0):
        x = _newton(x_d, c, tol, max_iter)
    else:
        x = x_d.copy()
    return x


def _distort_xy(x, y, c):
    """Distorted point and Jacobian entries ``(xd, yd, j00, j01 = j10, j11)`` of (x, y)."""
    k1, k2, p1, p2, k3 = c
    xx, yy, xy = x * x, y * y, x * y
    r2 = xx + yy
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    g2 = 2.0 * (k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2))
    xd = x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xx)
    yd = y * radial + p1 * (r2 + 2.0 * yy) + 2.0 * p2 * xy
    j01 = xy * g2 + 2.0 * (p1 * x + p2 * y)
    j00 = radial + xx * g2 + 2.0 * p1 * y + 6.0 * p2 * x
    j11 = radial + yy * g2 + 6.0 * p1 * y + 2.0 * p2 * x
    return xd, yd, j00, j01, j11


def _newton(x_d: np.ndarray, c: np.ndarray, tol: float, max_iter: int) -> np.ndarray:
    flat = x_d.reshape(-1, 2)
    tx, ty = flat[:, 0].copy(), flat[:, 1].copy()
    x, y = tx.copy(), ty.copy()
    xd, yd, j00, j01, j11 = _distort_xy(x, y, c)
    err = np.hypot(xd - tx, yd - ty)
    idx = np.flatnonzero(~(err <= tol))  # NaN points stay (and are refused below)
    for _ in range(max_iter):
        if idx.size == 0:
            break
        xa, ya, ea = x[idx], y[idx], err[idx]
        rx, ry = xd[idx] - tx[idx], yd[idx] - ty[idx]
        a, b, d = j00[idx], j01[idx], j11[idx]
        det = a * d - b * b
        det = np.where(np.abs(det) < 1e-300, 1e-300, det)
        sx, sy = (d * rx - b * ry) / det, (a * ry - b * rx) / det
        t = np.ones(idx.size)
        for _ in range(40):  # halve the steps that do not reduce the residual
            xn, yn = xa - t * sx, ya - t * sy
            out = _distort_xy(xn, yn, c)
            en = np.hypot(out[0] - tx[idx], out[1] - ty[idx])
            worse = ~(en < ea)
            if not worse.any():
                break
            t = np.where(worse, 0.5 * t, t)
        keep = en < ea
        sel = idx[keep]
        x[sel], y[sel], err[sel] = xn[keep], yn[keep], en[keep]
        xd[sel], yd[sel], j00[sel], j01[sel], j11[sel] = (o[keep] for o in out)
        idx = sel[err[sel] > tol]  # stalled points (no decrease) are refused below
    x_u = np.stack([x, y], axis=-1)
    _check_solution(x_u, err, flat, c, tol)
    return x_u.reshape(x_d.shape)


def _check_solution(x, err, x_d, c, tol) -> None:
    J = distort_jacobian(x, c)
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    r = np.linalg.norm(x, axis=-1)
    bad = ~(err <= tol) | ~(det > 0.0) | ~(r < monotonic_radius(c))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DistortionError(
            f"cannot undistort {int(bad.sum())} of {len(x)} point(s) with the coefficients "
            f"{c.tolist()}: e.g. the distorted point {x_d[i].tolist()} has no ray inside the "
            f"invertible part of the model (monotonic up to radius {monotonic_radius(c):.4g})"
        )


def check_invertible(
    coeffs: ArrayLike | None,
    K: ArrayLike,
    image_bounds: ArrayLike,
    samples: int = 64,
) -> float:
    """Check that the model is invertible over a whole image and return its largest radius.

    The image border (``samples`` points per side) is undistorted (every ray must be inside
    :func:`monotonic_radius`), and the model's Jacobian determinant must be positive along the
    rays from the optical axis to the border, so that every pixel of the image has one ray.

    Parameters
    ----------
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2(, k3)]``.
    K : array_like, shape (3, 3)
        Intrinsics (pixels).
    image_bounds : array_like, shape (2, 2)
        ``[[u_min, u_max], [v_min, v_max]]`` in K's pixel coordinates.
    samples : int
        Points per side of the border.

    Returns
    -------
    float
        The largest undistorted normalised radius of the image.

    Raises
    ------
    DistortionError
        If some pixel of the image has no unique ray.
    """
    b = np.asarray(image_bounds, dtype=float)
    t = np.linspace(0.0, 1.0, samples)
    u0, u1, v0, v1 = b[0, 0], b[0, 1], b[1, 0], b[1, 1]
    border = np.concatenate([
        np.column_stack([u0 + t * (u1 - u0), np.full(samples, v0)]),
        np.column_stack([u0 + t * (u1 - u0), np.full(samples, v1)]),
        np.column_stack([np.full(samples, u0), v0 + t * (v1 - v0)]),
        np.column_stack([np.full(samples, u1), v0 + t * (v1 - v0)]),
    ])
    x = pixels_to_normalized(border, K, coeffs)  # raises on a fold at the border
    rays = x[:, None, :] * np.linspace(0.0, 1.0, 33)[None, :, None]
    J = distort_jacobian(rays, coeffs)
    det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
    if not np.all(det > 0.0):
        raise DistortionError(
            f"the distortion coefficients {as_coefficients(coeffs).tolist()} fold the image "
            "over itself inside its bounds (the lens model is not invertible there)"
        )
    return float(np.linalg.norm(x, axis=-1).max())


def _K(K: ArrayLike) -> np.ndarray:
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3):
        raise ValueError(f"K: expected shape (3, 3), got {K.shape}")
    return K


def normalized_to_pixels(x_n: ArrayLike, K: ArrayLike, coeffs: ArrayLike | None) -> np.ndarray:
    """Pixels of undistorted normalised points: ``K [distort(x_n), 1]``.

    Parameters
    ----------
    x_n : array_like, shape (..., 2)
        Undistorted normalised points.
    K : array_like, shape (3, 3)
        Intrinsics (upper triangular, ``K[2, 2] = 1``).
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2(, k3)]``.

    Returns
    -------
    numpy.ndarray, shape (..., 2)
        Distorted pixel coordinates ``(u, v)``.
    """
    K = _K(K)
    xd = distort(x_n, coeffs)
    u = K[0, 0] * xd[..., 0] + K[0, 1] * xd[..., 1] + K[0, 2]
    v = K[1, 1] * xd[..., 1] + K[1, 2]
    return np.stack([u, v], axis=-1)


def pixels_to_normalized(uv: ArrayLike, K: ArrayLike, coeffs: ArrayLike | None) -> np.ndarray:
    """Undistorted normalised points of distorted pixels: ``undistort(K^{-1} uv)``.

    Parameters
    ----------
    uv : array_like, shape (..., 2)
        Distorted pixel coordinates (as detected in the raw image).
    K : array_like, shape (3, 3)
        Intrinsics (upper triangular, ``K[2, 2] = 1``).
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2(, k3)]``.

    Returns
    -------
    numpy.ndarray, shape (..., 2)
        Undistorted normalised points ``[X/Z, Y/Z]``.

    Raises
    ------
    DistortionError
        See :func:`undistort`.
    """
    K = _K(K)
    uv = _points(uv, "pixels")
    y = (uv[..., 1] - K[1, 2]) / K[1, 1]
    x = (uv[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
    return undistort(np.stack([x, y], axis=-1), coeffs)


def undistort_pixels(uv: ArrayLike, K: ArrayLike, coeffs: ArrayLike | None) -> np.ndarray:
    """Where distorted pixels would be in the pinhole image of the same ``K``.

    Parameters
    ----------
    uv : array_like, shape (..., 2)
        Distorted pixel coordinates.
    K : array_like, shape (3, 3)
        Intrinsics.
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2(, k3)]``.

    Returns
    -------
    numpy.ndarray, shape (..., 2)
        Undistorted pixel coordinates ``K [undistort(K^{-1} uv), 1]``.
    """
    return normalized_to_pixels(pixels_to_normalized(uv, K, coeffs), K, None)


def distort_pixels(uv: ArrayLike, K: ArrayLike, coeffs: ArrayLike | None) -> np.ndarray:
    """Where pinhole (undistorted) pixels of ``K`` are imaged by the distorting lens.

    Parameters
    ----------
    uv : array_like, shape (..., 2)
        Undistorted pixel coordinates.
    K : array_like, shape (3, 3)
        Intrinsics.
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2(, k3)]``.

    Returns
    -------
    numpy.ndarray, shape (..., 2)
        Distorted pixel coordinates.
    """
    return normalized_to_pixels(pixels_to_normalized(uv, K, None), K, coeffs)


def undistorted_image_bounds(
    image_bounds: ArrayLike, K: ArrayLike, coeffs: ArrayLike | None, samples: int = 64
) -> np.ndarray:
    """The largest axis-aligned rectangle of undistorted image points the sensor sees.

    A lens bends the sensor's rectangle: in undistorted (pinhole) coordinates its border is a
    curve, bulging out at the corners for barrel distortion (``k1 < 0``) and pulled in for
    pincushion. The rectangle returned lies inside that curve, so a planned point inside it
    is on the sensor. Without distortion it is ``image_bounds`` itself.

    Parameters
    ----------
    image_bounds : array_like, shape (2, 2)
        The sensor's ``[[u_min, u_max], [v_min, v_max]]`` in K's image units.
    K : array_like, shape (3, 3)
        Intrinsics.
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2(, k3)]``.
    samples : int
        Points per side of the border.

    Returns
    -------
    numpy.ndarray, shape (2, 2)
        ``[[u_min, u_max], [v_min, v_max]]`` in undistorted image coordinates of ``K``.

    Raises
    ------
    DistortionError
        If the border cannot be undistorted (the model folds inside the image).
    """
    b = np.asarray(image_bounds, dtype=float)
    if is_zero(coeffs):
        return b.copy()
    (u0, u1), (v0, v1) = b
    # (side's fixed coordinate, the varying one's range, the axis that varies, the axis that
    # bounds the rectangle, whether the rectangle's side is the max (left, top) or the min)
    sides = [(u0, (v0, v1), 1, 0, True), (u1, (v0, v1), 1, 0, False),
             (v0, (u0, u1), 0, 1, True), (v1, (u0, u1), 0, 1, False)]
    edge = [_innermost(fixed, span, along, across, is_max, K, coeffs, samples)
            for fixed, span, along, across, is_max in sides]
    return np.array([[edge[0], edge[1]], [edge[2], edge[3]]])


def _innermost(fixed, span, along, across, is_max, K, coeffs, samples) -> float:
    """The innermost undistorted coordinate ``across`` of one side of the sensor: sampled,
    then refined twice around the extreme sample (to ~(1/samples)^3 of the side)."""
    lo, hi = span
    best = None
    for _ in range(3):
        t = np.linspace(lo, hi, samples)
        side = np.empty((samples, 2))
        side[:, along], side[:, 1 - along] = t, fixed
        c = undistort_pixels(side, K, coeffs)[:, across]
        i = int(np.argmax(c) if is_max else np.argmin(c))
        best = c[i] if best is None else (max(best, c[i]) if is_max else min(best, c[i]))
        step = t[1] - t[0]
        lo, hi = max(span[0], t[i] - step), min(span[1], t[i] + step)
    return float(best)


def distort_stacked_pixels(uv: ArrayLike, K: ArrayLike, coeffs: ArrayLike) -> np.ndarray:
    """:func:`distort_pixels` for M cameras at once, each its own K and lens.

    Parameters
    ----------
    uv : array_like, shape (M, N, 2)
        Undistorted pixel coordinates, per camera.
    K : array_like, shape (M, 3, 3)
        Intrinsics per camera (upper triangular, ``K[2, 2] = 1``).
    coeffs : array_like, shape (M, 5)
        ``[k1, k2, p1, p2, k3]`` per camera.

    Returns
    -------
    numpy.ndarray, shape (M, N, 2)
        Distorted pixel coordinates.
    """
    uv, K, c = (np.asarray(a, dtype=float) for a in (uv, K, coeffs))
    fx, fy, s = K[:, 0, 0, None], K[:, 1, 1, None], K[:, 0, 1, None]
    cx, cy = K[:, 0, 2, None], K[:, 1, 2, None]
    y = (uv[..., 1] - cy) / fy
    x = (uv[..., 0] - cx - s * y) / fx
    k1, k2, p1, p2, k3 = (c[:, i, None] for i in range(5))
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([fx * xd + s * yd + cx, fy * yd + cy], axis=-1)


def undistort_pixels_lenient(uv: ArrayLike, K: ArrayLike, coeffs: ArrayLike | None) -> np.ndarray:
    """:func:`undistort_pixels` that never raises: a point the model cannot invert (beyond
    the lens's fold, far outside any image) keeps its distorted coordinates.

    For live measurements, where one wild point must not stop the loop: such a point is not
    on the sensor, so the camera reports it not visible anyway.

    Parameters
    ----------
    uv : array_like, shape (N, 2)
        Distorted pixel coordinates.
    K : array_like, shape (3, 3)
        Intrinsics.
    coeffs : array_like, shape (4,) or (5,), or None
        ``[k1, k2, p1, p2(, k3)]``.

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        Undistorted pixel coordinates (distorted ones where the model cannot be inverted).
    """
    uv = np.asarray(uv, dtype=float)
    try:
        return undistort_pixels(uv, K, coeffs)
    except DistortionError:
        out = uv.copy()
        for i, p in enumerate(uv):
            try:
                out[i] = undistort_pixels(p[None], K, coeffs)[0]
            except DistortionError:
                pass
        return out
