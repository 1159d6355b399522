"""The disc board printed for a task: the largest discs that stay whole in its views.

The rendered camera's target (without an AprilTag) is a white board with one coloured disc
centred on each target point (:mod:`vsdrake.diagrams.target_geometry`). A disc is detected
only whole (:mod:`vsdrake.vision.discs`), so a task whose points lie near the image border
needs smaller discs than the default ``0.15 x`` the closest point spacing. Choosing the
printed board is a set-up decision, like printing a target for a bench: it uses the ground
truth (the true camera, lens and poses of the initial, desired and auxiliary views), not what
the planner or the controller may know.

:func:`fitted_disc_radius_m` is the rule: the default radius if every disc is whole, with
:data:`DISC_BORDER_MARGIN_PX` to spare, in every view; else the largest radius that is; and a
refusal (:class:`DiscBoardError`, naming the task and the view) only when that disc would be
smaller in an image than the detector's accurate minimum :data:`MIN_DISC_RADIUS_PX`.

The planner then keeps the points inside by the radius of the discs it *measures* in the
rendered initial and desired images (``Measurements.feature_radius``,
:func:`vsdrake.setup.rendered.render_measurements`), so smaller discs give it the room they
leave.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from vsdrake.geometry import distortion as lens
from vsdrake.geometry.se3 import invert_pose
from vsdrake.tasks.model import auxiliary_pose

__all__ = [
    "MIN_DISC_RADIUS_PX",
    "DISC_BORDER_MARGIN_PX",
    "DEFAULT_RADIUS_FRACTION",
    "DISC_SIDES",
    "DiscBoardError",
    "closest_spacing_m",
    "disc_rim_pixels",
    "disc_radius_px",
    "fitted_disc_radius_m",
    "task_views_OC",
    "fitted_board",
]

#: Smallest disc the detector locates accurately, as the radius [px] of the circle of the
#: same area as the disc's image. Measured on rendered 4-disc boards (20 poses each, sub-pixel
#: offsets, frontal and 40 deg oblique; in these area-equivalent radii): from 3 px every disc
#: is found, rms 0.12-0.17 px, worst 0.35 px (large discs, 8-12 px: rms 0.08-0.1 px, worst
#: 0.2 px); at 2.6 px one disc in 80 is lost, at 2 px most (the detector's ``min_area_px``).
#: In the loop, a near-border task whose discs are 3.4 px in its desired view converged to
#: 0.025% of the distance.
MIN_DISC_RADIUS_PX = 3.0
#: Room [px] a disc keeps from the image border in every view (the detector drops a disc whose
#: blob touches the border, and the renderer's anti-aliasing spreads its rim over a pixel).
DISC_BORDER_MARGIN_PX = 3.0
#: The default disc radius over the closest distance between two target points.
DEFAULT_RADIUS_FRACTION = 0.15
#: Sides of the rendered disc polygon (:func:`vsdrake.diagrams.target_geometry.disc_mesh_obj`):
#: its rim's vertices are the samples, so a polygon's image is bounded exactly.
DISC_SIDES = 256


class DiscBoardError(ValueError):
    """No disc board fits a task: a disc whole in every view would be too small to detect."""


def closest_spacing_m(points_O: np.ndarray) -> float:
    """The smallest distance between two target points [m] (``points_O`` (N, 3), N >= 2)."""
    P = np.asarray(points_O, dtype=float)[:, :2]
    d = np.linalg.norm(P[:, None] - P[None], axis=-1)[np.triu_indices(len(P), 1)]
    return float(d.min())


def disc_rim_pixels(
    K, X_CO, centres_O, radius_m: float, distortion=None, sides: int = DISC_SIDES
) -> np.ndarray:
    """The image of each disc's rim (the polygon's vertices), in K's image units.

    Parameters
    ----------
    K : array_like, shape (3, 3)
        True intrinsics.
    X_CO : array_like, shape (4, 4)
        Target pose in the camera frame.
    centres_O : array_like, shape (N, 3)
        Disc centres in the object frame (``z_O = 0``) [m].
    radius_m : float
        Disc radius [m].
    distortion : array_like, shape (5,), optional
        The true lens ``[k1, k2, p1, p2, k3]`` (None: pinhole).
    sides : int
        Rim samples (the rendered polygon's vertices).

    Returns
    -------
    numpy.ndarray, shape (N, sides, 2)
        Rim points; NaN where a point is not in front of the camera.
    """
    th = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    ring = np.c_[np.cos(th), np.sin(th), np.zeros_like(th)]
    rim_O = np.asarray(centres_O, dtype=float)[:, None, :] + float(radius_m) * ring[None]
    X_CO = np.asarray(X_CO, dtype=float)
    p_C = rim_O @ X_CO[:3, :3].T + X_CO[:3, 3]
    z = p_C[..., 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        x_n = np.where(z > 1e-9, p_C[..., :2] / z, np.nan)
    return lens.normalized_to_pixels(x_n, K, distortion)


def disc_radius_px(rim: np.ndarray, pixel_size: float) -> np.ndarray:
    """Each disc's image size: the radius [px] of the circle of its image's area.

    ``rim`` (N, sides, 2) from :func:`disc_rim_pixels`; returns (N,).
    """
    u, v = rim[..., 0], rim[..., 1]
    area = 0.5 * np.abs(np.sum(u * np.roll(v, -1, axis=-1) - np.roll(u, -1, axis=-1) * v, axis=-1))
    return np.sqrt(area / np.pi) / float(pixel_size)


def _clearance_px(rim: np.ndarray, image_bounds: np.ndarray, pixel_size: float) -> np.ndarray:
    """(N,) each disc's smallest distance from its rim to the image border [px] (negative:
    outside; -inf if a rim point is behind the camera)."""
    b = np.asarray(image_bounds, dtype=float)
    gaps = np.stack(
        [
            rim[..., 0] - b[0, 0],
            b[0, 1] - rim[..., 0],
            rim[..., 1] - b[1, 0],
            b[1, 1] - rim[..., 1],
        ],
        axis=-1,
    )
    gaps = np.where(np.isnan(gaps), -np.inf, gaps)
    return gaps.min(axis=(-1, -2)) / float(pixel_size)


def task_views_OC(X_WO, X_WC_initial, X_WC_desired, auxiliary_offset_C) -> dict:
    """The camera poses in the object frame of a task's three views.

    Returns ``{"initial", "desired", "auxiliary"}`` -> (4, 4) ``X_OC``, the auxiliary by
    :func:`~vsdrake.tasks.model.auxiliary_pose`.
    """
    X_OW = invert_pose(np.asarray(X_WO, dtype=float))
    X_OC_i = X_OW @ np.asarray(X_WC_initial, dtype=float)
    return {
        "initial": X_OC_i,
        "desired": X_OW @ np.asarray(X_WC_desired, dtype=float),
        "auxiliary": auxiliary_pose(X_OC_i, auxiliary_offset_C),
    }


def fitted_disc_radius_m(
    K,
    image_bounds,
    pixel_size: float,
    points_O,
    views_OC: Mapping[str, np.ndarray],
    *,
    distortion=None,
    radius_cap_m: float | None = None,
    margin_px: float = DISC_BORDER_MARGIN_PX,
    min_radius_px: float = MIN_DISC_RADIUS_PX,
    task: str = "",
) -> float:
    """The largest disc radius, up to the default, whose discs are whole in every view.

    Parameters
    ----------
    K : array_like, shape (3, 3)
        True intrinsics (K's image units).
    image_bounds : array_like, shape (2, 2)
        ``[[u_min, u_max], [v_min, v_max]]`` of the sensor (K's units).
    pixel_size : float
        K's image units per pixel.
    points_O : array_like, shape (N, 3)
        The disc centres (the target points, ``z_O = 0``) [m].
    views_OC : mapping of str to numpy.ndarray, shape (4, 4)
        The camera poses in the object frame, by view name (:func:`task_views_OC`).
    distortion : array_like, shape (5,), optional
        The true lens (None: pinhole).
    radius_cap_m : float, optional
        The largest radius [m] (None: :data:`DEFAULT_RADIUS_FRACTION` x the closest spacing).
    margin_px : float
        Room [px] every disc keeps from the image border.
    min_radius_px : float
        Smallest disc image size [px] (:func:`disc_radius_px`) accepted in any view.
    task : str
        The task's name, for the messages.

    Returns
    -------
    float
        The radius [m]: the cap when every disc of it is whole in every view (then not
        checked against ``min_radius_px``: tasks that fit are as before), else the largest
        radius that is (found by bisection to 1e-4 of the cap: a disc's image grows with the
        radius, nested in the larger ones).

    Raises
    ------
    DiscBoardError
        Discs whole in every view would be smaller than ``min_radius_px`` in a view (or a
        point is within ``margin_px`` of the border), naming the task, the view and the disc.
    """
    P = np.asarray(points_O, dtype=float)
    cap = (
        DEFAULT_RADIUS_FRACTION * closest_spacing_m(P)
        if radius_cap_m is None
        else float(radius_cap_m)
    )

    def worst(r):
        return _worst_clearance(K, image_bounds, pixel_size, P, views_OC, r, distortion, margin_px)

    if worst(cap)[0] >= 0.0:
        return float(cap)
    radius, hi = _bisect_whole_radius(worst, cap, margin_px, task)
    _check_size(
        K,
        pixel_size,
        P,
        views_OC,
        radius,
        distortion,
        min_radius_px,
        task,
        (margin_px, *worst(hi)[1:]),
    )
    return float(radius)


def _worst_clearance(K, image_bounds, pixel_size, P, views_OC, radius, distortion, margin_px):
    """``(clearance - margin [px], view, disc)`` of the disc nearest the border, over the
    views, when the discs have ``radius`` [m]."""
    out = []
    for name, X_OC in views_OC.items():
        gap = _clearance_px(
            disc_rim_pixels(K, invert_pose(X_OC), P, radius, distortion), image_bounds, pixel_size
        ) - float(margin_px)
        out.append((float(gap.min()), name, int(np.argmin(gap))))
    return min(out)


def _bisect_whole_radius(worst, cap, margin_px, task) -> tuple[float, float]:
    """``(lo, hi)`` [m]: discs of radius ``lo`` are whole in every view, of ``hi`` not, and
    ``hi - lo <= 1e-4 cap`` (``worst``: :func:`_worst_clearance` of a radius; the discs of
    ``cap`` are not whole). Raises :class:`DiscBoardError` if no disc is (a point within
    ``margin_px`` of the border)."""
    lo, hi = 0.0, cap
    if worst(0.0)[0] < 0.0:
        _, view, disc = worst(0.0)
        raise DiscBoardError(
            f"task {task!r}: {view} view: target point {disc} is within {margin_px:g} px "
            "of the image border (or outside it), so no disc on it can be seen whole"
        )
    while hi - lo > 1e-4 * cap:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if worst(mid)[0] >= 0.0 else (lo, mid)
    return lo, hi


def _check_size(K, pixel_size, P, views_OC, radius, distortion, min_radius_px, task, limit) -> None:
    """Raise :class:`DiscBoardError` if a disc of ``radius`` is smaller than
    ``min_radius_px`` in a view (``limit``: ``(margin_px, view, disc)`` that bounds it)."""
    sizes = {
        name: disc_radius_px(
            disc_rim_pixels(K, invert_pose(X_OC), P, radius, distortion), pixel_size
        )
        for name, X_OC in views_OC.items()
    }
    name = min(sizes, key=lambda n: sizes[n].min())  # where the discs are smallest
    k = int(np.argmin(sizes[name]))
    if sizes[name][k] >= min_radius_px:
        return
    raise DiscBoardError(
        f"task {task!r}: {name} view: disc {k} would be {sizes[name][k]:.2f} px in radius "
        f"with discs of {1e3 * radius:.3g} mm (the largest that keep disc {limit[2]} whole "
        f"{limit[0]:g} px inside the {limit[1]} view), below the detector's minimum of "
        f"{min_radius_px:g} px; move the views away from the image border or nearer the "
        "target"
    )


def fitted_board(scenario, pixel_size: float, auxiliary_offset_C):
    """The disc board printed for a task (:func:`fitted_disc_radius_m` over its initial,
    desired and auxiliary views, with the true camera and lens).

    Parameters
    ----------
    scenario : vsdrake.tasks.scenario.Scenario
        The task (true K, lens, sensor bounds, target and camera poses in the world).
    pixel_size : float
        K's image units per pixel.
    auxiliary_offset_C : array_like
        (3,) the auxiliary camera's position in the initial camera frame [m].

    Returns
    -------
    vsdrake.diagrams.target_geometry.TargetBoard
        With the fitted ``disc_radius_m`` (the board margin its default).

    Raises
    ------
    DiscBoardError
        No disc board fits the task.
    """
    from vsdrake.diagrams.target_geometry import TargetBoard

    views = task_views_OC(
        scenario.X_WO, scenario.X_WC_initial, scenario.X_WC_desired, auxiliary_offset_C
    )
    radius = fitted_disc_radius_m(
        scenario.K_true,
        scenario.image_bounds,
        pixel_size,
        scenario.points_O,
        views,
        distortion=scenario.distortion,
        task=scenario.name,
    )
    return TargetBoard(disc_radius_m=radius)
