"""Settings of the adaptive IBVS controller (numpy only): :class:`ControllerConfig`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import depth as dep
from .bounds import DEFAULT_VELOCITY_BOUNDS, VelocityBounds

__all__ = ["DEPTH_MODES", "ControllerConfig"]

DEPTH_MODES = ("plane", "point", "true", "constant")


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the adaptive IBVS controller.

    Attributes
    ----------
    period_s : camera/control period ``T`` [s] (25 Hz by default).
    gain : feedback gain ``k`` [1/s].
    feedforward : use the planned image rates ``x_d_dot``.
    max_linear_speed_mps, max_angular_speed_radps : the robot's velocity bounds (defaults
        :data:`~vsdrake.math.bounds.DEFAULT_VELOCITY_BOUNDS`); time the plan for them with
        :meth:`plan_limits`.
    depth_mode : one of :data:`DEPTH_MODES`; ``true`` is an oracle for comparison only.
    distance_guess_m : prior ``d^_i`` of the distance from the initial camera to the plane.
    observer : gains of the depth observers.
    rcond, damping : pseudo-inverse settings (see :func:`~vsdrake.math.control.damped_pinv`).
    beta_ramp_s : a slowed reference regains full speed over at least this time [s].
    slow_reference : slow the reference when the bounds would be exceeded (default); if
        False the twist is only scaled into the bounds (comparison mode).
    noise_std : image noise std the controller assumes (K's image units; 0: exact images).
    settle_sigma : the error counts as at the noise level within this many noise std.
    min_gain : lower bound of the averaging gain at rest under noise [1/s].
    settle_hold_s : the full gain is kept this long after the error first reaches the noise
        level (the remaining transient dies out before the averaging starts) [s].
    tracking_prior_m, tracking_prior_rad : under noise, tracking a plan, the prior size of the pose
        correction that the feedback makes (the camera is believed within about this of its
        reference): the feedback is the most likely correction given the noisy image error
        (:func:`~vsdrake.math.control.noise_aware_pinv`), so it no longer drives the
        directions that the image barely resolves [m, rad].
    """

    period_s: float = 0.04
    gain: float = 2.0
    feedforward: bool = True
    max_linear_speed_mps: float = DEFAULT_VELOCITY_BOUNDS.linear_mps
    max_angular_speed_radps: float = DEFAULT_VELOCITY_BOUNDS.angular_radps
    depth_mode: str = "plane"
    distance_guess_m: float = 1.0
    observer: dep.ObserverGains = field(default_factory=dep.ObserverGains)
    rcond: float = 1e-9
    damping: float = 0.0
    beta_ramp_s: float = 0.5
    slow_reference: bool = True
    noise_std: float = 0.0
    settle_sigma: float = 4.0
    min_gain: float = 0.05
    settle_hold_s: float = 1.0
    tracking_prior_m: float = 0.05
    tracking_prior_rad: float = 0.05

    def __post_init__(self):
        for key in (
            "period_s",
            "gain",
            "max_linear_speed_mps",
            "max_angular_speed_radps",
            "distance_guess_m",
            "beta_ramp_s",
            "tracking_prior_m",
            "tracking_prior_rad",
        ):
            value = getattr(self, key)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"ControllerConfig.{key} must be a positive number, got {value}")
        if self.depth_mode not in DEPTH_MODES:
            raise ValueError(f"depth_mode must be one of {DEPTH_MODES}, got {self.depth_mode!r}")
        if not (np.isfinite(self.noise_std) and self.noise_std >= 0.0):
            raise ValueError(f"ControllerConfig.noise_std must be >= 0, got {self.noise_std}")
        if not (self.settle_sigma > 0.0 and self.min_gain > 0.0):
            raise ValueError("ControllerConfig.settle_sigma and min_gain must be > 0")
        if self.damping < 0.0 or self.rcond < 0.0:
            raise ValueError("ControllerConfig.damping and rcond must be >= 0")

    @property
    def velocity_bounds(self) -> VelocityBounds:
        return VelocityBounds(self.max_linear_speed_mps, self.max_angular_speed_radps)

    def plan_limits(self, duration_s: float | None = None):
        """The :class:`~vsdrake.math.planning.PlanLimits` that time a plan for this
        controller: its velocity bounds and distance guess (``duration_s`` fixes the
        duration)."""
        from .planning import PlanLimits

        return PlanLimits(
            max_linear_speed_mps=self.max_linear_speed_mps,
            max_angular_speed_radps=self.max_angular_speed_radps,
            distance_guess_m=self.distance_guess_m,
            duration_s=duration_s,
        )
