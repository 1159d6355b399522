"""``vsdrake plan --images``: teach by showing with a real camera.

::

    vsdrake plan --images INITIAL DESIRED AUXILIARY --camera-info FILE
                 --tag FAMILY:ID:SIZE_M --auxiliary-offset DX DY DZ --out plan.json
                 [--figures DIR]

The tag ``FAMILY:ID`` is detected in the three photos (:func:`vsdrake.vision.apriltag
.observe_tag`: exactly one tag of that id, whole in the photo, decoded within the family's bit
errors), its corners undistorted with the camera info, and the plan made from them
(:func:`vsdrake.planning.from_photos.plan_from_photos`). ``plan.json`` is ``vsdrake plan``'s
``{"plans": [entry]}`` with one entry (:func:`vsdrake.app.run.plan_entry`: ``R_d``,
``p_d_scaled``, ``n_i``, ``features_desired``, ...; image points in undistorted pixels of K)
and a ``photos`` object: the files, the tag, the camera info, the raw corners of each photo
and the distances measured (:class:`~vsdrake.planning.from_photos.PhotoGeometry`).

Bad input (a missing or unreadable photo, a photo of another size than the camera info, the
tag not found or found twice, a bad ``--tag``, a zero ``--auxiliary-offset``, the photo options
with ``--tasks``) is refused with exit code 2 and a message naming the option and the photo;
nothing is written.
"""

from __future__ import annotations

import argparse
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsdrake.app.options import EXIT_OK
from vsdrake.control.servo import ControllerConfig
from vsdrake.setup.config import RunConfig

log = logging.getLogger(__name__)

__all__ = [
    "TagSpec",
    "parse_tag",
    "add_photo_arguments",
    "check_photo_options",
    "observe_photos",
    "cmd_plan_photos",
    "ROLES",
]

#: The three photos, in the order ``--images`` takes them.
ROLES = ("INITIAL", "DESIRED", "AUXILIARY")
#: Options that belong to ``--images`` only.
PHOTO_OPTIONS = ("--camera-info", "--tag", "--auxiliary-offset")
#: Options of ``vsdrake plan`` that do not apply to photos -> (default, why): a value given
#: with ``--images`` is refused rather than ignored.
_SYNTHETIC = "it applies to the images synthesised from a task file"
NOT_FOR_PHOTOS = {
    "--focal-error": (0.0, _SYNTHETIC),
    "--distortion-error": (0.0, _SYNTHETIC),
    "--principal-point-error": (None, _SYNTHETIC),
    "--desired-image": ("exact", _SYNTHETIC),
    "--still-frames": (RunConfig().still_frames, _SYNTHETIC),
    "--seed": (0, _SYNTHETIC),
    "--on-leave-image": ("stop", "the tag must be whole in every photo"),
    "--distance-guess": (
        ControllerConfig().distance_guess_m,
        "the distance comes from the tag's size (SIZE_M of --tag)",
    ),
}


@dataclass(frozen=True)
class TagSpec:
    """The target tag of ``--tag FAMILY:ID:SIZE_M``.

    Attributes
    ----------
    family : str
        AprilTag family (``tag36h11``).
    id : int
        The tag's id in the family.
    size_m : float
        Edge of the black square [m].
    """

    family: str
    id: int
    size_m: float


def parse_tag(text: str) -> TagSpec:
    """``FAMILY:ID:SIZE_M`` (e.g. ``tag36h11:7:0.12``) as a :class:`TagSpec`.

    Parameters
    ----------
    text : str
        What the user typed.

    Returns
    -------
    TagSpec

    Raises
    ------
    ValueError
        Naming ``--tag`` and what is wrong (format, family, id, size).
    """
    from vsdrake.vision.apriltag import family_info, tag_bitmap

    parts = str(text).split(":")
    if len(parts) != 3:
        raise ValueError(
            f"--tag {text!r}: expected FAMILY:ID:SIZE_M, e.g. tag36h11:7:0.12 "
            "(the black square's edge in metres)"
        )
    family, id_text, size_text = (p.strip() for p in parts)
    try:
        family_info(family)
    except ValueError as e:
        raise ValueError(f"--tag {text!r}: {e}") from None
    if not id_text.isdigit():
        raise ValueError(f"--tag {text!r}: the id {id_text!r} is not a non-negative integer")
    try:
        tag_bitmap(family, int(id_text))  # checks the id against the family's codes
    except ValueError as e:
        raise ValueError(f"--tag {text!r}: {e}") from None
    try:
        size = float(size_text)
    except ValueError:
        size = math.nan
    if not (math.isfinite(size) and 1e-3 <= size <= 100.0):
        raise ValueError(
            f"--tag {text!r}: the size {size_text!r} must be the black square's "
            "edge in metres, a number >= 0.001 and <= 100"
        )
    return TagSpec(family, int(id_text), size)


