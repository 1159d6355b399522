"""The occlusion check keeps the disc detector's clear border around each disc: a link that
grazes a disc's rim in the image (outside the disc, inside the few pixels the detector needs
clear around it) is refused, as the detector would lose that disc."""

from __future__ import annotations

import dataclasses

import numpy as np
from vsdrake.diagrams.arm_description import ArmChecks
from vsdrake.diagrams.arm_feasibility import check_camera_path
from vsdrake.diagrams.arm_model import ArmConfig
from vsdrake.diagrams.arm_workcell import ArmModel, ArmScene

from vsdrake.geometry.se3 import pose
from vsdrake.setup.arm import arm_config_for, sight_margin_rad
from vsdrake.setup.config import RunConfig
from vsdrake.setup.disc_board import DISC_BORDER_MARGIN_PX
from vsdrake.tasks.builtin import builtin_suite
from vsdrake.tasks.suites import square_target

#: The camera 0.5 m in front of the base looking back at a target behind it (the scene of
#: test_arm_refusals' occlusion test): low, the shoulder hides point 0; higher, it does not.
X_WO = pose(np.column_stack([[0, 1.0, 0], [0, 0, -1.0], [-1.0, 0, 0]]), [-0.3, 0.0, 0.2])
SCENE = ArmScene(X_WO, square_target(0.06))
RADIUS_M = 0.01
F_PX = 800.0


def _camera(height_m: float) -> np.ndarray:
    z_C, x_C = np.array([-1.0, 0, 0]), np.array([0, -1.0, 0])
    return pose(np.column_stack([x_C, np.cross(z_C, x_C), z_C]), [0.5, 0.0, height_m])


def _edge(arm: ArmModel, lo: float = 0.30, hi: float = 0.36) -> float:
    """The camera height [m] where the shoulder leaves the cone of point 0 (to 1e-5 m)."""
    assert check_camera_path(arm, [_camera(lo)]).failure.kind == "occlusion"
    assert check_camera_path(arm, [_camera(hi)]).ok
    while hi - lo > 1e-5:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if not check_camera_path(arm, [_camera(mid)]).ok else (lo, mid)
    return hi


def test_a_link_grazing_a_discs_edge_is_refused():
    margin = DISC_BORDER_MARGIN_PX / F_PX
    bare = ArmModel(ArmConfig(checks=ArmChecks(sight_radius_m=RADIUS_M)), SCENE)
    kept = ArmModel(
        ArmConfig(checks=ArmChecks(sight_radius_m=RADIUS_M, sight_margin_rad=margin)), SCENE
    )
    edge, edge_kept = _edge(bare), _edge(kept)
    # lifting the camera swings the sight line about the disc, 0.83 m away; at the shoulder,
    # a fraction s ~ 0.6 of the way, the cone is s * 3.1 mm wider and the line moves by
    # (1 - s) of the lift: the edge moves up by about s / (1 - s) * 3.1 mm (5.4 mm measured)
    assert 0.002 < edge_kept - edge < 0.01
    grazing = _camera(edge + 0.2 * (edge_kept - edge))  # outside the disc, inside its border
    assert check_camera_path(bare, [grazing]).ok  # the check without a margin let it pass
    failure = check_camera_path(kept, [grazing]).failure
    assert failure is not None and failure.kind == "occlusion"
    assert failure.details["point"] == 0 and "clear border" in failure.message
    assert check_camera_path(kept, [_camera(edge_kept + 1e-4)]).ok


def test_the_rendered_arm_run_keeps_the_detectors_pixel_margin():
    def with_pixels(camera, size):
        return None if camera is None else dataclasses.replace(camera, pixel_size=size)

    suite = builtin_suite("arm")
    tasks = tuple(
        dataclasses.replace(t, camera=with_pixels(t.camera, 1.25e-5)) for t in suite.tasks
    )
    suite = dataclasses.replace(suite, camera=with_pixels(suite.camera, 1.0), tasks=tasks)
    assert np.isclose(sight_margin_rad(suite), DISC_BORDER_MARGIN_PX / F_PX)  # f = 800 px
    checks = arm_config_for(suite, RunConfig(plant="arm", camera="rendered")).checks
    assert checks.sight_margin_rad == sight_margin_rad(suite) and checks.sight_radius_m > 0
    assert arm_config_for(suite, RunConfig(plant="arm")).checks.sight_radius_m is None


def test_a_link_crossing_a_line_of_sight_between_two_given_samples_is_refused():
    """Lifting the camera from 0.50 m to 0.58 m: both ends see every disc, but on the way
    (about 0.54-0.56 m) a link of the arm comes into the line of sight; the check looked at
    the given samples only and let the path pass."""
    arm = ArmModel(ArmConfig(checks=ArmChecks(sight_radius_m=RADIUS_M)), SCENE)
    ends = [_camera(0.50), _camera(0.58)]
    assert all(check_camera_path(arm, [X]).ok for X in ends)
    failure = check_camera_path(arm, ends).failure
    assert failure is not None and failure.kind == "occlusion"
    assert failure.index == 1 and 0.0 < failure.fraction < 1.0  # between the two samples
