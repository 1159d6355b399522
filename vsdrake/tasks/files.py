"""Reading and writing task files (JSON or YAML); the format is documented in
:mod:`vsdrake.tasks.model` and the README. ``load(save(suite)) == suite`` exactly.

A task file may come from anyone, so it is read with care before any of it is used: at most
:data:`TASK_FILE_MAX_BYTES` are read; JSON and YAML alike refuse a key given twice in one
object, nesting deeper than :data:`vsdrake.jsonio.MAX_NESTING` levels and (YAML) aliases
that expand the file to more than :data:`YAML_MAX_EXPANSION` values or into itself. Only then
are shapes and values checked (:mod:`vsdrake.tasks.model`).
"""

from __future__ import annotations

import copy
import json
import os
from pathlib import Path
from typing import Any

import yaml

from vsdrake.jsonio import check_structure, loads, read_text, write_text_atomic
from vsdrake.tasks.arm_spec import ArmSpec
from vsdrake.tasks.calibration import CalibrationFileError, load_camera_info
from vsdrake.tasks.model import (
    SUITE_KEYS,
    TARGET_KEYS,
    TASK_KEYS,
    CameraModel,
    Task,
    TaskFileError,
    TaskSuite,
    _context,
    check_keys,
    default_auxiliary_offset_C,
)
from vsdrake.tasks.target import AprilTagTarget
from vsdrake.tasks.validation import check_required_keys

__all__ = ["TASK_FILE_MAX_BYTES", "YAML_MAX_EXPANSION", "load_tasks", "dump_tasks",
           "save_tasks"]

#: Largest task file read [bytes]: 256 MiB, about 120,000 tasks as ``vsdrake tasks random``
#: writes them (2.2 KB each with their ``meta``), more than ``tasks random --n`` allows. A
#: larger file, or a link to a device such as ``/dev/zero``, is refused before it is read.
TASK_FILE_MAX_BYTES = 256 << 20
#: Most values (numbers, strings, lists, objects) a YAML task file may expand to through its
#: aliases (``*name``): the larger of this and the file's length in characters, which no file
#: without aliases can exceed. Aliases that repeat a camera or a pose stay far below it; an
#: "alias bomb" of 1.4 KB that expands to 9^9 values is refused before it is expanded.
YAML_MAX_EXPANSION = 1_000_000


def _camera_from_dict(d: Any, base_dir: Path | None) -> CameraModel:
    """A ``camera`` object: its keys, or ``{camera_info: FILE, noise_px}`` with a calibration
    file (ROS camera_info, OpenCV YAML/JSON; :mod:`vsdrake.tasks.calibration`) read from a
    path relative to the task file."""
    if not (isinstance(d, dict) and "camera_info" in d):
        return CameraModel.from_dict(d)
    check_keys(d, ("camera_info", "noise_px"))
    path = d["camera_info"]
    if not isinstance(path, str) or not path:
        raise TaskFileError(f"camera_info: expected a file name, got {path!r}")
    if base_dir is None and not Path(path).is_absolute():
        raise TaskFileError(f"camera_info: {path!r} is relative, but the task data comes from "
                            "no file (give an absolute path)")
    file = Path(path) if Path(path).is_absolute() else base_dir / path
    try:
        calibration = load_camera_info(file)
    except CalibrationFileError as e:
        raise TaskFileError(f"camera_info: {e}") from None
    return calibration.camera_model(noise_px=d.get("noise_px", 0.0))


