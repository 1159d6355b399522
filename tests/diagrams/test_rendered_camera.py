"""The rendered camera: Drake RgbdSensor images of the target board, detected discs against
the exact projection, lost discs reported, closed loops on the free-flying camera and the arm."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import vsdrake.diagrams.rendered_camera as rc
from pydrake.geometry import Box, GeometryInstance, PerceptionProperties, RenderLabel, Rgba
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder
from vsdrake.diagrams.target_geometry import add_target_geometry, board_layout

from vsdrake.geometry.projection import points_in_camera, project
from vsdrake.geometry.se3 import invert_pose, pose
from vsdrake.sim.run_options import RunOptions
from vsdrake.tasks.model import CameraModel
from vsdrake.tasks.suites import random_suite, square_target
from vsdrake.vision.discs import detect_discs, disc_colours

#: A 2 s settle window (default 8 s) under the detection noise: shorter closed-loop tests.
QUICK = RunOptions(settle_window_s=2.0)
K800 = np.array([[800.0, 0.0, 400.0], [0.0, 800.0, 400.0], [0.0, 0.0, 1.0]])
B800 = np.array([[0.0, 800.0], [0.0, 800.0]])


pytestmark = pytest.mark.usefixtures("can_render")  # tests/conftest.py


def _errors(spec, poses, found):
    exact = [project(spec.K, points_in_camera(invert_pose(spec.X_WO) @ X, spec.points_O))
             for X in poses]
    return np.array([np.linalg.norm(f - e, axis=1) for f, e in zip(found, exact, strict=True)])


def test_detection_matches_exact_projection_over_seeded_poses():
    camera = CameraModel(K=K800, image_bounds=B800, pixel_size=1.0)
    suite = random_suite(25, 11, camera=camera)  # distances 0.5-3 m, rolls to 180 deg
    X_WO = pose(np.eye(3), np.array([0.3, -0.2, 1.0]))
    poses = [X_WO @ X for t in suite.tasks for X in (t.X_OC_initial, t.X_OC_desired)]
    spec = rc.RenderedCameraSpec(K800, B800, 1.0, suite.points_O, X_WO)
    out = rc.render_and_detect(spec, poses)
    assert all(v.all() for _, v, _ in out)
    err = _errors(spec, poses, [f for f, _, _ in out])
    rms, worst = np.sqrt(np.mean(err**2)), err.max()
    assert rms <= 0.1 and worst <= 0.3, (rms, worst)
    # the perspective-bias correction is what gets there: without it, clearly worse
    raw = [detect_discs(img, disc_colours(4))[0] for _, _, img in out]
    raw_err = _errors(spec, poses, raw)
    assert np.sqrt(np.mean(raw_err**2)) > 1.3 * rms


def _sensor_scene(spec, occluder=None):
    """A rendered camera posed by FixValue, with an optional grey occluder box (X_WB, size)."""
    from pydrake.geometry import GeometryFrame, SceneGraph

    from vsdrake.systems.detector import DiscDetector
    from vsdrake.systems.scene_pose import FramePoseFromTransform

    builder = DiagramBuilder()
    sg = builder.AddSystem(SceneGraph())
    rc.add_renderer(sg)
    add_target_geometry(sg, spec.points_O, spec.X_WO)
    if occluder is not None:
        src = sg.RegisterSource("occluder")
        gi = GeometryInstance(RigidTransform(occluder[0]), Box(*occluder[1]), "occluder")
        props = PerceptionProperties()
        props.AddProperty("phong", "diffuse", Rgba(0.5, 0.5, 0.5, 1.0))
        props.AddProperty("label", "id", RenderLabel(200))
        gi.set_perception_properties(props)
        sg.RegisterAnchoredGeometry(src, gi)
    src = sg.RegisterSource("camera")
    frame = sg.RegisterFrame(src, GeometryFrame("camera"))
    mover = builder.AddSystem(FramePoseFromTransform(frame))
    builder.Connect(mover.get_output_port(), sg.get_source_pose_port(src))
    sensor = builder.AddSystem(rc.make_rgbd_sensor(frame, RigidTransform(), spec))
    builder.Connect(sg.get_query_output_port(), sensor.query_object_input_port())
    radius, _, _ = board_layout(spec.points_O)
    det = builder.AddSystem(DiscDetector(disc_colours(4), spec.image_bounds, spec.pixel_size,
                                         centres_O=spec.points_O[:, :2], radius_O=radius))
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


def test_occluded_and_border_discs_are_not_visible():
    P = square_target(0.2)
    spec = rc.RenderedCameraSpec(K800, B800, 1.0, P, np.eye(4))
    X_WC = pose(np.eye(3), np.array([0.0, 0.0, -1.0]))
    # a grey box 5 cm in front of the board covering half of disc 0 (at x = y = +0.1 m)
    diagram, ctx = _sensor_scene(spec, (pose(np.eye(3), [0.1 + 0.05, 0.1, -0.05]),
                                        (0.1, 0.1, 0.01)))
    f, v = _look(diagram, ctx, X_WC)
    assert v.tolist() == [False, True, True, True]
    exact = project(K800, points_in_camera(X_WC, P))  # X_WO = I: X_OC = X_WC
    assert np.max(np.linalg.norm(f[1:] - exact[1:], axis=1)) < 0.3
    # slide the camera until disc 1 (x = -0.1) straddles the left border: u = 0
    diagram, ctx = _sensor_scene(spec)
    shift = 0.1 + 0.5 * 1.0 * 1.0  # (u - cx) / f * Z: -400 / 800 * 1 m
    f, v = _look(diagram, ctx, pose(np.eye(3), np.array([shift - 0.1 - 0.0, 0.0, -1.0])))
    assert not v[1] and not v[2] and v[0] and v[3]


def test_unrenderable_machine_gets_a_clear_message(monkeypatch):
    monkeypatch.setattr(rc, "_RENDER_CHECK", [])

    def broken(scene_graph):
        raise RuntimeError("EGL: no display")

    monkeypatch.setattr(rc, "add_renderer", broken)
    with pytest.raises(rc.RenderUnavailableError, match="--camera pinhole"):
        rc.check_rendering()
    with pytest.raises(rc.RenderUnavailableError, match="EGL: no display"):
        rc.check_rendering()  # checked once, the answer remembered


def _with_pixel_size(suite, pixel_size, scale=1.0):
    """The suite with its cameras given a pixel size (and K, bounds scaled: fewer pixels)."""
    def cam(c):
        if c is None:
            return None
        S = np.diag([scale, scale, 1.0])
        return dataclasses.replace(c, K=S @ c.K, image_bounds=scale * c.image_bounds,
                                   pixel_size=pixel_size)
    return dataclasses.replace(suite, camera=cam(suite.camera),
                               tasks=tuple(dataclasses.replace(t, camera=cam(t.camera))
                                           for t in suite.tasks))


def test_roll_180_closed_loop_with_the_rendered_camera(tmp_path):
    from vsdrake.app.outputs import RunOutputs
    from vsdrake.app.run import run_task
    from vsdrake.setup.config import RunConfig
    from vsdrake.tasks.builtin import builtin_suite

    suite = _with_pixel_size(builtin_suite("roll"), 1.25e-5)  # 800 x 800 px
    result = run_task(suite, "roll_180", RunConfig(camera="rendered", options=QUICK),
                      RunOutputs(save_frames=str(tmp_path), frame_every=50)).to_json()
    assert result["status"] == "converged", result.get("message")
    assert result["detection_error_px_rms"] <= 0.1
    assert result["rendered_frames"] <= result["control_steps"] + 1  # one image per frame
    assert len(list(tmp_path.glob("roll_180_planned/frame_*.png"))) >= 4


def test_arm_closed_loop_with_the_rendered_camera():
    from vsdrake.app.run import run_task
    from vsdrake.setup.config import RunConfig
    from vsdrake.tasks.builtin import builtin_suite

    # the arm suite's 1280 x 960 camera at half the resolution (same views, 4x fewer pixels);
    # only the task used (another carries a metric camera, for which 1 px would be the image)
    arm = builtin_suite("arm")
    arm = dataclasses.replace(arm, tasks=(arm.task("arm_lateral_shift"),))
    suite = _with_pixel_size(arm, 1.0, scale=0.5)
    task = suite.task("arm_lateral_shift")
    config = RunConfig(camera="rendered", plant="arm", options=QUICK)
    result = run_task(suite, task, config).to_json()
    # detected images: the goal is reached to the detection's precision (0.5% of the
    # distance, 0.5 deg; the noise-free 1 mm / 0.1 deg of "converged" is finer than that)
    distance = np.linalg.norm(task.X_OC_desired[:3, 3] - suite.points_O.mean(axis=0))
    assert result["status"] in ("converged", "not_converged"), result.get("message")
    assert result["final_position_error_m"] <= 0.005 * distance
    assert result["final_rotation_error_deg"] <= 0.5
    assert result["detection_error_px_rms"] <= 0.15


def test_cli_refuses_a_camera_without_pixel_size(tmp_path, capsys):
    from vsdrake.app.cli import main
    from vsdrake.tasks import save_tasks
    from vsdrake.tasks.builtin import builtin_suite

    save_tasks(builtin_suite("roll"), tmp_path / "roll.json")  # no pixel_size
    code = main(["run", "--tasks", str(tmp_path / "roll.json"), "--camera", "rendered",
                 "--out", str(tmp_path / "r.json"), "--workers", "0"])
    assert code == 2
    err = capsys.readouterr().err
    assert "task 'roll_090': camera.pixel_size is needed by --camera rendered" in err
    code = main(["run", "--tasks", str(tmp_path / "roll.json"), "--save-frames", str(tmp_path),
                 "--out", str(tmp_path / "r.json"), "--workers", "0"])
    assert code == 2 and "--save-frames needs --camera rendered" in capsys.readouterr().err


def test_plans_keep_the_discs_whole_inside_the_image():
    """A close approach (the camera ends 4x nearer, 156 deg of rotation): the discs grow to
    tens of pixels, and a path that keeps only their centres 32 px inside lost one to the
    detector at t = 3.7 s (`target_lost`). The plan's margin now covers the largest disc
    radius seen in the initial and desired images (x 1.5), and the run converges in view."""
    import importlib.util
    from pathlib import Path

    from vsdrake.app.run import run_task
    from vsdrake.setup.config import RunConfig

    path = Path(__file__).resolve().parents[2] / "examples" / "rendered_camera_suite.py"
    spec = importlib.util.spec_from_file_location("rendered_camera_suite", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    suite = module.rendered_camera_suite(seed=31)
    config = RunConfig(camera="rendered", options=QUICK)
    result = run_task(suite, "random_s31_0001", config).to_json()
    assert result["status"] == "converged", result.get("message")
    assert not result["left_image"] and result["final_position_error_rel"] < 5e-3


def test_detected_disc_radius_matches_the_geometry():
    """detect_discs_and_radii: a fronto-parallel disc of radius r at depth Z has the image
    radius f r / Z (within a pixel's share of anti-aliasing)."""
    from vsdrake.vision.discs import detect_discs_and_radii

    P = square_target(0.2)
    spec = rc.RenderedCameraSpec(K800, B800, 1.0, P, np.eye(4))
    Z = 0.8
    (_, v, img), = rc.render_and_detect(spec, [pose(np.eye(3), [0.0, 0.0, -Z])])
    _, visible, _, radii = detect_discs_and_radii(img, disc_colours(4))
    assert visible.all() and v.all()
    expected = 800.0 * board_layout(P)[0] / Z
    np.testing.assert_allclose(radii, expected, rtol=0.03)
