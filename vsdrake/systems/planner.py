"""The planner as a Drake system: reference image trajectories of the planned IBVS."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..math.planning import ImagePlan

__all__ = ["ImageTrajectoryPlanner"]


class ImageTrajectoryPlanner(LeafSystem):
    """Plays an :class:`~vsdrake.math.planning.ImagePlan` at the camera rate.

    The plan's normalised time ``tau`` is discrete state advanced every period by
    ``time_scale * T / t_f``, so the controller can slow the reference when it saturates.
    The references for the current ``tau`` are held in state and output without computation.

    .. pydrake_system::

        name: ImageTrajectoryPlanner
        input_ports:
        - time_scale (optional)
        output_ports:
        - features_desired
        - features_desired_dot
        - plan_phase
        - pose_desired_scaled
        - V_desired_scaled

    - ``time_scale`` (1): rate ``beta`` in ``[0, 1]`` of the time law (1 when unconnected).
    - ``features_desired`` (2N): reference image points ``x_d`` (image coordinates of K).
    - ``features_desired_dot`` (2N): ``dx_d/dt`` at the nominal time law (image units / s).
    - ``plan_phase`` (1): normalised time ``tau`` in ``[0, 1]`` (1 = plan finished).
    - ``pose_desired_scaled`` (7): reference camera pose in the initial camera frame,
      ``[qw, qx, qy, qz, p / d_i]`` (position scaled by the unknown distance ``d_i``).
    - ``V_desired_scaled`` (6): the reference camera's body twist ``[omega; v / d_i]`` at the
      nominal time law (central differences of the pose), if ``twist_output``; else zeros.

    Parameters
    ----------
    plan : the plan (made from images and K only, see :func:`plan_from_images`).
    period_s : update period [s] (the camera rate).
    twist_output : compute ``V_desired_scaled`` (two more plan evaluations per frame; used by
        the controller under image noise).
    """

    def __init__(self, plan: ImagePlan, period_s: float, twist_output: bool = False):
        super().__init__()
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self._plan, self._period = plan, float(period_s)
        self._twist_output = bool(twist_output)
        n2 = 2 * plan.m_initial.shape[0]
        x0, dx0, pose0 = self._reference(0.0)
        self._V = self.DeclareDiscreteState(BasicVector(self._twist(0.0)))
        self._phase = self.DeclareDiscreteState(BasicVector([0.0]))
        self._x = self.DeclareDiscreteState(BasicVector(x0))
        self._dx = self.DeclareDiscreteState(BasicVector(dx0))
        self._pose = self.DeclareDiscreteState(BasicVector(pose0))
        self._scale = self.DeclareVectorInputPort("time_scale", 1)
        self.DeclareStateOutputPort("features_desired", self._x)
        self.DeclareStateOutputPort("features_desired_dot", self._dx)
        self.DeclareStateOutputPort("plan_phase", self._phase)
        self.DeclareStateOutputPort("pose_desired_scaled", self._pose)
        self.DeclareStateOutputPort("V_desired_scaled", self._V)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        assert x0.size == n2

    @property
    def plan(self) -> ImagePlan:
        return self._plan

    def _reference(self, tau: float):
        ref = self._plan.reference_at(tau)
        return ref.x_d, ref.xd_dot, np.concatenate([ref.q_d, ref.p])

    def _twist(self, tau: float, h: float = 1e-4) -> np.ndarray:
        """Body twist ``[omega; v / d_i]`` of the reference at ``tau`` (nominal time law)."""
        if not self._twist_output or self._plan.duration_s <= 0.0:
            return np.zeros(6)
        from ..math.se3 import axis_angle_from_rotation

        t0, t1 = max(0.0, tau - h), min(1.0, tau + h)
        if t1 <= t0:
            return np.zeros(6)
        r0, r1, r = (self._plan.reference_at(t) for t in (t0, t1, tau))
        u, angle = axis_angle_from_rotation(r0.R_d.T @ r1.R_d)
        rate = 1.0 / ((t1 - t0) * self._plan.duration_s)
        return np.concatenate([u * angle * rate, r.R_d.T @ (r1.p - r0.p) * rate])

    def _update(self, context, discrete_state):
        beta = self._scale.Eval(context)[0] if self._scale.HasValue(context) else 1.0
        tau = context.get_discrete_state(self._phase).GetAtIndex(0)
        duration = self._plan.duration_s
        tau = 1.0 if duration <= 0.0 else min(1.0, tau + beta * self._period / duration)
        x, dx, pose = self._reference(tau)
        discrete_state.get_mutable_vector(self._phase).SetAtIndex(0, tau)
        discrete_state.get_mutable_vector(self._x).SetFromVector(x)
        discrete_state.get_mutable_vector(self._dx).SetFromVector(dx)
        discrete_state.get_mutable_vector(self._pose).SetFromVector(pose)
        if self._twist_output:
            discrete_state.get_mutable_vector(self._V).SetFromVector(self._twist(tau))
