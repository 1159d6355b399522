"""``vsdrake serve`` detects the discs of the board printed for the task: the disc board
fitted to a near-border task (smaller than the default), as ``vsdrake run`` and the station
render it, so that the served detector's disc radius is the simulated loop's."""

from __future__ import annotations

import pytest
import vsdrake.diagrams.rendered_camera as rc
from vsdrake.diagrams.target_geometry import board_layout

from tests.diagrams.test_lcm_served_loop import Lockstep
from tests.support.disc_boards import CAMERA, near_border_suite
from vsdrake.setup.config import RunConfig
from vsdrake.setup.prepare import prepare_task
from vsdrake.setup.served import printed_board
from vsdrake.sim.stop_rule import SETTLED
from vsdrake.tasks.model import CameraModel

pytestmark = pytest.mark.usefixtures("can_render")  # tests/conftest.py


def test_the_printed_board_is_the_simulations_fitted_board():
    suite = near_border_suite()
    task = suite.tasks[0]
    prepared = prepare_task(suite, task, RunConfig(camera="rendered"))
    board = printed_board(suite, task)
    assert board == prepared.render.board
    default_radius = board_layout(suite.points_O)[0]
    assert board.disc_radius_m < 0.7 * default_radius  # the near-border task's discs differ


def test_the_served_detector_sees_the_discs_the_station_renders():
    """On the images stream the served detector's disc radius is the simulated detector's
    (before: the default board's 0.03 m, for 0.0125 m discs), and the loop converges."""
    suite = near_border_suite()
    board = printed_board(suite, suite.tasks[0])
    loop = Lockstep(suite, "near_border", RunConfig(camera="rendered"), "images", board=board)
    served = loop.loop.systems["detector"]
    simulated = rc.make_detector(loop.prepared.render)
    assert served._radius == simulated._radius == board.disc_radius_m
    assert loop.run() == SETTLED
    err_m, err_deg = loop.final_error()
    assert err_m < 0.005 * 0.5 and err_deg < 0.5


def test_a_features_stream_or_a_tag_needs_no_board():
    from dataclasses import replace

    from vsdrake.tasks.target import parse_tag_spec

    suite = near_border_suite()
    no_pixels = replace(suite, camera=CameraModel(K=CAMERA.K, image_bounds=CAMERA.image_bounds))
    assert printed_board(no_pixels, no_pixels.tasks[0]) is None
    tagged = replace(suite, points_O=None, tag=parse_tag_spec("tag36h11:7:0.2"))
    assert printed_board(tagged, tagged.tasks[0]) is None
