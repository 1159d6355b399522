"""A task file's lens: ``camera.distortion``, or ``camera.camera_info`` naming a calibration
file relative to the task file; a lens that folds the image is refused, naming the key."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vsdrake.app.cli import main
from vsdrake.geometry import distortion as D
from vsdrake.tasks import load_tasks, save_tasks
from vsdrake.tasks.builtin import builtin_suite
from vsdrake.tasks.model import TaskFileError

ROS = """\
image_width: 1280
image_height: 960
camera_matrix: {rows: 3, cols: 3, data: [900, 0, 639.5, 0, 900, 479.5, 0, 0, 1]}
distortion_model: plumb_bob
distortion_coefficients: {rows: 1, cols: 5, data: [-0.28, 0.09, 0.001, -0.0005, 0]}
"""


def _file(tmp_path, camera, name="tasks.json"):
    d = json.loads(json.dumps(_base()))
    d["camera"] = camera
    path = tmp_path / name
    path.write_text(json.dumps(d))
    return path


def _base():
    from vsdrake.tasks import dump_tasks

    return dump_tasks(builtin_suite("roll"))


def test_distortion_key_round_trips(tmp_path):
    cam = dict(_base()["camera"], distortion=[-0.1, 0.01, 0.0, 0.0])
    suite = load_tasks(_file(tmp_path, cam))
    np.testing.assert_array_equal(suite.camera.distortion, [-0.1, 0.01, 0.0, 0.0, 0.0])
    again = load_tasks(save_tasks(suite, tmp_path / "again.json"))
    np.testing.assert_array_equal(again.camera.distortion, suite.camera.distortion)
    zero = load_tasks(_file(tmp_path, dict(cam, distortion=[0, 0, 0, 0, 0]), "z.json"))
    assert zero.camera.distortion is None  # no lens: a pinhole camera


def test_camera_info_is_read_relative_to_the_task_file(tmp_path):
    (tmp_path / "cal").mkdir()
    (tmp_path / "cal" / "cam.yaml").write_text(ROS)
    suite = load_tasks(_file(tmp_path, {"camera_info": "cal/cam.yaml", "noise_px": 0.5}))
    cam = suite.camera
    np.testing.assert_array_equal(cam.K, [[900, 0, 639.5], [0, 900, 479.5], [0, 0, 1]])
    np.testing.assert_array_equal(cam.image_bounds, [[-0.5, 1279.5], [-0.5, 959.5]])
    assert cam.pixel_size == 1.0 and cam.noise_px == 0.5
    np.testing.assert_array_equal(cam.distortion, [-0.28, 0.09, 0.001, -0.0005, 0.0])


@pytest.mark.parametrize("camera, message", [
    ({"camera_info": "missing.yaml"}, "camera: camera_info: .*missing.yaml"),
    ({"camera_info": "cam.yaml", "K": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "camera: .*K"),
    ({"camera_info": 3}, "camera: camera_info: expected a file name"),
])
def test_bad_camera_info_names_the_key(tmp_path, camera, message):
    (tmp_path / "cam.yaml").write_text(ROS)
    with pytest.raises(TaskFileError, match=message):
        load_tasks(_file(tmp_path, camera))


def test_a_lens_that_folds_the_image_is_refused(tmp_path):
    cam = dict(_base()["camera"], distortion=[-1.0, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(TaskFileError, match="camera: .*cannot undistort"):
        load_tasks(_file(tmp_path, cam))
    with pytest.raises(TaskFileError, match="camera: distortion: expected 4 or 5"):
        load_tasks(_file(tmp_path, dict(cam, distortion=[0.1, 0.2, 0.3])))


def test_random_views_are_inside_the_distorted_image(tmp_path):
    (tmp_path / "cam.yaml").write_text(ROS)
    out = tmp_path / "r.json"
    assert main(["tasks", "random", "--n", "30", "--seed", "4", "--camera-info",
                 str(tmp_path / "cam.yaml"), "--distance-min", "0.4", "--distance-max", "0.6",
                 "--cone-deg", "50", "--tilt-deg", "25", "--margin", "0.01",
                 "--out", str(out)]) == 0
    suite = load_tasks(out)
    from vsdrake.tasks.model import view_image

    cam = suite.camera
    lo = cam.image_bounds[:, 0] + 0.01 * cam.image_size
    hi = cam.image_bounds[:, 1] - 0.01 * cam.image_size
    for task in suite.tasks:
        for X in (task.X_OC_initial, task.X_OC_desired):
            raw = D.distort_pixels(view_image(cam.K, X, suite.points_O), cam.K, cam.distortion)
            assert np.all((raw >= lo) & (raw <= hi))


def test_distortion_error_needs_a_lens(tmp_path, capsys):
    path = tmp_path / "t.json"
    save_tasks(builtin_suite("roll"), path)
    code = main(["run", "--tasks", str(path), "--out", str(tmp_path / "r.json"),
                 "--distortion-error", "0.1", "-q"])
    assert code == 2
    assert "--distortion-error 0.1: the task file's cameras have no lens" in capsys.readouterr().err
    assert not (tmp_path / "r.json").exists()
