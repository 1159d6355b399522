"""The closed loop through a lens: the camera measures the distorted image, the estimation
side undistorts it with the believed calibration, and the loop converges to the true goal
whatever the calibration error (the desired image is seen through the same lens)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vsdrake.app.run import run_task, run_tasks
from vsdrake.setup.config import RunConfig
from vsdrake.tasks import CameraModel
from vsdrake.tasks.scenario import scenario_from_task
from vsdrake.tasks.suites import random_suite

K = [[900.0, 0.0, 639.5], [0.0, 900.0, 479.5], [0.0, 0.0, 1.0]]
LENS = [-0.28, 0.09, 0.001, -0.0005, 0.0]
CAMERA = CameraModel(K=K, image_bounds=[[-0.5, 1279.5], [-0.5, 959.5]], pixel_size=1.0,
                     distortion=LENS)


@pytest.fixture(scope="module")
def suite():
    return random_suite(4, 8, camera=CAMERA, distance_m=(0.5, 1.5))


def _errors(results):
    return [(r.status, r.metrics.final_position_error_rel, r.metrics.final_rotation_error_deg)
            for r in results]


@pytest.mark.parametrize("distortion_error", [0.0, 0.2])
def test_converges_through_a_lens_with_or_without_calibration_error(suite, distortion_error):
    results = run_tasks(suite, suite.names, RunConfig(distortion_error=distortion_error))
    for status, rel, deg in _errors(results):
        assert status == "converged"
        assert rel < 1e-3 and deg < 0.05


def test_a_batch_through_lenses_equals_each_task_alone(suite):
    config = RunConfig(noise_px=0.5, distortion_error=0.1)
    batch = run_tasks(suite, suite.names[:3], config)
    for result, name in zip(batch, suite.names[:3], strict=True):
        alone = run_task(suite, name, config)
        assert result.status == alone.status
        assert result.metrics.final_position_error_m == pytest.approx(
            alone.metrics.final_position_error_m, rel=1e-9, abs=1e-12)


def test_the_planner_sees_undistorted_images_and_the_sensor_through_the_lens(suite):
    task = suite.tasks[0]
    seen = scenario_from_task(suite, task)
    pinhole = scenario_from_task(dataclasses.replace(
        suite, camera=dataclasses.replace(CAMERA, distortion=None)), task)
    # the true lens undone with the true calibration: the pinhole images
    for view in ("p_initial", "p_desired", "p_auxiliary"):
        np.testing.assert_allclose(getattr(seen.measurements, view),
                                   getattr(pinhole.measurements, view), atol=1e-7)
    np.testing.assert_array_equal(seen.measurements.distortion, LENS)
    np.testing.assert_array_equal(seen.image_bounds, CAMERA.image_bounds)  # the sensor's
    b = seen.measurements.image_bounds  # barrel distortion: the sensor sees wider
    assert b[0, 0] < -100.0 and b[0, 1] > 1380.0
    believed = scenario_from_task(suite, task, distortion_believed=np.array(LENS) * 1.2)
    assert not np.allclose(believed.measurements.p_initial, seen.measurements.p_initial,
                           atol=1e-3)
