"""Options of ``vsdrake run``/``plan``/``sweep`` for image noise, the images taken at rest,
calibration errors, the stop rule under noise and the tolerances of status ``converged``."""

from __future__ import annotations

import argparse

import numpy as np

from vsdrake.setup.config import RunConfig
from vsdrake.sim.run_options import RunOptions

__all__ = ["add_image_model_arguments", "noise_from_args", "check_noise_px", "check_image_errors",
           "add_settle_arguments", "settle_options_from_args"]


def add_image_model_arguments(g) -> None:
    """``--desired-image`` and ``--still-frames``: how the images taken at rest are made."""
    g.add_argument("--desired-image", choices=("exact", "measured"), default="exact",
                   help="exact: the true camera's noise-free image at the goal "
                        "(specified, or taught and averaged); measured: one noisy still image")
    g.add_argument("--still-frames", type=int, default=RunConfig().still_frames,
                   help="the images taken at rest (initial, auxiliary, a measured desired "
                        "image) are the mean of this many frames (default %(default)s: 1 s "
                        "at 25 Hz; 1: single frames)")


def noise_from_args(args) -> dict:
    """``noise_std``, ``noise_px`` and ``principal_point_error`` of :class:`RunConfig` from
    ``--noise``, ``--noise-px``, ``--principal-point-error`` (validated, option names)."""
    if args.noise is not None and args.noise_px is not None:
        raise ValueError("--noise (K's units) and --noise-px (pixels): give one of them")
    for name, value in (("--noise", args.noise), ("--noise-px", args.noise_px)):
        if value is not None and not value >= 0.0:
            raise ValueError(f"{name} must be >= 0, got {value}")
    pp = args.principal_point_error or [0.0, 0.0]
    if len(pp) == 1:
        pp = [pp[0], pp[0]]
    if len(pp) != 2:
        raise ValueError(f"--principal-point-error takes one or two numbers, got {len(pp)}")
    return {"noise_std": args.noise, "noise_px": args.noise_px,
            "principal_point_error": tuple(pp)}


def check_noise_px(suite, config: RunConfig) -> None:
    """``--noise-px`` needs every task's camera to have a ``pixel_size`` (else exit 2); image
    noise and principal-point errors must be smaller than every camera's image
    (:func:`check_image_errors`)."""
    check_image_errors(suite, config)
    if config.noise_px is None:
        return
    missing = [t.name for t in suite.tasks if suite.camera_for(t).pixel_size is None]
    if missing:
        raise ValueError(
            f"--noise-px needs the camera's pixel_size (the size of one pixel in K's image "
            f"units, e.g. 1e-5 for a 10 um pixel with K in metres) in the task file; task "
            f"{missing[0]!r}" + (f" and {len(missing) - 1} more" if len(missing) > 1 else "")
            + " has none. Add camera.pixel_size or give --noise in K's units"
        )


def check_image_errors(suite, config: RunConfig, noise_option: str = "--noise") -> None:
    """Refuse an image noise std or a principal-point error larger than a camera's image.

    Every point would land anywhere in the image; the bounds of
    :data:`~vsdrake.app.options.NUMERIC_OPTIONS` cannot know the units of K, so these two
    options (in K's units) are checked here against every task's camera, once per camera.

    Parameters
    ----------
    suite : TaskSuite
        The tasks.
    config : RunConfig
        The run settings (``noise_std`` and ``principal_point_error`` in K's units).
    noise_option : str
        The option the noise came from, for the message.

    Raises
    ------
    ValueError
        Naming the option, the value and a task whose image is smaller.
    """
    cameras = {}
    for t in suite.tasks:
        cameras.setdefault(id(suite.camera_for(t)), (t.name, suite.camera_for(t)))
    _check_distortion_error(cameras.values(), config.distortion_error)
    pp = max(abs(float(x)) for x in config.principal_point_error)
    for name, camera in cameras.values():
        w, h = camera.image_size
        for option, value in ((noise_option, config.noise_std),
                              ("--principal-point-error", pp)):
            if value is not None and value > min(w, h):
                raise ValueError(
                    f"{option} {value:g}: larger than the image of task {name!r} "
                    f"({w:g} x {h:g} in K's image units)"
                )


def _check_distortion_error(cameras, error: float) -> None:
    """``--distortion-error`` needs a lens to be wrong about, and the believed lens must not
    fold any camera's image (``ValueError`` naming a task otherwise)."""
    from vsdrake.geometry.distortion import DistortionError, check_invertible

    if error == 0.0:
        return
    lensed = [(name, cam) for name, cam in cameras if cam.distortion is not None]
    if not lensed:
        raise ValueError(f"--distortion-error {error:g}: the task file's cameras have no lens "
                         "(camera.distortion); there is no lens to be wrong about")
    for name, camera in lensed:
        believed = np.array(camera.distortion, dtype=float)
        believed[:2] *= 1.0 + error
        try:
            check_invertible(believed, camera.K, camera.image_bounds)
        except DistortionError:
            raise ValueError(
                f"--distortion-error {error:g}: the believed lens (k1, k2 = "
                f"{believed[0]:.4g}, {believed[1]:.4g}) folds the image of task {name!r} over "
                "itself, so its points cannot be undistorted; give a smaller error"
            ) from None


def add_settle_arguments(r: argparse.ArgumentParser) -> None:
    """Stop rule under noise and the tolerances of status ``converged`` (``run``, ``sweep``)."""
    d = RunOptions()
    g = r.add_argument_group("termination and status")
    g.add_argument("--settle-window", type=float, default=d.settle_window_s,
                   help="under noise, stop once the image error has been at the noise level "
                        "(or no longer decreasing) for this long [s]")
    g.add_argument("--settle-sigma", type=float, default=d.settle_sigma,
                   help="the noise level: this many noise std")
    g.add_argument("--converged-position-m", type=float, default=d.converged_position_m,
                   help="converged: position within the larger of this [m] (default "
                        "%(default)s) ...")
    g.add_argument("--converged-relative", type=float, default=d.converged_relative,
                   help="... and this fraction of the goal's distance to the target "
                        "(default %(default)s) ...")
    g.add_argument("--converged-rotation-deg", type=float, default=d.converged_rotation_deg,
                   help="... and rotation within this [deg]")


def settle_options_from_args(args) -> dict:
    """The :class:`RunOptions` fields of :func:`add_settle_arguments` (if present)."""
    keys = {"settle_window": "settle_window_s", "settle_sigma": "settle_sigma",
            "converged_position_m": "converged_position_m",
            "converged_relative": "converged_relative",
            "converged_rotation_deg": "converged_rotation_deg"}
    opts = {}
    for arg, field_name in keys.items():
        if hasattr(args, arg):
            value = getattr(args, arg)
            strict = arg in ("settle_window", "settle_sigma", "converged_rotation_deg")
            if not (value > 0.0 if strict else value >= 0.0):
                option = "--" + arg.replace("_", "-")
                raise ValueError(f"{option} must be {'> 0' if strict else '>= 0'}, got {value}")
            opts[field_name] = value
    return opts
