"""The arm a task file (or the command line) asks for: its ``arm`` section (numpy only).

A task file may say which arm carries the camera::

    arm: {name: panda}                         # a shipped arm: arm6 (default) or panda
    arm: {urdf: my_arm.urdf,                   # or a URDF, its path relative to the task file
          base_frame: base_link,               #   the frame welded to the world (required)
          flange_frame: tool0,                 #   the frame the camera is welded to (required)
          X_FC: 4x4,                           # optional: camera pose in the flange frame
          X_WB: 4x4,                           # optional: base pose in the world (identity)
          config: {diffik_period: 0.005,       # optional: ArmConfig / ArmChecks settings
                   clearance_m: 0.02, ...}}

``vsdrake run --arm NAME|URDF --arm-base-frame F --arm-flange-frame F --arm-X-FC JSON
--arm-config KEY=VALUE`` gives the same on the command line; the command line wins key by key
(:meth:`ArmSpec.merged`), and ``--arm`` replaces the file's arm (its frames too). The
settings are checked against the arm model when a run starts
(:func:`vsdrake.diagrams.arm_model.arm_config_from_spec`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from vsdrake.geometry import se3
from vsdrake.tasks.validation import TaskFileError, _context, _Equal, _floats, _frozen, check_keys

__all__ = ["ARM_KEYS", "ARM_CONFIG_KEYS", "ArmSpec", "parse_arm_setting"]

#: The keys of an ``arm`` section.
ARM_KEYS = ("name", "urdf", "base_frame", "flange_frame", "X_FC", "X_WB", "config")
#: The keys of its ``config`` object: fields of ``ArmConfig`` and of its ``ArmChecks``
#: (kept equal to them by a test; the tasks layer does not import the arm model).
ARM_CONFIG_KEYS = (
    "time_step",
    "diffik_period",
    "kp",
    "kd",
    "gravity_compensation",
    "joint_velocity_limits",
    "joint_acceleration_limits",
    "ik_position_tolerance",
    "ik_rotation_tolerance",
    "ik_seeds",
    "ik_num_random_seeds",
    "ik_random_seed",
    "joint_centering_gain",
    # ArmChecks
    "position_tolerance_m",
    "rotation_tolerance_rad",
    "joint_limit_margin_rad",
    "min_manipulability",
    "clearance_m",
    "max_point_step_m",
    "check_collisions",
    "table_top_z",
    "table_size_m",
    "camera_size_m",
    "sight_radius_m",
    "sight_margin_rad",
)


def _pose(value: Any, key: str) -> np.ndarray:
    return _frozen(se3.validate_pose(_floats(value, key), key))


@dataclass(frozen=True, eq=False)
class ArmSpec(_Equal):
    """Which arm, with which frames, camera mount and settings (all optional).

    Attributes
    ----------
    arm : a shipped arm's name (``arm6``, ``panda``) or the path of a ``.urdf`` file
        (absolute once resolved), or None (keep the other spec's or the default, arm6).
    base_frame, flange_frame : frame names (required with a URDF).
    X_FC : (4, 4) camera pose in the flange frame, or None (the arm's default).
    X_WB : (4, 4) base pose in the world, or None (identity).
    config : ``ArmConfig`` / ``ArmChecks`` settings by name (:data:`ARM_CONFIG_KEYS`).
    """

    arm: str | None = None
    base_frame: str | None = None
    flange_frame: str | None = None
    X_FC: np.ndarray | None = None
    X_WB: np.ndarray | None = None
    config: dict = field(default_factory=dict)

    def __post_init__(self):
        for key in ("arm", "base_frame", "flange_frame"):
            value = getattr(self, key)
            if value is not None and (not isinstance(value, str) or not value):
                raise TaskFileError(f"{key}: expected a non-empty string, got {value!r}")
        for key in ("X_FC", "X_WB"):
            if getattr(self, key) is not None:
                object.__setattr__(self, key, _pose(getattr(self, key), key))
        if not isinstance(self.config, dict):
            raise TaskFileError(f"config: expected an object, got {type(self.config).__name__}")
        with _context("config"):
            check_keys(self.config, ARM_CONFIG_KEYS)
        object.__setattr__(self, "config", dict(self.config))

    @property
    def is_urdf(self) -> bool:
        """The arm is a URDF file (not a shipped arm's name)."""
        return self.arm is not None and self.arm.lower().endswith(".urdf")

    @classmethod
    def from_dict(cls, d: Any, base_dir: str | os.PathLike | None = None) -> ArmSpec:
        """An ``arm`` section of a task file.

        Parameters
        ----------
        d : the section (a dict with keys of :data:`ARM_KEYS`).
        base_dir : the task file's folder, which ``urdf`` is relative to (None: the working
            directory).

        Returns
        -------
        ArmSpec (the URDF path absolute).

        Raises
        ------
        TaskFileError
            Naming the key: unknown keys, both or a bad ``name``/``urdf``, a missing file or
            frame name, a bad pose.
        """
        if not isinstance(d, dict):
            raise TaskFileError(f"expected an object, got {type(d).__name__}")
        check_keys(d, ARM_KEYS)
        if "name" in d and "urdf" in d:
            raise TaskFileError("give either name (a shipped arm) or urdf, not both")
        arm = d.get("name")
        if "urdf" in d:
            urdf = d["urdf"]
            if not isinstance(urdf, str) or not urdf.lower().endswith(".urdf"):
                raise TaskFileError(f"urdf: expected the path of a .urdf file, got {urdf!r}")
            arm = os.path.abspath(os.path.join(os.fspath(base_dir or "."), urdf))
            if not os.path.isfile(arm):
                raise TaskFileError(f"urdf: {urdf!r}: no such file ({arm})")
            for key in ("base_frame", "flange_frame"):
                if not d.get(key):
                    raise TaskFileError(f"{key}: missing (required with urdf)")
        return cls(
            arm,
            d.get("base_frame"),
            d.get("flange_frame"),
            d.get("X_FC"),
            d.get("X_WB"),
            dict(d.get("config") or {}),
        )

    def to_dict(self) -> dict:
        """The ``arm`` section (a URDF as an absolute path)."""
        d: dict = {}
        if self.arm is not None:
            d["urdf" if self.is_urdf else "name"] = self.arm
        for key in ("base_frame", "flange_frame"):
            if getattr(self, key) is not None:
                d[key] = getattr(self, key)
        for key in ("X_FC", "X_WB"):
            if getattr(self, key) is not None:
                d[key] = getattr(self, key).tolist()
        if self.config:
            d["config"] = dict(self.config)
        return d

    def settings(self) -> dict:
        """The spec as plain JSON values for a run's ``settings`` and fingerprints: the
        ``arm`` section (:meth:`to_dict`, ``config`` keys sorted) and, for a URDF, the SHA-256
        of its content (``urdf_sha256``; ``None`` if it cannot be read), so that a changed
        URDF file changes the fingerprint (``--resume`` runs its tasks again). Files the URDF
        refers to (meshes) are not hashed.

        Returns
        -------
        dict
        """
        d = self.to_dict()
        if "config" in d:
            d["config"] = {k: d["config"][k] for k in sorted(d["config"])}
        if self.is_urdf:
            d["urdf_sha256"] = _file_sha256(self.arm)
        return d

    def merged(self, over: ArmSpec | None) -> ArmSpec:
        """This spec with another's settings on top (the command line's over the file's).

        Parameters
        ----------
        over : ArmSpec or None. A new ``arm`` replaces this one's arm and frames; frames,
            mounts and config keys given in ``over`` replace this one's.

        Returns
        -------
        ArmSpec
        """
        if over is None:
            return self
        base = self if over.arm is None else ArmSpec(config=dict(self.config))
        changes = {
            k: getattr(over, k)
            for k in ("arm", "base_frame", "flange_frame", "X_FC", "X_WB")
            if getattr(over, k) is not None
        }
        return replace(base, **changes, config={**base.config, **over.config})


def _file_sha256(path: str) -> str | None:
    """The SHA-256 of a file's bytes (hexadecimal), or None if it cannot be read."""
    import hashlib

    digest = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    except OSError:
        return None
    return digest.hexdigest()


def parse_arm_setting(text: str) -> tuple[str, Any]:
    """One ``--arm-config KEY=VALUE``.

    Parameters
    ----------
    text : ``KEY=VALUE``, VALUE in JSON or YAML syntax (``0.02``, ``[1, 2]``, ``false``).

    Returns
    -------
    (key, value)

    Raises
    ------
    ValueError
        Not ``KEY=VALUE``, an unknown key (the message lists the allowed ones), or a value
        that does not parse.
    """
    import yaml

    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ValueError(f"--arm-config {text!r}: expected KEY=VALUE")
    if key not in ARM_CONFIG_KEYS:
        raise ValueError(
            f"--arm-config {text!r}: unknown key {key!r} (allowed: {', '.join(ARM_CONFIG_KEYS)})"
        )
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError as err:
        raise ValueError(f"--arm-config {text!r}: cannot parse the value: {err}") from None
    return key, parsed
