"""What changes a run's results besides the task: :class:`RunConfig`, and the names of the
methods, plants and cameras.

Every field of :class:`RunConfig` changes results, so all of it is fingerprinted
(:mod:`vsdrake.app.stream`); where outputs go (logs, figures, replays, frames) is
:class:`vsdrake.app.outputs.RunOutputs`, which does not.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from vsdrake.control.servo import ControllerConfig
from vsdrake.sim.run_options import RunOptions
from vsdrake.tasks.arm_spec import ArmSpec

__all__ = ["RunConfig", "with_overrides", "METHODS", "PLANTS", "CAMERAS"]

METHODS = ("planned", "classical")
PLANTS = ("free", "arm")
CAMERAS = ("pinhole", "rendered")


@dataclass(frozen=True)
class RunConfig:
    """Everything besides the task that changes a run's results (all of it fingerprinted).

    Attributes
    ----------
    method : str
        ``"planned"`` or ``"classical"``.
    controller : ControllerConfig
        Controller settings (rate, gains, bounds, depth mode, ``d^_i`` guess); the noise level
        it assumes is set per task (:func:`vsdrake.setup.settings.controller_for`).
    options : RunOptions
        Simulation options (settling time, field-of-view policy, integrator, tolerances).
    plant : str
        ``"free"`` (free-flying camera) or ``"arm"`` (camera on an arm, see ``arm``).
    noise_std : float or None
        Image noise std in K's image units (None: from ``noise_px``, else the camera's
        ``noise_px``, else 0; :func:`vsdrake.setup.settings.task_noise_std`).
    seed : int
        The image-noise seed (hashed with each task's name).
    focal_error : float
        Relative error of the believed focal lengths (calibration error), in (-0.5, 0.5).
    noise_px : float or None
        Image noise std in pixels (needs the camera's ``pixel_size``; None: unused).
    principal_point_error : tuple of float
        ``(du, dv)`` offset of the believed principal point, in K's image units (calibration
        error).
    distortion_error : float
        Relative error of the believed lens's radial coefficients ``k1`` and ``k2``
        (calibration error of a camera with ``distortion``), in (-1, 1).
    desired_image : str
        ``"exact"`` (the true camera's noise-free image at the goal) or ``"measured"`` (a noisy
        still image).
    still_frames : int
        The still images (taken at rest before the motion) are the mean of this many frames
        (default 25: 1 s at 25 Hz; :func:`~vsdrake.tasks.scenario.scenario_from_task`).
    duration_s : float or None
        Fixes the plan duration [s] (None: from the velocity bounds).
    policy : str
        Plan candidate choice (:data:`vsdrake.planning.plan.POLICIES`).
    safety_margin : float or None
        Image margin (fraction of the half-size) below which the optimised path is planned
        (None: the planner's default).
    camera : str
        ``"pinhole"`` (exact projection) or ``"rendered"`` (Drake ``RgbdSensor`` and the disc
        detector, :mod:`vsdrake.diagrams.rendered_camera`; needs ``camera.pixel_size``).
    camera_delay_frames : int
        The camera delivers each frame this many frames late (0: at once), with its capture
        time, so that the controller sees the past
        (:class:`~vsdrake.systems.frame_delay.FrameDelay`; the controller's
        ``delay_compensation`` predicts it to the present).
    arm : ArmSpec or None
        The arm of ``plant="arm"`` (the ``--arm`` options), put over the task file's ``arm``
        section (:func:`vsdrake.setup.arm.arm_config_for`; None: the file's, else arm6).
    """

    method: str = "planned"
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    options: RunOptions = field(default_factory=RunOptions)
    plant: str = "free"
    noise_std: float | None = None
    seed: int = 0
    focal_error: float = 0.0
    noise_px: float | None = None
    principal_point_error: tuple[float, float] = (0.0, 0.0)
    desired_image: str = "exact"
    still_frames: int = 25
    duration_s: float | None = None
    policy: str = "margin"
    safety_margin: float | None = None
    camera: str = "pinhole"
    camera_delay_frames: int = 0
    arm: ArmSpec | None = None
    distortion_error: float = 0.0

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.plant not in PLANTS:
            raise ValueError(f"plant must be one of {PLANTS}, got {self.plant!r}")
        for key in ("noise_std", "noise_px"):
            value = getattr(self, key)
            if value is not None and (not np.isfinite(value) or value < 0.0):
                raise ValueError(f"{key} must be >= 0, got {value}")
        if self.noise_std is not None and self.noise_px is not None:
            raise ValueError("give the image noise either in K's units or in pixels, not both")
        pp = tuple(float(x) for x in self.principal_point_error)
        if len(pp) != 2 or not np.all(np.isfinite(pp)):
            raise ValueError(f"principal_point_error must be two numbers, got {pp}")
        object.__setattr__(self, "principal_point_error", pp)
        if self.desired_image not in ("exact", "measured"):
            raise ValueError(f"desired_image must be 'exact' or 'measured', got "
                             f"{self.desired_image!r}")
        if not (isinstance(self.still_frames, int) and self.still_frames >= 1):
            raise ValueError(f"still_frames must be an integer >= 1, got {self.still_frames!r}")
        if not -0.5 < self.focal_error < 0.5:
            raise ValueError(f"focal_error must be in (-0.5, 0.5), got {self.focal_error}")
        if not -1.0 < self.distortion_error < 1.0:
            raise ValueError(f"distortion_error must be in (-1, 1), got {self.distortion_error}")
        if self.camera not in CAMERAS:
            raise ValueError(f"camera must be one of {CAMERAS}, got {self.camera!r}")
        if not (isinstance(self.camera_delay_frames, int) and self.camera_delay_frames >= 0):
            raise ValueError(f"camera_delay_frames must be an integer >= 0, got "
                             f"{self.camera_delay_frames!r}")


def with_overrides(config: RunConfig, **kw) -> RunConfig:
    """A copy of ``config`` with fields, or fields of its ``controller`` or ``options``,
    replaced.

    Parameters
    ----------
    config : RunConfig
        The settings to start from.
    **kw
        New values by field name (``method=``, ``gain=``, ``settle_time_s=``, ...).

    Returns
    -------
    RunConfig
    """
    ctrl = {k: kw.pop(k) for k in list(kw) if k in ControllerConfig.__dataclass_fields__}
    opts = {k: kw.pop(k) for k in list(kw) if k in RunOptions.__dataclass_fields__}
    return replace(
        config,
        controller=replace(config.controller, **ctrl),
        options=replace(config.options, **opts),
        **kw,
    )
