"""Camera calibration files of the ecosystem, read into one :class:`CameraCalibration`.

Accepted files (the format is told by the content, not the extension):

**ROS camera_info YAML** (``camera_calibration_parsers``; also what ROS 1 and ROS 2 camera
drivers load)::

    image_width: 1280
    image_height: 960
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}

(``rectification_matrix``, ``projection_matrix``, ``camera_name`` are ignored.) A dumped
``sensor_msgs/CameraInfo`` message (``width``, ``height``, ``K``/``k`` as 9 numbers,
``D``/``d``, ``distortion_model``) is read too.

**OpenCV calibration YAML** (``cv::FileStorage``, as written by OpenCV's calibration
samples): a ``%YAML:1.0`` first line and ``!!opencv-matrix`` mappings
(``rows``, ``cols``, ``dt``, ``data``) for ``camera_matrix`` and ``distortion_coefficients``,
with ``image_width`` and ``image_height``. ``!!opencv-matrix`` is the only YAML tag accepted
(any other tag, anchor or alias is refused).

**JSON**: the same keys as either YAML form (a matrix may also be written as a nested list
``[[fx, 0, cx], ...]``, a flat list of 9, or ``cv::FileStorage``'s JSON object with
``"type_id": "opencv-matrix"``), and the names OpenCV's Python samples use:

============================  ==========================================================
what                          keys (the first one present is used)
============================  ==========================================================
intrinsics (pixels)           ``camera_matrix``, ``cameraMatrix``, ``K``, ``k``
distortion (plumb_bob)        ``distortion_coefficients``, ``dist_coeffs``, ``distCoeffs``,
                              ``D``, ``d`` (4 or 5 numbers; 8, 12 or 14 if the rest are 0)
image size (pixels)           ``image_width`` + ``image_height``, ``image_size: [w, h]``,
                              ``width`` + ``height``
model (optional)              ``distortion_model``: ``plumb_bob`` (or ``radtan``)
============================  ==========================================================

Pixel convention: OpenCV's and ROS's, the centre of the top-left pixel is ``(0, 0)``, so a
``W x H`` image spans ``image_bounds = [[-0.5, W - 0.5], [-0.5, H - 0.5]]`` and
``pixel_size`` is 1 (K in pixels).

Bad content raises :class:`CalibrationFileError` naming the file and the key. Files larger
than :data:`MAX_FILE_BYTES` are refused before parsing, and the YAML reader refuses more than
:data:`MAX_YAML_EVENTS` parse events.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vsdrake.geometry import distortion, projection
from vsdrake.tasks.model import CameraModel
from vsdrake.tasks.validation import TaskFileError

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_YAML_EVENTS",
    "CalibrationFileError",
    "CameraCalibration",
    "load_camera_info",
    "calibration_from_mapping",
]

#: Largest calibration file read [bytes] (real ones are below 2 kB).
MAX_FILE_BYTES = 1 << 20
#: Most YAML parse events of one file (a camera_info has about 60).
MAX_YAML_EVENTS = 10_000
#: Largest image side accepted [px].
MAX_IMAGE_SIDE = 100_000

K_KEYS = ("camera_matrix", "cameraMatrix", "K", "k")
D_KEYS = ("distortion_coefficients", "dist_coeffs", "distCoeffs", "D", "d")
MODELS = ("plumb_bob", "radtan")
_OPENCV_MATRIX_TAG = "tag:yaml.org,2002:opencv-matrix"


class CalibrationFileError(TaskFileError):
    """A calibration file that cannot be used; the message names the file and the key."""


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """A calibrated pixel camera (OpenCV's pixel convention).

    Attributes
    ----------
    K : numpy.ndarray, shape (3, 3)
        Intrinsics [px].
    distortion : numpy.ndarray, shape (5,)
        plumb_bob coefficients ``[k1, k2, p1, p2, k3]``.
    image_size : tuple of int
        ``(width, height)`` [px].
    source : str
        Where it was read from (for messages).
    """

    K: np.ndarray
    distortion: np.ndarray
    image_size: tuple[int, int]
    source: str = ""

    @property
    def pixel_size(self) -> float:
        """Size of a pixel in K's units: 1 (K is in pixels)."""
        return 1.0

    @property
    def image_bounds(self) -> np.ndarray:
        """``[[-0.5, W - 0.5], [-0.5, H - 0.5]]``: the image in OpenCV's pixel convention."""
        w, h = self.image_size
        return np.array([[-0.5, w - 0.5], [-0.5, h - 0.5]])

    def camera_model(self, noise_px: float = 0.0) -> CameraModel:
        """The task model's camera of this calibration (K, bounds, pixel_size 1, its lens).

        Parameters
        ----------
        noise_px : float
            The camera's image noise std [px].

        Returns
        -------
        CameraModel
            The camera, with ``distortion`` None for a lens without distortion.
        """
        return CameraModel(K=self.K, image_bounds=self.image_bounds, pixel_size=1.0,
                           noise_px=noise_px, distortion=self.distortion)

    def to_dict(self) -> dict:
        """JSON-ready ``{K, image_bounds, pixel_size, distortion, image_size}``."""
        return {"K": self.K.tolist(), "image_bounds": self.image_bounds.tolist(),
                "pixel_size": 1.0, "distortion": self.distortion.tolist(),
                "image_size": list(self.image_size)}


def load_camera_info(path: str | os.PathLike) -> CameraCalibration:
    """Read a calibration file (ROS camera_info YAML, OpenCV YAML, or JSON; see the module).

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    CameraCalibration
        K [px], plumb_bob distortion, image size [px].

    Raises
    ------
    CalibrationFileError
        If the file cannot be read, is too large, is not one of the formats, or has a bad or
        missing key (the message names the file and the key).
    """
    path = Path(path)
    text = _read_text(path)
    source = str(path)
    stripped = text.lstrip("\ufeff \t\r\n")
    if stripped.startswith("{"):
        try:
            data = json.loads(text, parse_constant=_refuse_constant)
        except (json.JSONDecodeError, ValueError) as e:
            raise CalibrationFileError(f"{source}: not valid JSON ({e})") from None
    else:
        data = _load_yaml(text, source)
    return calibration_from_mapping(data, source)


def _read_text(path: Path) -> str:
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise CalibrationFileError(f"{path}: cannot read ({e.strerror or e})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise CalibrationFileError(f"{path}: larger than {MAX_FILE_BYTES} bytes: not a camera "
                                   "calibration file")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CalibrationFileError(f"{path}: not UTF-8 text") from None


def _refuse_constant(token: str):
    raise ValueError(f"{token} is not a number")


class _OpenCVLoader(yaml.SafeLoader):
    """PyYAML's safe loader plus ``!!opencv-matrix`` (read as a plain mapping)."""


_OpenCVLoader.add_constructor(
    _OPENCV_MATRIX_TAG,
    lambda loader, node: {**loader.construct_mapping(node, deep=True), "type_id": "opencv-matrix"},
)


def _load_yaml(text: str, source: str) -> Any:
    lines = text.split("\n", 1)
    if lines[0].strip() in ("%YAML:1.0", "%YAML 1.0"):  # cv::FileStorage's (non-YAML) directive
        text = lines[1] if len(lines) > 1 else ""
    try:
        for n, event in enumerate(yaml.parse(text, Loader=yaml.SafeLoader)):
            if n > MAX_YAML_EVENTS:
                raise CalibrationFileError(f"{source}: more than {MAX_YAML_EVENTS} YAML nodes: "
                                           "not a camera calibration file")
            if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None):
                raise CalibrationFileError(f"{source}: YAML anchors and aliases are not "
                                           "accepted in a calibration file")
            tag = getattr(event, "tag", None)
            if tag is not None and tag != _OPENCV_MATRIX_TAG:
                raise CalibrationFileError(f"{source}: YAML tag {tag!r} is not accepted (the "
                                           "only tag read is OpenCV's !!opencv-matrix)")
        return yaml.load(text, Loader=_OpenCVLoader)  # noqa: S506 - safe loader + one tag
    except yaml.YAMLError as e:
        raise CalibrationFileError(f"{source}: not valid YAML ({e})") from None


