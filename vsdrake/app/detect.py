"""``vsdrake detect``: AprilTag detections of photos, as JSON.

::

    vsdrake detect IMAGE... --family tag36h11 [--camera-info FILE] --out FILE.json

writes::

    {"family": "tag36h11",
     "pixel_convention": "...", "corner_order": "...",
     "camera_info": FILE or null,
     "images": [{"file": NAME, "width": W, "height": H,
                 "detections": [{"family": ..., "id": ..., "corners": [[u, v] x 4],
                                 "corners_normalized": [[x, y] x 4],   # with --camera-info
                                 "hamming": ..., "decision_margin": ...}]},
                {"file": NAME, "error": "..."}]}

``corners`` are raw pixel coordinates of the photo in OpenCV's convention (the centre of the
top-left pixel is ``(0, 0)``), top-left, top-right, bottom-right, bottom-left of the printed
tag (:mod:`vsdrake.vision.apriltag`). With ``--camera-info`` (a ROS camera_info or OpenCV
calibration file, :mod:`vsdrake.tasks.calibration`) each tag is also detected again in an
undistorted patch (straight edges), and ``corners_normalized`` are the undistorted normalised
coordinates ``[X/Z, Y/Z]`` of the corners, where the planner and controller work.

Exit codes: 0 every image was read; 1 some image could not be read (or does not match the
camera info's size): it has an ``error`` entry and the others are written; 2 bad options (the
family, the camera info file, ``--out``): nothing is written.
"""

from __future__ import annotations

import argparse
import logging
import sys

import numpy as np

from vsdrake.app.options import EXIT_OK, EXIT_TASK_FAILED
from vsdrake.app.paths import check_output_file, write_output_json
from vsdrake.geometry import distortion

log = logging.getLogger(__name__)

__all__ = ["add_detect_parser", "cmd_detect", "read_image", "MAX_IMAGE_PIXELS"]

#: What the exit codes mean for ``vsdrake detect`` (its ``-h`` epilog, instead of the task
#: commands' ``vsdrake.app.options.EXIT_CODES_HELP``).
EXIT_CODES_MEANING = ("exit codes: 0 every photo was read and the detections written (a photo "
                      "without the family's tags has an empty list); 1 some image could not be "
                      "read or does not match the camera info's size (its entry says why; the "
                      "others are written); 2 bad options, camera info file or --out (nothing "
                      "is written); 130 interrupted (nothing is written)")
#: Largest photo read [pixels].
MAX_IMAGE_PIXELS = 100_000_000
PIXEL_CONVENTION = "OpenCV: the centre of the top-left pixel is (0, 0), u right, v down"
CORNER_ORDER = "top-left, top-right, bottom-right, bottom-left of the printed tag"


