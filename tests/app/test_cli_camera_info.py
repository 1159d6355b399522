"""``--camera-info FILE`` on ``vsdrake run`` and ``vsdrake sweep``: the calibration file's
camera replaces the task file's, exactly as a task file naming the same file would."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vsdrake.app.cli import main
from vsdrake.app.cli_tools import with_camera_info
from vsdrake.app.options import OptionError
from vsdrake.tasks import load_tasks, save_tasks
from vsdrake.tasks.files import dump_tasks
from vsdrake.tasks.suites import random_suite

ROS = """\
image_width: {w}
image_height: {h}
camera_matrix:
  rows: 3
  cols: 3
  data: [900, 0, {cx}, 0, 900, {cy}, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.05, 0.01, 0.0005, -0.0003, 0]
"""


def run_with_camera_info(tasks, camera_info, out) -> int:
    """``vsdrake run --tasks TASKS --camera-info FILE --out OUT --workers 0``'s exit code."""
    args = ["run", "--tasks", str(tasks), "--camera-info", str(camera_info), "--out", str(out)]
    return main([*args, "--workers", "0"])


def _calibration(path, w=1280, h=960):
    path.write_text(ROS.format(w=w, h=h, cx=(w - 1) / 2, cy=(h - 1) / 2))
    return path


def _files(tmp_path, n=3):
    """A task file of the default camera with noise_px 0.5, and the same tasks with the
    camera given as ``{camera_info: cam.yaml, noise_px: 0.5}``."""
    from dataclasses import replace

    suite = random_suite(n, seed=5, distance_m=(0.6, 1.2), margin_fraction=0.15)
    suite = replace(suite, camera=replace(suite.camera, pixel_size=1.0, noise_px=0.5))
    plain = tmp_path / "tasks.json"
    save_tasks(suite, plain)
    cam = _calibration(tmp_path / "cam.yaml")
    data = dump_tasks(suite)
    data["camera"] = {"camera_info": "cam.yaml", "noise_px": 0.5}
    named = tmp_path / "named.json"
    named.write_text(json.dumps(data))
    return plain, named, cam


def _results(path):
    out = json.loads(path.read_text())["results"]
    for r in out:
        r.pop("wall_time_s", None)
    return out


def test_the_option_gives_the_suite_of_a_file_naming_the_calibration(tmp_path):
    plain, named, cam = _files(tmp_path)
    suite = with_camera_info(load_tasks(plain), cam)
    assert suite == load_tasks(named)
    assert suite.camera.noise_px == 0.5  # the task file's noise is kept
    np.testing.assert_array_equal(suite.camera.K[0, 0], 900.0)
    assert suite.camera.distortion is not None


def test_run_with_the_option_equals_a_run_of_the_file_naming_it(tmp_path):
    plain, named, cam = _files(tmp_path, n=2)
    common = ["--workers", "0", "-q", "--settle-time", "1", "--max-time", "12"]
    a, b, c = (tmp_path / f"{x}.json" for x in "abc")
    assert (
        main(["run", "--tasks", str(plain), "--camera-info", str(cam), "--out", str(a), *common])
        == 0
    )
    assert main(["run", "--tasks", str(named), "--out", str(b), *common]) == 0
    assert main(["run", "--tasks", str(plain), "--out", str(c), *common]) == 0
    ra, rb, rc = _results(a), _results(b), _results(c)
    assert ra == rb
    assert ra != rc  # the option did change the camera
    assert all(r["converged"] for r in ra)


@pytest.mark.parametrize(
    "text, words",
    [
        ("image_width: 1280\n", "image_height"),
        ("not: [a, calibration", "cam.yaml"),
    ],
)
def test_a_bad_file_is_refused_and_nothing_is_written(tmp_path, capsys, text, words):
    plain, _, cam = _files(tmp_path, n=1)
    cam.write_text(text)
    out = tmp_path / "out" / "r.json"
    assert run_with_camera_info(plain, cam, out) == 2
    err = capsys.readouterr().err
    assert "--camera-info" in err and words in err
    assert not (tmp_path / "out").exists()
    missing = tmp_path / "none.yaml"
    assert run_with_camera_info(plain, missing, out) == 2
    assert "none.yaml" in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_tasks_that_do_not_fit_the_files_image_are_refused(tmp_path, capsys):
    plain, _, _ = _files(tmp_path, n=2)
    small = _calibration(tmp_path / "small.yaml", w=320, h=240)
    out = tmp_path / "out" / "r.json"
    assert run_with_camera_info(plain, small, out) == 2
    err = capsys.readouterr().err
    assert "--camera-info" in err and "320x240" in err and "outside the image bounds" in err
    assert not (tmp_path / "out").exists()
    with pytest.raises(OptionError, match="320x240"):
        with_camera_info(load_tasks(plain), small)
    # --on-leave-image continue treats the sensor as unbounded: not refused
    assert with_camera_info(load_tasks(plain), small, check_image=False).camera.image_size[0] == 320


def test_sweep_takes_the_option_and_refuses_a_bad_file(tmp_path, capsys):
    plain, _, _ = _files(tmp_path, n=1)
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_width: 1280\n")
    small = _calibration(tmp_path / "small.yaml", w=320, h=240)
    out = tmp_path / "sweep"
    for info, said in ((bad, "--camera-info"), (small, "320x240")):
        args = ["sweep", "--tasks", str(plain), "--camera-info", str(info), "--out", str(out),
                "--noise-px", "0", "--methods", "planned", "--workers", "0"]
        assert main(args) == 2
        assert said in capsys.readouterr().err and not out.exists()
