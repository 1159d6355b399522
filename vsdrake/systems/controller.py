"""The adaptive IBVS controller as a discrete Drake system, for M >= 1 tasks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vsdrake.control.latency import LatencyInput
from vsdrake.control.servo import (
    ControllerConfig,
    ServoModel,
    ServoState,
    initial_state,
    servo_step,
)

__all__ = ["AdaptiveIBVSController"]


class AdaptiveIBVSController(LeafSystem):
    """IBVS with on-line depth adaptation for M tasks, updated at the camera rate.

    Every period it runs :func:`~vsdrake.control.servo.servo_step` once for all running tasks
    and holds the resulting commands in discrete state, output with
    ``DeclareStateOutputPort`` (no direct feedthrough: the visual loop has no algebraic loop).
    A task whose ``active`` input is 0 is frozen: its state is held and its twist is zero.
    All of the controller's state is in the Context (discrete state, task-major): the twists,
    the time scales, the depths, the history of commands and, in one vector, each task's
    frames at rest and its depth law's state (:attr:`ControllerConfig.depth_law`, e.g.
    :class:`~vsdrake.control.depth.PlaneState`, packed with its ``to_rows``).

    .. pydrake_system::

        name: AdaptiveIBVSController
        input_ports:
        - features
        - features_desired
        - features_desired_dot
        - depth (oracle, optional)
        - V_desired_scaled (optional)
        - active (optional)
        - image_age (optional)
        output_ports:
        - V_WC_C
        - time_scale
        - depth_estimate
        - feature_error

    Ports are task-major stacks (task 0's block, then task 1's, ...):

    - ``features``, ``features_desired``, ``features_desired_dot`` (M*2N): measured image
      points, reference points and reference rates ``[u1, v1, ..., uN, vN]`` per task, in the
      image coordinates of each task's K.
    - ``depth`` (M*N): true depths [m], read only in the oracle ``depth_mode="true"``.
    - ``V_desired_scaled`` (M*6): the plans' reference twists (used under image noise).
    - ``active`` (M): 1 for a running task, 0 for an ended one (unconnected: all run).
    - ``image_age`` (M): how old the ``features`` are [s] (a camera that delivers late; with
      ``history_frames > 0`` and the config's ``delay_compensation`` the controller then
      predicts them to the present from its own last commands, kept in its state:
      :mod:`~vsdrake.control.latency`). Unconnected: 0.
    - ``V_WC_C`` (M*6): commanded camera twists ``[omega; v]`` in each camera frame.
    - ``time_scale`` (M): ``beta``, the rate at which each reference should advance.
    - ``depth_estimate`` (M*N): the depths used in the interaction matrix at the last update.
    - ``feature_error`` (M*2N): ``x_d - x`` at the last update.

    Parameters
    ----------
    model : what the controller knows (initial images, plane normals, K) for the M tasks.
    config : gains, bounds, rate and depth mode (validated at construction), shared by all.
    history_frames : the commands kept for the delay compensation (0: none; images up to
        ``history_frames - 1`` periods old are predicted over in full).
    """

    def __init__(self, model: ServoModel, config: ControllerConfig, history_frames: int = 0):
        super().__init__()
        self._model, self._config = model, config
        M, n = model.num_tasks, model.num_points
        self._M, self._n = M, n
        s0 = initial_state(model, config)
        self._law_state = type(s0.law)  # the law's state, after rest_frames in self._obs
        self._V = self.DeclareDiscreteState(BasicVector(s0.V_WC_C.ravel()))
        self._beta = self.DeclareDiscreteState(BasicVector(s0.time_scale))
        self._obs = self.DeclareDiscreteState(BasicVector(self._pack_observer(s0)))
        self._depth = self.DeclareDiscreteState(BasicVector(s0.depth_estimate.ravel()))
        self._H = int(history_frames)
        self._history = (
            self.DeclareDiscreteState(BasicVector(np.zeros(M * self._H * 6)))
            if self._H > 0
            else None
        )
        self._error = self.DeclareDiscreteState(BasicVector(np.zeros(M * 2 * n)))
        self._features = self.DeclareVectorInputPort("features", M * 2 * n)
        self._desired = self.DeclareVectorInputPort("features_desired", M * 2 * n)
        self._desired_dot = self.DeclareVectorInputPort("features_desired_dot", M * 2 * n)
        self._true_depth = self.DeclareVectorInputPort("depth", M * n)
        self._V_ff = self.DeclareVectorInputPort("V_desired_scaled", M * 6)
        self._active = self.DeclareVectorInputPort("active", M)
        self._age = self.DeclareVectorInputPort("image_age", M)
        self.DeclareStateOutputPort("V_WC_C", self._V)
        self.DeclareStateOutputPort("time_scale", self._beta)
        self.DeclareStateOutputPort("depth_estimate", self._depth)
        self.DeclareStateOutputPort("feature_error", self._error)
        self.DeclarePeriodicDiscreteUpdateEvent(config.period_s, 0.0, self._update)

    @property
    def config(self) -> ControllerConfig:
        return self._config

    @property
    def num_tasks(self) -> int:
        return self._M

    def _pack_observer(self, s: ServoState) -> np.ndarray:
        """``[rest_frames, law state]`` per task, task by task."""
        rows = s.law.to_rows(self._M)
        return np.concatenate([s.rest_frames.reshape(self._M, 1), rows], axis=1).ravel()

    def _state(self, context) -> ServoState:
        M, n = self._M, self._n
        obs = context.get_discrete_state(self._obs).value().reshape(M, -1)
        return ServoState(
            V_WC_C=context.get_discrete_state(self._V).value().reshape(M, 6),
            time_scale=context.get_discrete_state(self._beta).value(),
            depth_estimate=context.get_discrete_state(self._depth).value().reshape(M, n),
            rest_frames=obs[:, 0],
            law=self._law_state.from_rows(obs[:, 1:], n),
        )

    def _history_of(self, context) -> np.ndarray:
        return context.get_discrete_state(self._history).value().reshape(self._M, self._H, 6)

    def _latency(self, context) -> LatencyInput | None:
        """The images' age and the command history, when the delay is compensated."""
        if (
            self._history is None
            or not self._config.delay_compensation
            or not self._age.HasValue(context)
        ):
            return None
        age = np.asarray(self._age.Eval(context), dtype=float).copy()
        if not np.all(np.isfinite(age)) or np.any(age < 0.0):
            raise ValueError(f"controller: image ages must be finite and >= 0, got {age.tolist()}")
        return LatencyInput(self._history_of(context), age)

    def _remember(self, context, discrete_state, V: np.ndarray) -> None:
        """Append the new commands (M, 6) to the history (the newest is the one acting)."""
        if self._history is None:
            return
        H = np.concatenate([self._history_of(context)[:, 1:], V.reshape(self._M, 1, 6)], axis=1)
        discrete_state.get_mutable_vector(self._history).SetFromVector(H.ravel())

    def _update(self, context, discrete_state):
        M = self._M
        run = (
            self._active.Eval(context) > 0.5
            if self._active.HasValue(context)
            else np.ones(M, dtype=bool)
        )
        if not np.any(run):
            discrete_state.get_mutable_vector(self._V).SetZero()
            self._remember(context, discrete_state, np.zeros((M, 6)))
            return
        oracle = self._config.depth_mode == "true"
        x = self._features.Eval(context).reshape(M, -1)
        x_d = self._desired.Eval(context).reshape(M, -1)
        x_dot = self._desired_dot.Eval(context).reshape(M, -1)
        depth = self._true_depth.Eval(context).reshape(M, -1) if oracle else None
        V_ff = self._V_ff.Eval(context).reshape(M, 6) if self._V_ff.HasValue(context) else None
        full, model = self._state(context), self._model
        state, latency = full, self._latency(context)
        everyone = bool(np.all(run))
        if not everyone:  # ended tasks are frozen: only the running ones are computed
            idx = np.flatnonzero(run)
            state, model = state.take(idx), model.take(idx)
            x, x_d, x_dot = x[idx], x_d[idx], x_dot[idx]
            depth = None if depth is None else depth[idx]
            V_ff = None if V_ff is None else V_ff[idx]
            if latency is not None:
                latency = LatencyInput(latency.history[idx], latency.image_age[idx])
        new = servo_step(model, self._config, state, x, x_d, x_dot, depth, V_ff, latency=latency)
        error = x_d - x
        if not everyone:  # the running tasks' rows replaced; an ended task's twist is zero
            new = full.put(idx, new)
            new = replace(new, V_WC_C=np.where(run[:, None], new.V_WC_C, 0.0))
            err = context.get_discrete_state(self._error).value().reshape(M, -1).copy()
            err[idx] = error
            error = err
        discrete_state.get_mutable_vector(self._V).SetFromVector(new.V_WC_C.ravel())
        self._remember(context, discrete_state, new.V_WC_C)
        discrete_state.get_mutable_vector(self._beta).SetFromVector(new.time_scale)
        discrete_state.get_mutable_vector(self._obs).SetFromVector(self._pack_observer(new))
        discrete_state.get_mutable_vector(self._depth).SetFromVector(new.depth_estimate.ravel())
        discrete_state.get_mutable_vector(self._error).SetFromVector(error.ravel())