def read_image(path: str) -> np.ndarray:
    """An 8-bit grey image from a photo file (PNG, JPEG, ... as Pillow reads them).

    Parameters
    ----------
    path : str
        The file.

    Returns
    -------
    numpy.ndarray, shape (H, W), uint8
        Grey levels (colour by ITU-R BT.601 luma; 16-bit images scaled to 8 bits).

    Raises
    ------
    ValueError
        If the file cannot be read as an image (the message says why).
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            w, h = img.size
            if w * h > MAX_IMAGE_PIXELS:
                raise ValueError(f"{w}x{h} pixels: larger than {MAX_IMAGE_PIXELS}")
            if img.mode in ("I;16", "I;16B", "I;16L"):
                return (np.asarray(img, dtype=np.uint16) // 257).astype(np.uint8)
            if img.mode in ("I", "F"):
                raise ValueError(f"{img.mode!r} images (32-bit) are not supported: use 8 or "
                                 "16 bits")
            return np.asarray(img.convert("L"), dtype=np.uint8)
    except (OSError, UnidentifiedImageError, Image.DecompressionBombError) as e:
        raise ValueError(f"cannot read as an image ({e})") from None


def _image_entry(name: str, family: str, settings, calibration) -> dict:
    from vsdrake.vision.apriltag import detect_tags

    try:
        gray = read_image(name)
    except ValueError as e:
        return {"file": name, "error": str(e)}
    h, w = gray.shape
    entry = {"file": name, "width": w, "height": h}
    if calibration is not None and tuple(calibration.image_size) != (w, h):
        cw, ch = calibration.image_size
        entry["error"] = f"the image is {w}x{h} pixels, the camera info is for {cw}x{ch}"
        return entry
    K = None if calibration is None else calibration.K
    coeffs = None if calibration is None else calibration.distortion
    detections = []
    for d in detect_tags(gray, family, settings, K=K, coeffs=coeffs):
        item = {"family": d.family, "id": d.id, "corners": d.corners.tolist()}
        if calibration is not None:
            try:
                item["corners_normalized"] = distortion.pixels_to_normalized(
                    d.corners, K, coeffs).tolist()
            except distortion.DistortionError:  # outside the lens model's invertible part
                continue
        item["hamming"] = d.hamming
        item["decision_margin"] = d.decision_margin
        detections.append(item)
    entry["detections"] = detections
    return entry


def cmd_detect(args: argparse.Namespace) -> int:
    """Run ``vsdrake detect`` (see the module docstring); returns the exit code."""
    from vsdrake.tasks.calibration import load_camera_info
    from vsdrake.vision.apriltag import DetectorSettings, family_info

    try:
        family_info(args.family)
    except ValueError as e:
        raise ValueError(f"--family: {e}") from None
    check_output_file(args.out, "--out", {"IMAGE": args.images, "--camera-info": args.camera_info})
    calibration = None
    if args.camera_info is not None:
        calibration = load_camera_info(args.camera_info)
    settings = DetectorSettings(decimate=args.decimate, refine_edges=not args.no_refine_edges)
    images = [_image_entry(name, args.family, settings, calibration) for name in args.images]
    write_output_json(args.out, {
        "family": args.family,
        "pixel_convention": PIXEL_CONVENTION,
        "corner_order": CORNER_ORDER,
        "camera_info": None if args.camera_info is None else str(args.camera_info),
        "images": images,
    })
    failed = [e for e in images if "error" in e]
    found = sum(len(e.get("detections", [])) for e in images)
    print(f"wrote {found} detection(s) in {len(images) - len(failed)} image(s) to {args.out}")
    for e in failed:
        print(f"vsdrake detect: error: {e['file']}: {e['error']}", file=sys.stderr)
    return EXIT_TASK_FAILED if failed else EXIT_OK


def add_detect_parser(sub: argparse._SubParsersAction) -> None:
    """``vsdrake detect``."""
    p = sub.add_parser(
        "detect", help="detect AprilTags in photos (corners as JSON)",
        description="Detect the tags of a family in photos. Corners are raw pixel coordinates "
        "in OpenCV's convention (the centre of the top-left pixel is (0, 0)), top-left, "
        "top-right, bottom-right, bottom-left of the printed tag; with --camera-info also the "
        "undistorted normalised corners (corners_normalized).", epilog=EXIT_CODES_MEANING)
    p.add_argument("images", nargs="+", metavar="IMAGE", help="photos (PNG, JPEG, ...)")
    p.add_argument("--family", required=True, help="tag family, e.g. tag36h11 (also tag25h9, "
                   "tag16h5)")
    p.add_argument("--camera-info", default=None, metavar="FILE",
                   help="camera calibration: ROS camera_info YAML, OpenCV YAML or JSON")
    p.add_argument("--out", required=True, help="detections JSON file to write")
    p.add_argument("--decimate", type=float, default=1.0,
                   help="AprilTag quad_decimate (default 1: the smallest tags; 2 or 4 are "
                        "faster for tags above ~50 or ~100 px)")
    p.add_argument("--no-refine-edges", action="store_true",
                   help="AprilTag refine_edges off (the reference implementation's test "
                        "setting)")
    p.set_defaults(func=cmd_detect)