def _first(d: dict, keys: tuple[str, ...]) -> tuple[str, Any] | tuple[None, None]:
    for k in keys:
        if k in d:
            return k, d[k]
    return None, None


def _numbers(value: Any, key: str) -> np.ndarray:
    """A matrix value as a float array: a list (nested or flat) or a ``{rows, cols, data}``
    mapping (ROS, ``!!opencv-matrix``, FileStorage JSON); numeric strings are accepted."""
    shape = None
    if isinstance(value, dict):
        if "data" not in value:
            raise ValueError(f"{key}: a matrix mapping needs 'data' (and 'rows', 'cols')")
        rows, cols = value.get("rows"), value.get("cols")
        if rows is not None or cols is not None:
            if not all(isinstance(x, int) and not isinstance(x, bool) and 0 < x <= 64
                       for x in (rows, cols)):
                raise ValueError(f"{key}: rows and cols must be integers in 1..64, got "
                                 f"{rows!r}, {cols!r}")
            shape = (rows, cols)
        value = value["data"]
    flat = _flatten(value, key)
    try:
        a = np.array([float(x) for x in flat])
    except (TypeError, ValueError):
        raise ValueError(f"{key}: not a list of numbers") from None
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{key}: contains NaN or inf")
    if shape is not None and a.size != shape[0] * shape[1]:
        raise ValueError(f"{key}: {shape[0]}x{shape[1]} needs {shape[0] * shape[1]} numbers, "
                         f"got {a.size}")
    return a


