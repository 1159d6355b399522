"""Camera plants: sub-diagrams with the same ports whatever moves the camera.

Every factory returns a :class:`~pydrake.systems.framework.Diagram` exporting

- input ``V_WC_C`` (6): commanded camera twist ``[omega; v]`` expressed in the camera frame;
- output ``X_WC`` (abstract ``RigidTransform``): the camera pose in the world;
- output ``X_WC_vector`` (7): the same pose as ``[qw, qx, qy, qz, x, y, z]``;

and whose default context starts with the camera at ``X_WC_initial``. A closed-loop builder
takes the factory as an argument, so swapping the free-flying camera for a camera on a
``MultibodyPlant`` arm (:func:`diagrams.arm_plant.make_arm_camera_plant`) changes nothing else.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from vsdrake.systems.kinematics import CameraKinematics

__all__ = ["CameraPlantFactory", "CAMERA_PLANT_PORTS", "make_free_flying_camera"]

#: ``factory(X_WC_initial) -> Diagram`` with the ports below.
CameraPlantFactory = Callable[[np.ndarray], Diagram]
#: The exported ports every camera plant has: (inputs, outputs).
CAMERA_PLANT_PORTS = (("V_WC_C",), ("X_WC", "X_WC_vector"))


def make_free_flying_camera(X_WC_initial: np.ndarray) -> Diagram:
    """A free-flying camera: ideal rigid-body kinematics that follow the commanded twist.

    Parameters
    ----------
    X_WC_initial : (4, 4) initial camera pose in the world.
    """
    builder = DiagramBuilder()
    kinematics = builder.AddNamedSystem("camera_kinematics", CameraKinematics(X_WC_initial))
    builder.ExportInput(kinematics.get_input_port(0), "V_WC_C")
    builder.ExportOutput(kinematics.GetOutputPort("X_WC"), "X_WC")
    builder.ExportOutput(kinematics.GetOutputPort("X_WC_vector"), "X_WC_vector")
    diagram = builder.Build()
    diagram.set_name("free_flying_camera")
    return diagram
