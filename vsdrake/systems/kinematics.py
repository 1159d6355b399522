"""Rigid-body kinematics of a free-flying camera (continuous state, Drake integrator)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from ..math.se3 import body_twist_pose_rate, pose_matrix_from_vector, pose_vector_from_matrix

__all__ = ["CameraKinematics"]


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

    def _calc_pose(self, context, output):
        output.set_value(RigidTransform(pose_matrix_from_vector(self._pose_vector(context))))

    def _calc_pose_vector(self, context, output):
        output.SetFromVector(self._pose_vector(context))
