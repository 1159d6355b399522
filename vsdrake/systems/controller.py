"""The adaptive IBVS controller as a discrete Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..math.servo import ControllerConfig, ServoModel, ServoState, initial_state, servo_step

__all__ = ["AdaptiveIBVSController"]


class AdaptiveIBVSController(LeafSystem):
    """IBVS with on-line depth adaptation, updated at the camera rate.

    Every period it runs :func:`~vsdrake.math.servo.servo_step` and holds the resulting
    command in discrete state, output with ``DeclareStateOutputPort`` (no direct feedthrough:
    the visual loop has no algebraic loop).

    .. pydrake_system::

        name: AdaptiveIBVSController
        input_ports:
        - features
        - features_desired
        - features_desired_dot
        - depth (oracle, optional)
        output_ports:
        - V_WC_C
        - time_scale
        - depth_estimate
        - feature_error

    - ``features``, ``features_desired``, ``features_desired_dot`` (2N): measured image points,
      reference points and reference rates, in the image coordinates of K.
    - ``depth`` (N): true depths [m], read only in the oracle ``depth_mode="true"``.
    - ``V_WC_C`` (6): commanded camera twist ``[omega; v]`` in the camera frame.
    - ``time_scale`` (1): ``beta``, the rate at which the reference should advance.
    - ``depth_estimate`` (N): the depths used in the interaction matrix at the last update [m].
    - ``feature_error`` (2N): ``x_d - x`` at the last update.

    Parameters
    ----------
    model : what the controller knows (initial image, plane normal, K).
    config : gains, bounds, rate and depth mode (validated at construction).
    """

    def __init__(self, model: ServoModel, config: ControllerConfig):
        super().__init__()
        self._model, self._config = model, config
        n = model.num_points
        s0 = initial_state(model, config)
        self._V = self.DeclareDiscreteState(BasicVector(s0.V_WC_C))
        self._beta = self.DeclareDiscreteState(BasicVector([s0.time_scale]))
        self._obs = self.DeclareDiscreteState(BasicVector(self._pack_observer(s0)))
        self._depth = self.DeclareDiscreteState(BasicVector(s0.depth_estimate))
        self._error = self.DeclareDiscreteState(BasicVector(np.zeros(2 * n)))
        self._features = self.DeclareVectorInputPort("features", 2 * n)
        self._desired = self.DeclareVectorInputPort("features_desired", 2 * n)
        self._desired_dot = self.DeclareVectorInputPort("features_desired_dot", 2 * n)
        self._true_depth = self.DeclareVectorInputPort("depth", n)
        self.DeclareStateOutputPort("V_WC_C", self._V)
        self.DeclareStateOutputPort("time_scale", self._beta)
        self.DeclareStateOutputPort("depth_estimate", self._depth)
        self.DeclareStateOutputPort("feature_error", self._error)
        self.DeclarePeriodicDiscreteUpdateEvent(config.period_s, 0.0, self._update)

    @property
    def config(self) -> ControllerConfig:
        return self._config

    @staticmethod
    def _pack_observer(s: ServoState) -> np.ndarray:
        return np.concatenate(
            [[s.theta_hat], s.rho_hat, s.s_hat.ravel(), s.zeta, [s.zeta_var, s.rest_frames],
             s.x_prev.ravel(), [s.rls_info]]
        )

    def _state(self, context) -> ServoState:
        n = self._model.num_points
        obs = context.get_discrete_state(self._obs).value()
        return ServoState(
            V_WC_C=context.get_discrete_state(self._V).value().copy(),
            time_scale=context.get_discrete_state(self._beta).GetAtIndex(0),
            theta_hat=obs[0],
            rho_hat=obs[1 : 1 + n].copy(),
            s_hat=obs[1 + n : 1 + 3 * n].reshape(n, 2).copy(),
            zeta=obs[1 + 3 * n : 1 + 4 * n].copy(),
            zeta_var=obs[1 + 4 * n],
            rest_frames=obs[2 + 4 * n],
            x_prev=obs[3 + 4 * n : 3 + 6 * n].reshape(n, 2).copy(),
            rls_info=obs[3 + 6 * n],
            depth_estimate=context.get_discrete_state(self._depth).value().copy(),
        )

    def _update(self, context, discrete_state):
        oracle = self._config.depth_mode == "true"
        x = self._features.Eval(context)
        x_d = self._desired.Eval(context)
        new = servo_step(
            self._model,
            self._config,
            self._state(context),
            x,
            x_d,
            self._desired_dot.Eval(context),
            self._true_depth.Eval(context) if oracle else None,
        )
        discrete_state.get_mutable_vector(self._V).SetFromVector(new.V_WC_C)
        discrete_state.get_mutable_vector(self._beta).SetAtIndex(0, new.time_scale)
        discrete_state.get_mutable_vector(self._obs).SetFromVector(self._pack_observer(new))
        discrete_state.get_mutable_vector(self._depth).SetFromVector(new.depth_estimate)
        discrete_state.get_mutable_vector(self._error).SetFromVector(x_d - x)