def _flatten(value: Any, key: str, depth: int = 0) -> list:
    if isinstance(value, list | tuple):
        if depth > 2 or len(value) > 64:
            raise ValueError(f"{key}: not a small matrix or vector")
        out: list = []
        for v in value:
            out.extend(_flatten(v, key, depth + 1) if isinstance(v, list | tuple) else [v])
        return out
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise ValueError(f"{key}: expected a list of numbers, got {type(value).__name__}")
    return [value]


def _size(d: dict, source: str) -> tuple[int, int]:
    if "image_width" in d or "image_height" in d:
        keys = ("image_width", "image_height")
        w, h = d.get("image_width"), d.get("image_height")
    elif "image_size" in d:
        keys = ("image_size", "image_size")
        s = d["image_size"]
        if not (isinstance(s, list | tuple) and len(s) == 2):
            raise CalibrationFileError(f"{source}: image_size: expected [width, height], got "
                                       f"{s!r}")
        w, h = s
    elif "width" in d or "height" in d:
        keys = ("width", "height")
        w, h = d.get("width"), d.get("height")
    else:
        raise CalibrationFileError(f"{source}: image_width, image_height: missing (the image "
                                   "size in pixels)")
    for key, v in zip(keys, (w, h), strict=True):
        ok = (isinstance(v, int) and not isinstance(v, bool)) or (
            isinstance(v, float) and v.is_integer())
        if not ok or not 0 < v <= MAX_IMAGE_SIDE:
            raise CalibrationFileError(f"{source}: {key}: expected a positive whole number of "
                                       f"pixels (at most {MAX_IMAGE_SIDE}), got {v!r}")
    return int(w), int(h)


def calibration_from_mapping(d: Any, source: str = "calibration") -> CameraCalibration:
    """A :class:`CameraCalibration` from parsed file content (keys: see the module).

    Parameters
    ----------
    d : dict
        The parsed YAML or JSON.
    source : str
        The file's name, for messages.

    Returns
    -------
    CameraCalibration
        The calibration.

    Raises
    ------
    CalibrationFileError
        On a missing or bad key.
    """
    if not isinstance(d, dict):
        raise CalibrationFileError(f"{source}: expected a mapping of calibration keys, got "
                                   f"{type(d).__name__}")
    size = _size(d, source)
    k_key, k_value = _first(d, K_KEYS)
    if k_key is None:
        raise CalibrationFileError(f"{source}: camera_matrix: missing (also read as "
                                   f"{', '.join(K_KEYS[1:])})")
    try:
        K = _numbers(k_value, k_key)
        if K.size != 9:
            raise ValueError(f"{k_key}: expected 9 numbers (3x3), got {K.size}")
        K = projection.validate_intrinsics(K.reshape(3, 3), k_key)
    except ValueError as e:
        raise CalibrationFileError(f"{source}: {e}") from None
    coeffs = _distortion(d, source)
    cal = CameraCalibration(K=_readonly(K), distortion=_readonly(coeffs), image_size=size,
                            source=source)
    _check_consistent(cal, k_key, source)
    return cal


def _distortion(d: dict, source: str) -> np.ndarray:
    model = d.get("distortion_model")
    if model is not None and model not in MODELS:
        raise CalibrationFileError(f"{source}: distortion_model: {model!r} is not supported "
                                   "(plumb_bob only: k1, k2, p1, p2, k3)")
    d_key, d_value = _first(d, D_KEYS)
    if d_key is None:
        raise CalibrationFileError(f"{source}: distortion_coefficients: missing (write "
                                   "[0, 0, 0, 0, 0] for a lens without distortion)")
    try:
        values = _numbers(d_value, d_key)
        if values.size == 0:
            return np.zeros(5)
        return distortion.as_coefficients(values, d_key)
    except ValueError as e:
        raise CalibrationFileError(f"{source}: {e}") from None


def _check_consistent(cal: CameraCalibration, k_key: str, source: str) -> None:
    (u0, u1), (v0, v1) = cal.image_bounds
    cx, cy = cal.K[0, 2], cal.K[1, 2]
    if not (u0 <= cx <= u1 and v0 <= cy <= v1):
        raise CalibrationFileError(
            f"{source}: {k_key}: principal point ({cx:g}, {cy:g}) is outside the "
            f"{cal.image_size[0]}x{cal.image_size[1]} image (width and height swapped?)")
    try:
        distortion.check_invertible(cal.distortion, cal.K, cal.image_bounds)
    except distortion.DistortionError as e:
        raise CalibrationFileError(f"{source}: distortion_coefficients: not invertible over "
                                   f"the image: {e}") from None


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a
