"""Joint-space metrics of a run on the arm: joint-limit margins and peak joint speeds.

They read the joint positions and velocities the arm camera plant exports (``q``, ``v``, logged
at the camera rate into ``record.extra["plant_q"]`` and ``record.extra["plant_v"]``) and the
limits of the model ``vsdrake/models/arm6.urdf`` (:func:`arm_joint_limits`). Being sampled at
the camera rate, the peaks may miss a faster motion between two frames.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = [
    "ArmJointLimits",
    "arm_joint_limits",
    "joint_metrics",
    "record_joint_metrics",
    "JOINT_METRIC_KEYS",
]

#: Keys :func:`joint_metrics` adds to a result entry.
JOINT_METRIC_KEYS = (
    "joint_limit_margin_rad",
    "joint_limit_margins_rad",
    "peak_joint_speed_radps",
    "peak_joint_speeds_radps",
    "peak_joint_speed_ratio",
    "joint_limits_respected",
)


class ArmJointLimits:
    """Position and speed limits of the arm joints (arrays of shape (n,)).

    Attributes
    ----------
    lower, upper : position limits [rad]. speed : symmetric speed limits [rad/s].
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray, speed: np.ndarray):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.speed = np.asarray(speed, dtype=float)
        n = self.lower.shape
        if self.upper.shape != n or self.speed.shape != n or np.any(self.lower > self.upper):
            raise ValueError("ArmJointLimits: need lower <= upper and speed of the same shape")
        if np.any(self.speed <= 0.0):
            raise ValueError("ArmJointLimits: speed limits must be > 0")


@functools.lru_cache(maxsize=1)
def arm_joint_limits() -> ArmJointLimits:
    """The limits of ``arm6.urdf`` as parsed by Drake (``MultibodyPlant``)."""
    from vsdrake.arm import ArmConfig, make_control_plant

    plant, _ = make_control_plant(ArmConfig())
    return ArmJointLimits(
        plant.GetPositionLowerLimits(),
        plant.GetPositionUpperLimits(),
        plant.GetVelocityUpperLimits(),
    )


def joint_metrics(
    q: np.ndarray, v: np.ndarray, limits: ArmJointLimits | None = None
) -> dict[str, object]:
    """Joint-limit margins and peak joint speeds of one run.

    Parameters
    ----------
    q, v : (S, n) joint positions [rad] and velocities [rad/s], one row per sample.
    limits : the joint limits (default :func:`arm_joint_limits`).

    Returns
    -------
    dict with

    * ``joint_limit_margins_rad`` (n): per joint, ``min_t min(q - lower, upper - q)``, the
      closest approach to a position limit (negative: the limit was crossed);
    * ``joint_limit_margin_rad``: the smallest of them;
    * ``peak_joint_speeds_radps`` (n): per joint ``max_t |v|``; ``peak_joint_speed_radps``
      the largest;
    * ``peak_joint_speed_ratio``: ``max_j peak_j / speed_limit_j`` (> 1: a speed limit was
      exceeded);
    * ``joint_limits_respected``: margin >= 0 and ratio <= 1.
    """
    limits = limits or arm_joint_limits()
    q, v = np.atleast_2d(np.asarray(q, dtype=float)), np.atleast_2d(np.asarray(v, dtype=float))
    n = limits.lower.size
    if q.shape[1] != n or v.shape[1] != n or len(q) == 0 or len(v) == 0:
        raise ValueError(f"joint_metrics: expected (S, {n}) q and v, got {q.shape}, {v.shape}")
    margins = np.min(np.minimum(q - limits.lower, limits.upper - q), axis=0)
    peaks = np.max(np.abs(v), axis=0)
    ratio = float(np.max(peaks / limits.speed))
    return {
        "joint_limit_margin_rad": float(np.min(margins)),
        "joint_limit_margins_rad": margins.tolist(),
        "peak_joint_speed_radps": float(np.max(peaks)),
        "peak_joint_speeds_radps": peaks.tolist(),
        "peak_joint_speed_ratio": ratio,
        "joint_limits_respected": bool(np.min(margins) >= 0.0 and ratio <= 1.0),
    }


def record_joint_metrics(record, limits: ArmJointLimits | None = None) -> dict[str, object]:
    """:func:`joint_metrics` of a :class:`~vsdrake.analysis.SimulationRecord` of an arm run.

    Raises ``KeyError`` if the record has no ``plant_q`` / ``plant_v`` (not an arm run).
    """
    return joint_metrics(record.extra["plant_q"], record.extra["plant_v"], limits)
