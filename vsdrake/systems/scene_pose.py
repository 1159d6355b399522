"""Pose a SceneGraph frame from a ``RigidTransform`` signal (e.g. a camera's ``X_WC``)."""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.geometry import FramePoseVector
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

__all__ = ["FramePoseFromTransform"]


class FramePoseFromTransform(LeafSystem):
    """Poses one SceneGraph frame (registered by a geometry source) in the world.

    .. pydrake_system::

        name: FramePoseFromTransform
        input_ports:
        - X_WF
        output_ports:
        - geometry_pose

    - ``X_WF`` (abstract ``RigidTransform``): the frame's pose in the world.
    - ``geometry_pose`` (abstract ``FramePoseVector``): connect it to the SceneGraph's
      ``get_source_pose_port(source_id)``.

    Parameters
    ----------
    frame_id : the ``FrameId`` registered with ``SceneGraph.RegisterFrame``.
    """

    def __init__(self, frame_id):
        super().__init__()
        self._frame_id = frame_id
        self._pose = self.DeclareAbstractInputPort("X_WF", AbstractValue.Make(RigidTransform()))
        self.DeclareAbstractOutputPort(
            "geometry_pose", lambda: AbstractValue.Make(FramePoseVector()), self._calc
        )

    def _calc(self, context, output) -> None:
        poses = output.get_mutable_value()
        poses.clear()
        poses.set_value(self._frame_id, self._pose.Eval(context))
