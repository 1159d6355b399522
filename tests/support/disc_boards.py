"""A task whose disc board must be fitted: the default discs would be cut by the image border."""

from __future__ import annotations

import numpy as np

from vsdrake.geometry.se3 import pose
from vsdrake.tasks.model import CameraModel, Task, TaskSuite
from vsdrake.tasks.suites import square_target

#: Focal length of :data:`CAMERA` [px].
F = 240.0
#: A 240 x 240 px camera.
CAMERA = CameraModel(
    K=[[F, 0.0, 120.0], [0.0, F, 120.0], [0.0, 0.0, 1.0]],
    image_bounds=[[0.0, 240.0], [0.0, 240.0]],
    pixel_size=1.0,
)


def near_border_suite() -> TaskSuite:
    """One task on :data:`CAMERA`. Initial view: fronto-parallel at 0.6 m, the points at
    x_O = +0.1 m 8 px from the right border (the default 0.03 m discs, 12 px, would be cut;
    the fitted ones are about 5 px); desired: centred at 0.5 m, rolled by 20 degrees."""
    Z, gap = 0.6, 8.0
    t_x = 0.1 - (120.0 - gap) * Z / F
    c, s = np.cos(np.deg2rad(20.0)), np.sin(np.deg2rad(20.0))
    roll = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    task = Task("near_border", pose(np.eye(3), [t_x, 0.0, -Z]), pose(roll, [0.0, 0.0, -0.5]))
    return TaskSuite(CAMERA, square_target(0.2), (task,))
