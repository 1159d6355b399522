"""Rigid-body kinematics of a free-flying camera (continuous state, Drake integrator)."""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from ..math.se3 import body_twist_pose_rate, pose_vector_from_matrix

__all__ = ["CameraKinematics", "PoseVectorToTransform"]


class CameraKinematics(LeafSystem):
    """Integrates the camera pose from its body twist.

    .. pydrake_system::

        name: CameraKinematics
        input_ports:
        - V_WC_C
        output_ports:
        - X_WC
        - X_WC_vector

    - ``V_WC_C`` (6): spatial velocity ``[omega; v]`` of C in W, expressed in C [rad/s, m/s].
    - ``X_WC`` (abstract ``RigidTransform``): camera pose in the world.
    - ``X_WC_vector`` (7): the same pose as ``[qw, qx, qy, qz, x, y, z]`` (unit quaternion).

    The continuous state is the pose vector; the quaternion is kept unit by a stabilising term
    (:func:`~vsdrake.math.se3.body_twist_pose_rate`), and both outputs depend on the state only
    (no direct feedthrough), which breaks the visual loop's algebraic dependency.

    Parameters
    ----------
    X_WC_initial : (4, 4) initial camera pose (the default state).
    """

    def __init__(self, X_WC_initial: np.ndarray):
        super().__init__()
        x0 = pose_vector_from_matrix(np.asarray(X_WC_initial, dtype=float))
        self._state_index = self.DeclareContinuousState(BasicVector(x0))
        self._twist = self.DeclareVectorInputPort("V_WC_C", 6)
        state_only = {self.all_state_ticket()}
        self.DeclareAbstractOutputPort(
            "X_WC",
            lambda: AbstractValue.Make(RigidTransform()),
            self._calc_pose,
            prerequisites_of_calc=state_only,
        )
        self.DeclareVectorOutputPort(
            "X_WC_vector", 7, self._calc_pose_vector, prerequisites_of_calc=state_only
        )

    def _pose_vector(self, context) -> np.ndarray:
        x = context.get_continuous_state_vector().CopyToVector()
        x[:4] /= np.linalg.norm(x[:4])
        return x

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().CopyToVector()
        V = self._twist.Eval(context)
        derivatives.get_mutable_vector().SetFromVector(body_twist_pose_rate(x, V))

    def _calc_pose_vector(self, context, output):
        output.SetFromVector(self._pose_vector(context))

    def _calc_pose(self, context, output):
        x = self._pose_vector(context)
        output.set_value(RigidTransform(Quaternion(x[:4]), x[4:]))



class PoseVectorToTransform(LeafSystem):
    """Converts a pose vector to a ``RigidTransform`` (and a normalised pose vector).

    .. pydrake_system::

        name: PoseVectorToTransform
        input_ports:
        - X_WC_vector_in
        output_ports:
        - X_WC
        - X_WC_vector

    - ``X_WC_vector_in`` (7): ``[qw, qx, qy, qz, x, y, z]`` (quaternion of any norm > 0).
    - ``X_WC`` (abstract ``RigidTransform``) and ``X_WC_vector`` (7, unit quaternion).
    """

    def __init__(self):
        super().__init__()
        self._in = self.DeclareVectorInputPort("X_WC_vector_in", 7)
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose
        )
        self.DeclareVectorOutputPort("X_WC_vector", 7, self._calc_vector)

    def _unit(self, context) -> np.ndarray:
        x = self._in.Eval(context).copy()
        x[:4] /= np.linalg.norm(x[:4])
        return x

    def _calc_pose_vector(self, context, output):
        output.SetFromVector(self._pose_vector(context))

    def _calc_pose(self, context, output):
        x = self._unit(context)
        output.set_value(RigidTransform(Quaternion(x[:4]), x[4:]))

    def _calc_vector(self, context, output):
        output.SetFromVector(self._unit(context))