def add_photo_arguments(p: argparse.ArgumentParser, group) -> None:
    """``--images`` (in the mutually exclusive ``group`` with ``--tasks``) and the options
    that go with it."""
    group.add_argument(
        "--images",
        nargs=3,
        default=None,
        metavar=ROLES,
        help="plan from three photos of an AprilTag instead of a task file: the "
        "initial view, the desired view, and the auxiliary view taken "
        "after moving the camera by --auxiliary-offset from the initial "
        "pose (see the photos guide)",
    )
    g = p.add_argument_group("plan from photos (--images)")
    g.add_argument(
        "--camera-info",
        default=None,
        metavar="FILE",
        help="camera calibration of the photos: ROS camera_info YAML, OpenCV YAML or JSON",
    )
    g.add_argument(
        "--tag",
        default=None,
        metavar="FAMILY:ID:SIZE_M",
        help="the target tag, e.g. tag36h11:7:0.12 (SIZE_M: the black square's edge in metres)",
    )
    g.add_argument(
        "--auxiliary-offset",
        type=float,
        nargs=3,
        default=None,
        metavar=("DX", "DY", "DZ"),
        help="how the camera moved from the initial pose to take the auxiliary "
        "photo, in metres in the initial camera frame (x right, y down, z "
        "along the optical axis), e.g. 0.05 0 0",
    )
    g.add_argument(
        "--decimate",
        type=float,
        default=1.0,
        help="AprilTag quad_decimate of the detection (1: the smallest tags)",
    )


def _given(args, option: str, default) -> bool:
    return getattr(args, option.lstrip("-").replace("-", "_"), default) != default


def check_photo_options(args) -> None:
    """The photo options go with ``--images`` and only with it (``ValueError`` otherwise)."""
    if args.images is None:
        given = [o for o in PHOTO_OPTIONS if _given(args, o, None)]
        if given:
            raise ValueError(
                f"{given[0]} goes with --images (planning from photos), not with --tasks"
            )
        return
    missing = [o for o in PHOTO_OPTIONS if not _given(args, o, None)]
    if missing:
        raise ValueError(f"--images needs {', '.join(missing)}")
    for option, (default, why) in NOT_FOR_PHOTOS.items():
        if _given(args, option, default):
            raise ValueError(f"{option} does not go with --images: {why}")
    offset = np.asarray(args.auxiliary_offset, dtype=float)
    if not np.all(np.isfinite(offset)) or not np.any(offset):
        raise ValueError(
            f"--auxiliary-offset {' '.join(f'{x:g}' for x in offset)}: the "
            "auxiliary photo must be taken after moving the camera (a non-zero, "
            "finite offset in metres)"
        )
    if np.linalg.norm(offset) > 10.0:
        raise ValueError(
            f"--auxiliary-offset: {np.linalg.norm(offset):g} m is not a camera "
            "move (give metres, at most 10)"
        )


def _observe(name: str, role: str, gray: np.ndarray, tag: TagSpec, calibration, settings):
    from vsdrake.vision.apriltag import observe_tag

    obs = observe_tag(
        gray, tag.family, tag.id, settings, K=calibration.K, coeffs=calibration.distortion
    )
    if not obs.visible:
        raise ValueError(
            f"--images {role} ({name}): the tag {tag.family}:{tag.id} is not usable: {obs.reason}"
        )
    return obs.corners