def _task_from_dict(d: Any, index: int, base_dir: Path | None = None) -> Task:
    if not isinstance(d, dict):
        raise TaskFileError(f"task {index}: expected an object, got {type(d).__name__}")
    if "name" not in d:
        raise TaskFileError(f"task {index}: name: missing")
    name = d["name"]
    if not isinstance(name, str) or not name:
        raise TaskFileError(f"task {index}: name: must be a non-empty string, got {name!r}")
    label = f"task {name!r}"
    check_keys(d, TASK_KEYS, f"{label}: ")
    for key in ("X_OC_initial", "X_OC_desired"):
        if key not in d:
            raise TaskFileError(f"{label}: {key}: missing")
    camera = None
    if d.get("camera") is not None:
        with _context(f"{label}: camera"):
            camera = _camera_from_dict(d["camera"], base_dir)
    return Task(
        name=name,
        X_OC_initial=d["X_OC_initial"],
        X_OC_desired=d["X_OC_desired"],
        auxiliary_offset_C=d.get("auxiliary_offset_C"),
        X_WO=d.get("X_WO"),
        camera=camera,
        meta=_meta(d, f"{label}: meta"),
    )


def _meta(d: dict, label: str) -> dict:
    meta = d.get("meta")
    if meta is None:
        return {}
    if not isinstance(meta, dict):
        raise TaskFileError(f"{label}: expected an object, got {type(meta).__name__}")
    return copy.deepcopy(meta)


def _suite_from_dict(d: Any, base_dir: Path | None = None) -> TaskSuite:
    if not isinstance(d, dict):
        raise TaskFileError(f"top level: expected an object, got {type(d).__name__}")
    check_keys(d, SUITE_KEYS, "top level: ")
    for key in ("camera", "target", "tasks"):
        if key not in d:
            raise TaskFileError(f"{key}: missing")
    with _context("camera"):
        camera = _camera_from_dict(d["camera"], base_dir)
    target = d["target"]
    if not isinstance(target, dict):
        raise TaskFileError("target: points_O: missing")
    if "apriltag" not in target:  # a missing key beside an unknown one: name the misspelling
        check_required_keys(target, ("points_O",), TARGET_KEYS, "target: ")
    check_keys(target, TARGET_KEYS, "target: ")
    tag = None
    if "apriltag" in target:
        if "points_O" in target:
            raise TaskFileError("target: give points_O or apriltag, not both (an AprilTag's "
                                "points are its corners)")
        with _context("target: apriltag"):
            tag = AprilTagTarget.from_dict(target["apriltag"])
    if not isinstance(d["tasks"], list):
        raise TaskFileError(f"tasks: expected a list, got {type(d['tasks']).__name__}")
    tasks = [_task_from_dict(t, i, base_dir) for i, t in enumerate(d["tasks"])]
    arm = None
    if d.get("arm") is not None:
        with _context("arm"):
            arm = ArmSpec.from_dict(d["arm"], base_dir)
    return TaskSuite(
        camera=camera,
        points_O=None if tag is not None else target["points_O"],
        tasks=tuple(tasks),
        meta=_meta(d, "meta"),
        arm=arm,
        tag=tag,
    )


def _format(path: Path) -> str:
    ext = path.suffix.lower()
    if ext == ".json":
        return "json"
    if ext in (".yaml", ".yml"):
        return "yaml"
    raise TaskFileError(f"{path}: unknown task file extension {ext!r} (use .json, .yaml, .yml)")


class _StrictYamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader (no tags that build Python objects), refusing a key given twice
    in one mapping (the safe loader keeps the last one silently)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":  # "<<: *base" may be overridden
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    duplicate = key in seen
                    seen.add(key)
                except TypeError:  # an unhashable key: the base class says so
                    break
                if duplicate:
                    mark = key_node.start_mark
                    raise ValueError(f"line {mark.line + 1}, column {mark.column + 1}: "
                                     f"duplicate key {key!r} (remove one)")
        return super().construct_mapping(node, deep=deep)


def _parse(text: str, fmt: str) -> Any:
    """The data of a task file's text, checked by :func:`vsdrake.jsonio.check_structure`."""
    if fmt == "json":
        return loads(text)
    try:
        data = yaml.load(text, Loader=_StrictYamlLoader)  # noqa: S506 (a safe loader)
    except yaml.YAMLError as e:
        raise ValueError(f"not YAML: {e}") from None
    except RecursionError:
        raise ValueError("lists and mappings nested too deeply to read") from None
    check_structure(data, max_values=max(YAML_MAX_EXPANSION, len(text)))
    return data


