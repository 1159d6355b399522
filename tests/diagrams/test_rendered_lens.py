"""The rendered camera with a lens: the sensor renders the wide pinhole camera, LensWarp makes
the raw image, the detected tag corners match the exact distorted projection, and the camera
on an external scene (the arm's) sees the same; without a lens nothing changes."""

from __future__ import annotations

import numpy as np
import pytest
import vsdrake.diagrams.rendered_camera as rc
from pydrake.math import RigidTransform

from vsdrake.geometry.distortion import distort_pixels
from vsdrake.geometry.projection import points_in_camera, project
from vsdrake.geometry.se3 import invert_pose, pose
from vsdrake.tasks.suites import look_at_view_pose
from vsdrake.tasks.target import AprilTagTarget
from vsdrake.vision.lens_warp import lens_warp_map

TAG = AprilTagTarget("tag36h11", 7, 0.12)
# a 320 x 240 camera (f = 250 px): small enough to render fast, the tag still ~60-90 px wide
K = np.array([[250.0, 0.0, 160.0], [0.0, 250.0, 120.0], [0.0, 0.0, 1.0]])
BOUNDS = np.array([[0.0, 320.0], [0.0, 240.0]])
LENS = np.array([-0.28, 0.09, 0.001, -0.0005, 0.0])
X_WO = pose(np.eye(3), np.array([0.2, -0.1, 1.0]))


pytestmark = pytest.mark.usefixtures("can_render")  # tests/conftest.py


def _spec(lens=LENS):
    return rc.RenderedCameraSpec(K, BOUNDS, 1.0, TAG.points_O(), X_WO, tag=TAG, distortion=lens)


def _exact_raw(X_WC, lens=LENS):
    p = project(K, points_in_camera(invert_pose(X_WO) @ X_WC, TAG.points_O()))
    return distort_pixels(p, K, lens)


