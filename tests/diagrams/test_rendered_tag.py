"""The rendered camera with an AprilTag target: a textured tag on a white board, its corners
detected against the exact projection, in the printed order under any roll; a wrong id, two
tags of the id, a hidden corner and a tag cut by the image border are not visible; a closed
loop converges."""

from __future__ import annotations

import numpy as np
import pytest
import vsdrake.diagrams.rendered_camera as rc
from pydrake.geometry import (
    Box,
    GeometryFrame,
    GeometryInstance,
    PerceptionProperties,
    RenderLabel,
    Rgba,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder
from vsdrake.diagrams.target_geometry import add_tag_geometry

from vsdrake.geometry.projection import points_in_camera, project
from vsdrake.geometry.se3 import invert_pose, pose
from vsdrake.systems.detector import TagDetector
from vsdrake.systems.scene_pose import FramePoseFromTransform
from vsdrake.tasks.suites import look_at_view_pose
from vsdrake.tasks.target import AprilTagTarget

TAG = AprilTagTarget("tag36h11", 7, 0.12)
K = np.array([[900.0, 0.0, 640.0], [0.0, 900.0, 480.0], [0.0, 0.0, 1.0]])
BOUNDS = np.array([[0.0, 1280.0], [0.0, 960.0]])
X_WO = pose(np.eye(3), np.array([0.2, -0.1, 1.0]))


pytestmark = pytest.mark.usefixtures("can_render")  # tests/conftest.py


def _spec(tag=TAG):
    return rc.RenderedCameraSpec(K, BOUNDS, 1.0, tag.points_O(), X_WO, tag=tag)


def _exact(X_WC):
    return project(K, points_in_camera(invert_pose(X_WO) @ X_WC, TAG.points_O()))


def _suite_poses(n, seed):
    """Views of the issue's suite: 0.35-0.9 m, a 45 deg cone, rolls to +-180 deg."""
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(n):
        d = rng.uniform(0.35, 0.9)
        angle = np.arccos(rng.uniform(np.cos(np.radians(45.0)), 1.0))
        X_OC = look_at_view_pose(
            np.zeros(3),
            d,
            angle,
            rng.uniform(0, 2 * np.pi),
            rng.uniform(-np.pi, np.pi),
            np.radians(rng.uniform(0, 10)),
            rng.uniform(0, 2 * np.pi),
        )
        poses.append(X_WO @ X_OC)
    return poses


def test_rendered_tag_corners_match_the_exact_projection():
    poses = _suite_poses(10, 3)
    out = rc.render_and_detect(_spec(), poses)
    assert all(v.all() for _, v, _ in out)
    err = np.array(
        [np.linalg.norm(f - _exact(X), axis=1) for X, (f, _, _) in zip(poses, out, strict=True)]
    )
    # OpenCV's pixel centres vs the rendered image's: a half-pixel slip would be 0.7 px
    assert np.median(err) <= 0.1 and np.percentile(err, 95) <= 0.25, err


def test_a_180_degree_roll_keeps_the_printed_corner_order():
    R_roll = np.diag([-1.0, -1.0, 1.0])  # 180 deg about the optical axis
    upright = X_WO @ pose(np.eye(3), np.array([0.0, 0.0, -0.5]))
    rolled = upright @ pose(R_roll, np.zeros(3))
    (f0, v0, _), (f1, v1, _) = rc.render_and_detect(_spec(), [upright, rolled])
    assert v0.all() and v1.all()
    # upright, the printed top-left corner is up and left in the image; rolled, down right
    assert f0[0, 0] < f0[2, 0] and f0[0, 1] < f0[2, 1]
    assert f1[0, 0] > f1[2, 0] and f1[0, 1] > f1[2, 1]
    for X, f in ((upright, f0), (rolled, f1)):
        np.testing.assert_allclose(f, _exact(X), atol=0.3)


def test_a_wrong_id_is_not_visible():
    X_WC = X_WO @ pose(np.eye(3), np.array([0.0, 0.0, -0.5]))
    # the scene shows tag 7, the detector looks for tag 8
    spec = _spec()
    scene, ctx = _scene([spec.tag], detector_tag=AprilTagTarget("tag36h11", 8, 0.12))
    f, v = _look(scene, ctx, X_WC)
    assert not v.any() and np.isnan(f).all()


def test_two_tags_of_the_id_are_not_visible():
    X_WC = X_WO @ pose(np.eye(3), np.array([0.1, 0.0, -0.6]))
    scene, ctx = _scene([TAG, TAG], offsets=[np.zeros(3), np.array([0.2, 0.0, 0.0])])
    f, v = _look(scene, ctx, X_WC)
    assert not v.any() and np.isnan(f).all()
    one, ctx1 = _scene([TAG])
    assert _look(one, ctx1, X_WC)[1].all()


def test_a_tag_cut_by_the_image_border_is_not_visible():
    # the camera slides right until the tag's left corners leave the image (u < 0)
    Z = 0.5
    shift = (640.0 / 900.0) * Z  # the optical axis this far right puts u = 0 at x = 0
    out = rc.render_and_detect(
        _spec(),
        [
            X_WO @ pose(np.eye(3), np.array([s, 0.0, -Z]))
            for s in (shift - 0.08, shift - 0.02, shift + 0.03)
        ],
    )
    assert [bool(v.all()) for _, v, _ in out] == [True, False, False]
    assert not any(v.any() for _, v, _ in out[1:])


def test_a_tag_with_a_hidden_corner_is_not_visible():
    X_WC = X_WO @ pose(np.eye(3), np.array([0.01, 0.02, -0.5]))
    # a grey plate 5 cm in front of the tag, over its top-right corner (x = 0.06, y = -0.06)
    scene, ctx = _scene([TAG], occluder=(X_WO @ pose(np.eye(3), [0.06, -0.06, -0.05]), 0.03))
    f, v = _look(scene, ctx, X_WC)
    assert not v.any() and np.isnan(f).all()


def _scene(tags, offsets=None, detector_tag=None, occluder=None):
    """Tags rendered at X_WO (+ offsets in O), an optional grey square plate (X_WB, side), and
    a TagDetector without region of interest."""
    builder = DiagramBuilder()
    sg = builder.AddSystem(SceneGraph())
    rc.add_renderer(sg)
    if occluder is not None:
        src = sg.RegisterSource("occluder")
        plate = GeometryInstance(
            RigidTransform(occluder[0]), Box(occluder[1], occluder[1], 0.005), "occluder"
        )
        props = PerceptionProperties()
        props.AddProperty("phong", "diffuse", Rgba(0.5, 0.5, 0.5, 1.0))
        props.AddProperty("label", "id", RenderLabel(200))
        plate.set_perception_properties(props)
        sg.RegisterAnchoredGeometry(src, plate)
    offsets = offsets or [np.zeros(3)] * len(tags)
    for k, (tag, off) in enumerate(zip(tags, offsets, strict=True)):
        add_tag_geometry(
            sg, tag, X_WO @ pose(np.eye(3), off), board_size_m=0.19, source_name=f"tag{k}"
        )
    src = sg.RegisterSource("camera")
    frame = sg.RegisterFrame(src, GeometryFrame("camera"))
    mover = builder.AddSystem(FramePoseFromTransform(frame))
    builder.Connect(mover.get_output_port(), sg.get_source_pose_port(src))
    sensor = builder.AddSystem(rc.make_rgbd_sensor(frame, RigidTransform(), _spec()))
    builder.Connect(sg.get_query_output_port(), sensor.query_object_input_port())
    want = detector_tag or tags[0]
    det = builder.AddSystem(TagDetector(want.family, want.id, BOUNDS, 1.0, roi_margin=None))
    builder.Connect(sensor.color_image_output_port(), det.GetInputPort("color_image"))
    builder.ExportInput(mover.get_input_port(), "X_WC")
    builder.ExportOutput(det.GetOutputPort("features"), "features")
    builder.ExportOutput(det.GetOutputPort("visible"), "visible")
    diagram = builder.Build()
    return diagram, diagram.CreateDefaultContext()


def _look(diagram, context, X_WC):
    diagram.GetInputPort("X_WC").FixValue(context, RigidTransform(X_WC))
    f = diagram.GetOutputPort("features").Eval(context).reshape(-1, 2)
    return f, diagram.GetOutputPort("visible").Eval(context) > 0.5


def test_rendered_tag_task_converges(tmp_path):
    """Task 0 of the issue's suite (``vsdrake tasks random --n 24 --seed 17 --tag
    tag36h11:7:0.12 --focal-px 900 --distance-min 0.35 --distance-max 0.9 --cone-deg 45
    --pixel-size 1``), with the run's defaults but a 2 s settle window (default 8 s, as the
    closed loops of test_rendered_camera.py): every frame is a 1280 x 960 software render
    (py-spy: two thirds of this test), and the window only confirms the settled error that
    the tolerances below check. (At half the resolution, 640 x 480 with f = 450 px, a
    0.7 -> 0.45 m task stopped settled 1.3-1.7% of the distance off: the detection limits
    the pose to about twice the angular precision.)"""
    from vsdrake.app.cli import main
    from vsdrake.app.run import run_task
    from vsdrake.setup.config import RunConfig
    from vsdrake.sim.run_options import RunOptions
    from vsdrake.tasks import load_tasks

    path = tmp_path / "tag.json"
    assert (
        main(
            [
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
                "0.9",
                "--cone-deg",
                "45",
                "--pixel-size",
                "1",
                "--out",
                str(path),
            ]
        )
        == 0
    )
    suite = load_tasks(path)
    task = suite.tasks[0]
    config = RunConfig(camera="rendered", options=RunOptions(settle_window_s=2.0))
    result = run_task(suite, task.name, config).to_json()
    distance = np.linalg.norm(task.X_OC_desired[:3, 3])
    assert result["status"] == "converged", result.get("message")
    assert result["final_position_error_m"] <= 0.005 * distance, result
    assert result["final_rotation_error_deg"] <= 0.5, result
    assert result["detection_error_px_rms"] <= 0.15