def load_tasks(source: str | os.PathLike | dict) -> TaskSuite:
    """Load and validate a task file (``.json``, ``.yaml``, ``.yml``) or an already-parsed dict.

    Parameters
    ----------
    source : str, os.PathLike or dict
        The file, or its parsed content.

    Returns
    -------
    TaskSuite
        The validated suite.

    Raises
    ------
    TaskFileError
        On any malformed content; the message names the file, and the task and the key (or
        the line and column, or the place in the data).
    """
    if isinstance(source, dict):
        with _context("task data"):
            check_structure(source)
        return _suite_from_dict(source)
    path = Path(source)
    fmt = _format(path)
    with _context(str(path)):
        try:
            text = read_text(path, TASK_FILE_MAX_BYTES)
        except OSError as e:
            raise ValueError(f"cannot read: {e.strerror or e}") from None
        return _suite_from_dict(_parse(text, fmt), path.parent)


def dump_task(task: Task, points_O=None) -> dict:
    """One task as a JSON/YAML-ready dict (defaults resolved; ``X_WO``/``camera``/``meta`` if
    set), as :func:`dump_tasks` writes it; a task made outside a suite, without its
    ``auxiliary_offset_C``, gets the default rule's from ``points_O``."""
    offset = task.auxiliary_offset_C
    if offset is None:
        offset = default_auxiliary_offset_C(task.X_OC_initial, points_O)
    d = {
        "name": task.name,
        "X_OC_initial": task.X_OC_initial.tolist(),
        "X_OC_desired": task.X_OC_desired.tolist(),
        "auxiliary_offset_C": offset.tolist(),
    }
    if task.X_WO is not None:
        d["X_WO"] = task.X_WO.tolist()
    if task.camera is not None:
        d["camera"] = task.camera.to_dict()
    if task.meta:
        d["meta"] = copy.deepcopy(task.meta)
    return d


def dump_target(suite: TaskSuite) -> dict:
    """The suite's ``target`` as a JSON/YAML-ready dict: the AprilTag, or the points."""
    if suite.tag is not None:
        return {"apriltag": suite.tag.to_dict()}
    return {"points_O": suite.points_O.tolist()}


def dump_tasks(suite: TaskSuite) -> dict:
    """The suite as a JSON/YAML-ready dict (defaults resolved; ``X_WO``/``camera`` if set)."""
    out = {
        "camera": suite.camera.to_dict(),
        "target": dump_target(suite),
        "tasks": [dump_task(t) for t in suite.tasks],
    }
    if suite.meta:
        out["meta"] = copy.deepcopy(suite.meta)
    if suite.arm is not None:
        out["arm"] = suite.arm.to_dict()
    return out


def _is_leaf(x: Any) -> bool:
    return x is None or isinstance(x, (bool, int, float, str))


def _json_text(obj: Any, level: int = 0) -> str:
    """Indented JSON with lists of scalars (matrix rows, vectors) kept on one line."""
    pad, end = "  " * (level + 1), "  " * level
    if isinstance(obj, dict) and obj:
        items = [f"{pad}{json.dumps(k)}: {_json_text(v, level + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + end + "}"
    if isinstance(obj, list) and obj and not all(map(_is_leaf, obj)):
        items = [pad + _json_text(v, level + 1) for v in obj]
        return "[\n" + ",\n".join(items) + "\n" + end + "]"
    return json.dumps(obj, allow_nan=False)


def save_tasks(suite: TaskSuite, path: str | os.PathLike) -> Path:
    """Write ``dump_tasks(suite)`` as JSON or YAML (by extension), atomically.

    Parameters
    ----------
    suite : TaskSuite
        The tasks.
    path : str or os.PathLike
        The file (``.json``, ``.yaml``, ``.yml``).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    data = dump_tasks(suite)
    if _format(path) == "json":
        text = _json_text(data) + "\n"
    else:
        text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    return write_text_atomic(path, text)