def observe_photos(paths, tag: TagSpec, calibration, decimate: float = 1.0):
    """Read the three photos and find the tag in each.

    Parameters
    ----------
    paths : sequence of str
        INITIAL, DESIRED, AUXILIARY photo files.
    tag : TagSpec
        The target.
    calibration : vsdrake.tasks.calibration.CameraCalibration
        The camera info (its image size must be the photos').
    decimate : float
        AprilTag's quad_decimate.

    Returns
    -------
    photos : list of numpy.ndarray
        The grey photos (H, W), uint8.
    corners : numpy.ndarray, shape (3, 4, 2)
        Raw corners TL, TR, BR, BL in each [px, OpenCV's convention].

    Raises
    ------
    ValueError
        Naming ``--images``, the photo's role and file: missing, unreadable, of another size,
        the tag not found, found twice, or not whole in the photo.
    """
    from vsdrake.app.detect import read_image
    from vsdrake.vision.apriltag import DetectorSettings

    settings = DetectorSettings(decimate=decimate)
    photos, corners = [], []
    for name, role in zip(paths, ROLES, strict=True):
        if not Path(name).is_file():
            raise ValueError(f"--images {role} ({name}): no such file")
        try:
            gray = read_image(name)
        except ValueError as e:
            raise ValueError(f"--images {role} ({name}): {e}") from None
        h, w = gray.shape
        if (w, h) != tuple(calibration.image_size):
            cw, ch = calibration.image_size
            raise ValueError(
                f"--images {role} ({name}): the photo is {w}x{h} pixels, the "
                f"--camera-info is for {cw}x{ch}"
            )
        photos.append(gray)
        corners.append(_observe(name, role, gray, tag, calibration, settings))
    return photos, np.array(corners)


def _plan_name(initial: str) -> str:
    from vsdrake.filenames import check_name

    stem = Path(initial).stem
    try:
        return check_name(stem, "plan name")
    except ValueError:
        return "photos"


def cmd_plan_photos(args, config) -> int:
    """Run ``vsdrake plan --images`` (see the module docstring); returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed (and checked, :func:`check_photo_options`) options.
    config : vsdrake.setup.config.RunConfig
        The settings of the options (controller bounds, policy, safety margin, duration).
    """
    from vsdrake.app.paths import check_output_dir, check_output_file, task_output_path
    from vsdrake.app.run import plan_entry
    from vsdrake.jsonio import write_json
    from vsdrake.optim import drake_path_optimizer
    from vsdrake.planning.from_photos import plan_from_photos
    from vsdrake.tasks.calibration import load_camera_info

    tag = parse_tag(args.tag)
    calibration = load_camera_info(args.camera_info)
    photos, corners = observe_photos(args.images, tag, calibration, args.decimate)
    name = _plan_name(args.images[0])
    inputs = {"--images": list(args.images), "--camera-info": args.camera_info}
    check_output_file(args.out, "--out", inputs)
    if args.figures:
        check_output_dir(args.figures, "--figures")
        task_output_path(args.figures, f"{name}_plan.{args.figure_format}")
    noise_px = args.noise_px if args.noise_px is not None else args.noise
    try:
        plan, dec, geometry = plan_from_photos(
            calibration.K,
            calibration.distortion,
            calibration.image_size,
            corners,
            tag.size_m,
            np.asarray(args.auxiliary_offset, dtype=float),
            limits=config.controller.plan_limits(config.duration_s),
            policy=config.policy,
            optimizer=drake_path_optimizer(),
            safety_margin=config.safety_margin,
            noise_px=noise_px,
        )
    except ValueError as e:
        raise ValueError(f"the photos {', '.join(args.images)} cannot be planned: {e}") from None
    entry = plan_entry(name, plan, dec, args.samples)
    entry["photos"] = {
        "files": dict(zip(("initial", "desired", "auxiliary"), args.images, strict=True)),
        "tag": {"family": tag.family, "id": tag.id, "size_m": tag.size_m},
        "camera_info": str(args.camera_info),
        "auxiliary_offset_C": [float(x) for x in args.auxiliary_offset],
        "image_units": "undistorted pixels of K (OpenCV's convention)",
        "K": calibration.K.tolist(),
        "corners_px": {
            role: c.tolist()
            for role, c in zip(("initial", "desired", "auxiliary"), corners, strict=True)
        },
        **geometry.to_dict(),
    }
    write_json(args.out, {"plans": [entry]})
    print(f"wrote 1 plan to {args.out}")
    print(
        f"  {name}: {plan.variant} {plan.duration_s:.2f} s; distance to the tag's plane "
        f"{geometry.distance_m:.3f} m (from the auxiliary offset "
        f"{geometry.distance_from_offset_m:.3f} m)"
        + (f"  warnings: {list(plan.warnings)}" if plan.warnings else "")
    )
    if args.figures:
        from vsdrake.plots.photo_plan import photo_plan_figure
        from vsdrake.plots.style import figure_file, save_figure

        fig = photo_plan_figure(photos[0], entry, calibration.K, calibration.distortion, corners[1])
        path = save_figure(fig, figure_file(args.figures, name, "_plan", args.figure_format))
        print(f"  figure {path}")
    return EXIT_OK
