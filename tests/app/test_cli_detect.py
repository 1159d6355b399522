"""``vsdrake detect`` on photos of our own (synthetic, made here by vsdrake.vision.tag_photos,
independent of the Drake renderer): corners and undistorted normalised corners, exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from vsdrake.app.cli import main
from vsdrake.geometry.se3 import invert_pose, pose, rotation_x, rotation_z
from vsdrake.vision import apriltag as at
from vsdrake.vision import tag_photos as tp

K = np.array([[900.0, 0.0, 639.5], [0.0, 900.0, 479.5], [0.0, 0.0, 1.0]])
SIZE = (1280, 960)
LENS = [-0.28, 0.09, 0.0012, -0.0009, 0.0]
CAMERA_INFO = f"""\
image_width: 1280
image_height: 960
camera_matrix: {{rows: 3, cols: 3, data: {K.ravel().tolist()}}}
distortion_model: plumb_bob
distortion_coefficients: {{rows: 1, cols: 5, data: {LENS}}}
"""


def view(tilt, roll, distance=0.55, offset=(0.0, 0.0)):
    R = rotation_z(roll) @ rotation_x(tilt)
    return pose(R, -distance * R[:, 2] + [offset[0], offset[1], 0.0])


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    """Two pinhole photos (tags 3 and 12), one distorted photo (tag 7), as PNG files."""
    d = tmp_path_factory.mktemp("photos")
    made = {}
    for name, tag_id, X_OC, lens in (("a.png", 3, view(0.4, 2.5), None),
                                     ("b.png", 12, view(-0.3, -1.0, 0.7, (0.05, 0.0)), None),
                                     ("c.png", 7, view(0.5, 0.8, 0.45, (0.06, 0.04)), LENS)):
        ph = tp.render_tag_photo(at.tag_bitmap("tag36h11", tag_id) / 255.0, 0.12, X_OC, K, SIZE,
                                 lens, rng=np.random.default_rng(tag_id))
        Image.fromarray(ph.image).save(d / name)
        made[name] = (tag_id, ph)
    (d / "camera.yaml").write_text(CAMERA_INFO)
    (d / "broken.png").write_text("not an image")
    return d, made


def run(args):
    return main(["detect", *map(str, args)])


def test_detect_writes_corners_in_opencv_convention(photos, tmp_path, capsys):
    d, made = photos
    out = tmp_path / "det.json"
    assert run([d / "a.png", d / "b.png", "--family", "tag36h11", "--out", out]) == 0
    data = json.loads(out.read_text())
    assert data["family"] == "tag36h11" and data["camera_info"] is None
    assert "(0, 0)" in data["pixel_convention"]
    for entry, name in zip(data["images"], ("a.png", "b.png"), strict=True):
        tag_id, ph = made[name]
        assert entry["file"] == str(d / name)
        assert (entry["width"], entry["height"]) == SIZE
        (det,) = entry["detections"]
        assert det["family"] == "tag36h11" and det["id"] == tag_id
        assert "corners_normalized" not in det
        np.testing.assert_allclose(det["corners"], ph.corners_px, atol=0.3)
    assert "wrote 2 detection(s) in 2 image(s)" in capsys.readouterr().out


def test_camera_info_gives_undistorted_normalised_corners(photos, tmp_path):
    d, made = photos
    out = tmp_path / "det.json"
    assert run([d / "c.png", "--family", "tag36h11", "--camera-info", d / "camera.yaml",
                "--out", out]) == 0
    (det,) = json.loads(out.read_text())["images"][0]["detections"]
    _, ph = made["c.png"]
    np.testing.assert_allclose(det["corners"], ph.corners_px, atol=0.3)
    X_CO = invert_pose(ph.X_OC)
    p_C = tp.tag_corners_O(0.12) @ X_CO[:3, :3].T + X_CO[:3, 3]
    np.testing.assert_allclose(det["corners_normalized"], p_C[:, :2] / p_C[:, 2:],
                               atol=0.3 / 900)


def test_unreadable_image_exit_1_and_the_others_are_written(photos, tmp_path, capsys):
    d, _ = photos
    out = tmp_path / "det.json"
    code = run([d / "a.png", d / "broken.png", d / "missing.png", "--family", "tag36h11",
                "--out", out])
    assert code == 1
    images = json.loads(out.read_text())["images"]
    assert len(images[0]["detections"]) == 1
    assert "cannot read" in images[1]["error"] and "cannot read" in images[2]["error"]
    err = capsys.readouterr().err
    assert "broken.png" in err and "missing.png" in err


def test_image_of_another_size_than_the_camera_info(photos, tmp_path):
    d, _ = photos
    small = tmp_path / "small.png"
    Image.fromarray(np.full((480, 640), 200, np.uint8)).save(small)
    out = tmp_path / "det.json"
    assert run([small, "--family", "tag36h11", "--camera-info", d / "camera.yaml",
                "--out", out]) == 1
    assert "640x480" in json.loads(out.read_text())["images"][0]["error"]


@pytest.mark.parametrize("extra, message", [
    (["--family", "tag99h1"], "--family: unknown"),
    (["--family", "tag36h11", "--decimate", "0.5"], "--decimate"),
    (["--family", "tag36h11", "--camera-info", "NOFILE"], "NOFILE: cannot read"),
    (["--family", "tag36h11", "--camera-info", "BADINFO"], "camera_matrix: missing"),
])
def test_bad_options_exit_2_and_write_nothing(photos, tmp_path, capsys, extra, message):
    d, _ = photos
    (tmp_path / "bad.yaml").write_text("image_width: 1280\nimage_height: 960\n")
    extra = [str(tmp_path / "nofile.yaml") if a == "NOFILE" else
             str(tmp_path / "bad.yaml") if a == "BADINFO" else a for a in extra]
    out = tmp_path / "det.json"
    assert run([d / "a.png", *extra, "--out", out]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert message.replace("NOFILE", "nofile.yaml") in err.replace(str(tmp_path) + "/", "")


def test_out_must_not_be_an_input_or_a_directory(photos, tmp_path):
    d, _ = photos
    assert run([d / "a.png", "--family", "tag36h11", "--out", tmp_path]) == 2
    assert run([d / "a.png", "--family", "tag36h11", "--out", d / "a.png"]) == 2


def test_colour_and_16_bit_photos(photos, tmp_path):
    from vsdrake.app.detect import read_image

    d, _ = photos
    grey = np.asarray(Image.open(d / "a.png"))
    Image.fromarray(np.stack([grey] * 3, axis=-1)).save(tmp_path / "rgb.png")
    Image.fromarray(grey.astype(np.uint16) * 257).save(tmp_path / "deep.png")
    np.testing.assert_array_equal(read_image(str(tmp_path / "rgb.png")), grey)
    np.testing.assert_array_equal(read_image(str(tmp_path / "deep.png")), grey)


def test_detect_help_states_its_own_exit_codes(capsys):
    """``vsdrake detect -h`` ends with what its exit codes mean for photos, not the task
    commands' ("every task ran without error")."""
    with pytest.raises(SystemExit):
        main(["detect", "-h"])
    text = " ".join(capsys.readouterr().out.split())
    assert "exit codes: 0 every photo was read" in text
    assert "1 some image could not be read" in text and "2 bad options" in text
    assert "every task ran" not in text
