"""Teach by showing with the rendered camera: the planning images rendered and detected.

With ``--camera rendered`` the planner sees what a real camera would: the initial, desired and
auxiliary views are rendered by Drake's ``RenderEngineVtk`` at those poses and the discs
detected (:func:`vsdrake.diagrams.rendered_camera.render_and_detect`); the loop's camera is
the rendered one (:func:`vsdrake.diagrams.rendered_camera.rendered_camera_factory`).

An AprilTag target's corners are its points; the tag lies inside them, but the detector needs
the white border around the black square and its corners ``border_margin_px`` inside the
image, so ``feature_radius`` is one cell of the tag (its largest image size in the initial and
desired views) plus that margin.

With a lens the views are rendered and detected raw (distorted, as the camera sees them) and
undistorted with the believed calibration (``measurements.K``, ``measurements.distortion``),
as :func:`vsdrake.tasks.scenario.scenario_from_task` does for synthesised images: the
planner works in undistorted coordinates, and so does ``feature_radius`` (a marker's size in
the undistorted image, where its point is).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vsdrake.diagrams.rendered_camera import (
    RenderedCameraSpec,
    make_detector,
    render_and_detect,
)
from vsdrake.geometry.distortion import undistort_pixels
from vsdrake.tasks.model import auxiliary_pose
from vsdrake.tasks.scenario import Scenario
from vsdrake.vision.apriltag import DetectorSettings, family_info
from vsdrake.vision.discs import detect_discs_and_radii, disc_colours, pixels_to_image

__all__ = ["render_measurements"]


def render_measurements(scenario: Scenario, spec: RenderedCameraSpec,
                        auxiliary_offset_C) -> Scenario:
    """The scenario with its initial, desired and auxiliary images rendered at those poses and
    detected (the planner then sees detected features only).

    Parameters
    ----------
    scenario : Scenario
        The task (true poses in the world; the believed K is kept).
    spec : RenderedCameraSpec
        The rendered camera and target.
    auxiliary_offset_C : array_like
        (3,) the auxiliary camera's position in the initial camera frame [m].

    Returns
    -------
    Scenario
        With the detected images (undistorted with the believed lens, if any),
        ``feature_radius`` the largest disc radius seen in the initial and desired images
        (K's units, undistorted), and ``still_noise_std`` the per-frame noise
        level (one render per still image: averaging frames would not reduce a detection error
        that is the same in every frame).

    Raises
    ------
    ValueError
        A disc (or the tag) is not visible whole in a view (naming the task, the view and the
        discs, or why the tag is not visible).
    """
    X_aux = auxiliary_pose(scenario.X_WC_initial, auxiliary_offset_C)
    views = {"initial": scenario.X_WC_initial, "desired": scenario.X_WC_desired,
             "auxiliary": X_aux}
    images, pictures = {}, {}
    for (label, _), (f, v, picture) in zip(views.items(), render_and_detect(spec, views.values()),
                                           strict=True):
        pictures[label] = picture
        if not np.all(v):
            why = _why_not_visible(spec, v, picture)
            raise ValueError(f"task {scenario.name!r}: {label} view: {why}")
        images[label] = _undistorted(scenario, f)
    if spec.tag is not None:
        radius_px = max(_tag_cell_px(images[label], spec) for label in ("initial", "desired"))
        radius_px += (spec.tag_settings or DetectorSettings()).border_margin_px
    else:
        colours = disc_colours(len(spec.points_O))
        radius_px = max(_disc_radius_px(scenario, spec, pictures[label], colours)
                        for label in ("initial", "desired"))
    meas = replace(scenario.measurements, p_initial=images["initial"],
                   p_desired=images["desired"], p_auxiliary=images["auxiliary"],
                   feature_radius=radius_px * spec.pixel_size)
    return replace(scenario, measurements=meas, still_noise_std=scenario.noise_std)


def _undistorted(scenario: Scenario, points: np.ndarray) -> np.ndarray:
    """Detected (raw) image points (N, 2) undistorted with the believed calibration (the
    points themselves without a lens)."""
    lens = scenario.measurements.distortion
    if lens is None:
        return points
    return undistort_pixels(points, scenario.measurements.K, lens)


def _disc_radius_px(scenario: Scenario, spec: RenderedCameraSpec, picture: np.ndarray,
                    colours: np.ndarray) -> float:
    """The largest disc radius of a rendered view [px]; with a lens, in the undistorted
    image (each disc's raw radius stretched by the undistortion around its centre)."""
    centres_px, _, _, radii_px = detect_discs_and_radii(picture, colours)
    if scenario.measurements.distortion is None:
        return float(np.nanmax(radii_px))
    ok = np.isfinite(radii_px)
    c = pixels_to_image(np.asarray(centres_px, float)[ok], spec.image_bounds, spec.pixel_size)
    r = np.asarray(radii_px, float)[ok, None, None] * spec.pixel_size
    rim = c[:, None, :] + r * np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    c_u, rim_u = (_undistorted(scenario, a.reshape(-1, 2)) for a in (c, rim))
    stretched = np.linalg.norm(rim_u.reshape(rim.shape) - c_u[:, None, :], axis=-1).max(axis=1)
    return float(stretched.max() / spec.pixel_size)


def _why_not_visible(spec: RenderedCameraSpec, visible: np.ndarray, picture: np.ndarray) -> str:
    """Why the target is not (wholly) visible in a rendered view, in the user's words."""
    if spec.tag is None:
        return (f"disc(s) {np.flatnonzero(~visible).tolist()} not visible whole in the "
                "rendered image")
    obs = make_detector(spec).observe(picture)  # the loop's detector (and lens)
    return f"the AprilTag is not visible in the rendered image ({obs.reason or 'lost'})"


def _tag_cell_px(features: np.ndarray, spec: RenderedCameraSpec) -> float:
    """The longest edge of the tag's black square in an image over its cells per side: one
    cell (the white border's width) in K's units, converted to pixels."""
    c = np.asarray(features, dtype=float).reshape(4, 2)
    edge = float(np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1).max())
    return edge / family_info(spec.tag.family).black_cells / spec.pixel_size
