"""A camera with a lens: CameraProjection measures the distorted image, FeatureUndistortion
gives the controller back the pinhole image with the believed calibration."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from vsdrake.geometry import distortion as D
from vsdrake.geometry.projection import camera_image
from vsdrake.systems.camera import CameraProjection
from vsdrake.systems.undistortion import FeatureUndistortion

K = np.array([[900.0, 0.0, 639.5], [0.0, 900.0, 479.5], [0.0, 0.0, 1.0]])
BOUNDS = np.array([[-0.5, 1279.5], [-0.5, 959.5]])
LENS = np.array([-0.28, 0.09, 0.001, -0.0005, 0.0])
P_O = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])


def _eval(camera, X_WC):
    ctx = camera.CreateDefaultContext()
    camera.GetInputPort("X_WC").FixValue(ctx, RigidTransform(X_WC))
    out = {p: camera.GetOutputPort(p).Eval(ctx).copy() for p in ("features", "visible", "depth")}
    return ctx, out


def _pose(x, y, z, rpy=(0.0, 0.0, 0.0)):
    return RigidTransform(RollPitchYaw(*rpy), [x, y, z]).GetAsMatrix4()


def test_features_are_the_distorted_projection():
    X_WC = _pose(0.05, -0.02, -0.6, (0.1, -0.2, 0.3))
    _, out = _eval(CameraProjection(K, P_O, np.eye(4), BOUNDS, distortion=LENS), X_WC)
    _, pin = _eval(CameraProjection(K, P_O, np.eye(4), BOUNDS), X_WC)
    expected = D.distort_pixels(pin["features"].reshape(-1, 2), K, LENS)
    np.testing.assert_allclose(out["features"].reshape(-1, 2), expected, atol=1e-9)
    assert np.abs(out["features"] - pin["features"]).max() > 5.0  # the lens matters here
    np.testing.assert_array_equal(out["depth"], pin["depth"])


def test_visibility_is_on_the_sensor():
    # barrel distortion pulls a point just outside the pinhole image onto the sensor
    x_n = (1279.5 + 40.0 - 639.5) / 900.0
    P = np.array([[x_n, 0.0, 1.0], [0.0, 0.0, 1.0], [0.1, 0.1, 1.0], [-0.1, 0.1, 1.0]])
    _, out = _eval(CameraProjection(K, P, np.eye(4), BOUNDS, distortion=LENS), np.eye(4))
    _, pin = _eval(CameraProjection(K, P, np.eye(4), BOUNDS), np.eye(4))
    assert pin["visible"][0] == 0.0 and out["visible"][0] == 1.0


def test_a_point_past_the_widest_ray_is_not_visible():
    lens = np.array([-0.28, 0.0, 0.0, 0.0, 0.0])  # folds back: r = 1.8 images near the centre
    bounds = np.array([[319.5, 959.5], [239.5, 719.5]])  # a 640 x 480 image: no fold in it
    P = np.array([[1.8, 0.0, 1.0], [0.0, 0.0, 1.0], [0.1, 0.1, 1.0], [-0.1, 0.1, 1.0]])
    _, out = _eval(CameraProjection(K, P, np.eye(4), bounds, distortion=lens), np.eye(4))
    u = out["features"][0]
    assert bounds[0, 0] < u < bounds[0, 1]  # the polynomial puts it in the image...
    assert out["visible"][0] == 0.0  # ...but no ray that far reaches the sensor


def test_a_batch_of_cameras_matches_each_camera():
    rng = np.random.default_rng(2)
    poses = [_pose(*rng.uniform(-0.05, 0.05, 2), -rng.uniform(0.5, 0.9),
                   rng.uniform(-0.3, 0.3, 3)) for _ in range(3)]
    lenses = np.stack([LENS, np.zeros(5), LENS * 0.5])
    batch = CameraProjection(np.stack([K] * 3), P_O, np.stack([np.eye(4)] * 3),
                             np.stack([BOUNDS] * 3), distortion=lenses)
    ctx = batch.CreateDefaultContext()
    x = np.concatenate([np.r_[RigidTransform(X).rotation().ToQuaternion().wxyz(), X[:3, 3]]
                        for X in poses])
    batch.GetInputPort("X_WC_vector").FixValue(ctx, x)
    features = batch.GetOutputPort("features").Eval(ctx).reshape(3, -1)
    for m, X in enumerate(poses):
        one = CameraProjection(K, P_O, np.eye(4), BOUNDS,
                               distortion=lenses[m] if lenses[m].any() else None)
        np.testing.assert_allclose(features[m], _eval(one, X)[1]["features"], atol=1e-9)


def test_undistortion_with_the_true_lens_gives_back_the_pinhole_image():
    X_WC = _pose(0.02, 0.03, -0.5, (0.2, 0.1, 2.5))
    _, out = _eval(CameraProjection(K, P_O, np.eye(4), BOUNDS, distortion=LENS), X_WC)
    undo = FeatureUndistortion(K, LENS, 4)
    ctx = undo.CreateDefaultContext()
    undo.GetInputPort("features").FixValue(ctx, out["features"])
    p_C = (np.linalg.inv(X_WC) @ np.c_[P_O, np.ones(4)].T).T[:, :3]
    np.testing.assert_allclose(undo.GetOutputPort("features").Eval(ctx).reshape(-1, 2),
                               camera_image(K, p_C), atol=1e-7)


def test_undistortion_passes_a_pinhole_task_through_and_checks_sizes():
    undo = FeatureUndistortion(np.stack([K, K]), np.stack([np.zeros(5), LENS]), 4)
    ctx = undo.CreateDefaultContext()
    p = np.random.default_rng(0).uniform(100, 800, 16)
    undo.GetInputPort("features").FixValue(ctx, p)
    out = undo.GetOutputPort("features").Eval(ctx)
    np.testing.assert_array_equal(out[:8], p[:8])
    np.testing.assert_allclose(out[8:].reshape(-1, 2),
                               D.undistort_pixels(p[8:].reshape(-1, 2), K, LENS))
    with pytest.raises(ValueError, match="K is given for 2 tasks, the distortion for 1"):
        FeatureUndistortion(np.stack([K, K]), LENS, 4)