def _poses(n, seed):
    """0.33-0.45 m, a 35 deg cone, any roll, the tag off the axis (where the lens bends it)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        X_OC = look_at_view_pose(
            np.zeros(3),
            rng.uniform(0.33, 0.45),
            np.arccos(rng.uniform(np.cos(np.radians(35.0)), 1.0)),
            rng.uniform(0, 2 * np.pi),
            rng.uniform(-np.pi, np.pi),
            np.radians(rng.uniform(8.0, 14.0)),
            rng.uniform(0, 2 * np.pi),
        )
        out.append(X_WO @ X_OC)
    return out


def test_the_sensor_renders_the_wide_camera_and_the_camera_outputs_the_raw_image():
    spec = _spec()
    info, wide = spec.camera_info(), spec.render_camera_info()
    warp = lens_warp_map(info.intrinsic_matrix(), 320, 240, LENS)
    assert (wide.width(), wide.height()) == warp.render_size
    assert wide.width() > 320 and wide.height() > 240
    assert (wide.focal_x(), wide.focal_y()) == (info.focal_x(), info.focal_y())
    camera = rc.make_rendered_camera(spec)
    sensor = camera.GetSubsystemByName("rgbd_sensor")
    assert camera.GetSubsystemByName("lens_warp") is not None
    context = camera.CreateDefaultContext()
    X_WC = _poses(1, 0)[0]
    camera.GetInputPort("X_WC").FixValue(context, RigidTransform(X_WC))
    image = camera.GetOutputPort("color_image").Eval(context)
    render = sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(context))
    assert (image.width(), image.height()) == (320, 240)
    assert (render.width(), render.height()) == warp.render_size
    exact = camera.GetOutputPort("features_exact").Eval(context).reshape(-1, 2)
    np.testing.assert_allclose(exact, _exact_raw(X_WC), atol=1e-9)  # raw, like the detector


def test_detected_corners_match_the_exact_distorted_projection():
    poses = _poses(6, 1)
    out = rc.render_and_detect(_spec(), poses)
    assert all(v.all() for _, v, _ in out)
    err = np.array(
        [np.linalg.norm(f - _exact_raw(X), axis=1) for X, (f, _, _) in zip(poses, out, strict=True)]
    )
    # the lens moves these corners by pixels: a missing or mis-centred warp would show
    moved = np.array([np.linalg.norm(_exact_raw(X) - _exact_raw(X, None), axis=1) for X in poses])
    assert np.median(moved) > 1.0 and moved.max() > 4.0
    assert np.median(err) <= 0.15 and err.max() <= 0.5, err


def test_the_camera_on_an_external_scene_warps_its_render():
    """with_scene=False (the arm's camera): the input is the sensor's wide render."""
    spec = _spec()
    own = rc.make_rendered_camera(spec)
    ctx = own.CreateDefaultContext()
    X_WC = RigidTransform(_poses(1, 2)[0])
    own.GetInputPort("X_WC").FixValue(ctx, X_WC)
    sensor = own.GetSubsystemByName("rgbd_sensor")
    render = sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(ctx))
    external = rc.make_rendered_camera(spec, with_scene=False)
    ctx2 = external.CreateDefaultContext()
    external.GetInputPort("X_WC").FixValue(ctx2, X_WC)
    external.GetInputPort("color_image").FixValue(ctx2, render)
    for port in ("features", "visible", "features_exact"):
        np.testing.assert_array_equal(
            external.GetOutputPort(port).Eval(ctx2), own.GetOutputPort(port).Eval(ctx)
        )
    assert own.GetOutputPort("visible").Eval(ctx).all()


def test_without_a_lens_the_camera_is_the_pinhole_one():
    for lens in (None, np.zeros(5)):
        spec = _spec(lens)
        assert not spec.has_lens
        info, wide = spec.camera_info(), spec.render_camera_info()
        assert (wide.width(), wide.height()) == (info.width(), info.height()) == (320, 240)
        np.testing.assert_array_equal(wide.intrinsic_matrix(), info.intrinsic_matrix())
        camera = rc.make_rendered_camera(spec)
        names = sorted(system.get_name() for system in camera.GetSystems())
        assert names == [
            "camera_frame_pose",
            "detector",
            "projection",
            "rgbd_sensor",
            "scene_graph",
        ]
        assert camera.GetSubsystemByName("projection")._lens is None  # a pinhole projection


def test_a_rendered_task_with_a_lens_converges(tmp_path):
    """Task 0 of the issue's lens suite (``vsdrake tasks random --n 1 --seed 17 --tag
    tag36h11:7:0.12 --focal-px 900 --distance-max 0.5 ... --distortion -0.28 0.09 0.001
    -0.0005``) on the camera scaled to 320 x 240 (f = 225 px, the same rays, the same lens):
    planned from rendered, detected and undistorted images, servoed on rendered raw images.
    (Measured: converged 0.34% of the distance and 0.17 deg off, 434 frames, 20 s of CPU.)"""
    from vsdrake.app.run import run_task
    from vsdrake.setup.config import RunConfig

    suite = _lens_suite(tmp_path, off_axis=False)
    task = suite.tasks[0]
    result = run_task(suite, task.name, RunConfig(camera="rendered")).to_json()
    distance = np.linalg.norm(task.X_OC_desired[:3, 3])
    assert result["status"] == "converged", result.get("message")
    # a small camera: its detection limits the pose to about a percent of the distance
    assert result["final_position_error_m"] <= 0.015 * distance, result
    assert result["final_rotation_error_deg"] <= 1.0, result
    if "detection_error_px_rms" in result:  # raw detected vs raw exact (camera_features)
        assert result["detection_error_px_rms"] <= 0.3, result


def _lens_suite(tmp_path, lens=True, off_axis=True):
    """One task of the issue's lens suite on the camera scaled to 320 x 240; with
    ``off_axis``, the tag 14-18 deg off the optical axis (where the lens moves it)."""
    import json

    from vsdrake.app.cli import main
    from vsdrake.tasks import load_tasks

    path = tmp_path / f"lens_{lens}_{off_axis}.json"
    args = [
        "tasks",
        "random",
        "--n",
        "1",
        "--seed",
        "17",
        "--tag",
        "tag36h11:7:0.12",
        "--focal-px",
        "900",
        "--distance-min",
        "0.35",
        "--distance-max",
        "0.5",
        "--cone-deg",
        "45",
        "--roll-deg",
        "180",
        "--pixel-size",
        "1",
        "--out",
        str(path),
    ]
    if off_axis:
        args[-2:-2] = ["--tilt-min-deg", "14", "--tilt-deg", "18"]
    if lens:
        args[-2:-2] = ["--distortion", *map(str, LENS[:4])]
    assert main(args) == 0
    data = json.loads(path.read_text())
    camera = data["camera"]
    camera["K"] = (0.25 * np.array(camera["K"]) * [[1], [1], [4]]).tolist()  # K[2, 2] stays 1
    camera["image_bounds"] = (0.25 * np.array(camera["image_bounds"])).tolist()
    path.write_text(json.dumps(data))
    return load_tasks(path)


def test_taught_images_are_detected_raw_and_undistorted_with_the_believed_lens(tmp_path):
    from vsdrake.setup.config import RunConfig
    from vsdrake.setup.prepare import measured_scenario
    from vsdrake.setup.rendered import render_measurements
    from vsdrake.setup.settings import controller_for
    from vsdrake.tasks.model import synthesize_views

    radius = {}
    for lens in (False, True):
        suite = _lens_suite(tmp_path, lens)
        task = suite.tasks[0]
        config = RunConfig(camera="rendered")
        scenario = measured_scenario(suite, task, config, controller_for(suite, task, config))
        spec = rc.RenderedCameraSpec.from_scenario(scenario, 1.0, tag=suite.tag)
        assert spec.has_lens == lens
        taught = render_measurements(scenario, spec, task.auxiliary_offset_C)
        views = synthesize_views(suite, task, scenario.K_true)  # exact pinhole images
        m = taught.measurements
        for got, exact in (
            (m.p_initial, views.initial),
            (m.p_desired, views.desired),
            (m.p_auxiliary, views.auxiliary),
        ):
            # undistorted (measured: <= 0.47 px); the raw corners are up to 5.7 px off
            assert np.linalg.norm(got - exact, axis=1).max() <= 0.6, (lens, got - exact)
            lensed = np.linalg.norm(distort_pixels(exact, K, LENS) - exact, axis=1).max()
            assert lensed > 2.0
        radius[lens] = m.feature_radius
    # a cell of the tag, in undistorted pixels: the barrel lens shrinks the raw one
    assert radius[True] >= radius[False] - 0.2
