"""Which arm carries the camera: the shipped arms by name, or any URDF with its frame names.

An :class:`ArmDescription` is what vsdrake needs to know of an arm beyond its URDF: the base
frame (welded to the world at ``ArmConfig.X_WB``), the flange frame (the camera is welded to it
at ``X_FC``), a home posture (the first IK seed and, for redundant arms, the nominal posture
the differential IK is drawn to), further IK seeds, and tuned PD gains if any. Joint position,
velocity and acceleration limits are not part of it: they are read from the URDF (Drake's
parser: ``<limit lower upper velocity effort drake:acceleration>``).

Shipped arms (:data:`ARMS`, ``--arm NAME``):

* ``arm6``: the 6-joint arm with UR5e kinematics (``vsdrake/models/arm6.urdf``);
* ``panda``: a 7-joint arm with Franka Emika Panda's published kinematics and limits
  (``vsdrake/models/panda.urdf``), redundancy resolved towards Franka's "ready" posture.

Any other URDF: :func:`arm_description` with the file's path and frame names.
"""

from __future__ import annotations

import dataclasses
import os
from importlib import resources

import numpy as np

from vsdrake.geometry.se3 import validate_pose

__all__ = [
    "ArmChecks",
    "ArmDescription",
    "ARMS",
    "ARM6",
    "PANDA",
    "arm_description",
    "model_path",
]


def model_path(file_name: str) -> str:
    """File path of a model shipped in ``vsdrake/models``."""
    return str(resources.files("vsdrake").joinpath("models", file_name))


def _matrix(X) -> tuple:
    return tuple(tuple(float(x) for x in row) for row in np.asarray(X, dtype=float))


def _vector(q) -> tuple | None:
    return None if q is None else tuple(float(x) for x in np.asarray(q, dtype=float).ravel())


def _default_X_FC() -> tuple:
    X = np.eye(4)
    X[2, 3] = 0.05
    return _matrix(X)


@dataclasses.dataclass(frozen=True)
class ArmDescription:
    """An arm: its URDF, frame names and the settings that cannot be read from the URDF.

    Frozen and hashable (arrays are stored as tuples), so models built from it can be cached.

    Attributes
    ----------
    name : short name (``"arm6"``, ``"panda"``, or the URDF's file stem).
    urdf : path of the URDF file.
    base_frame : name of the frame welded to the world at ``ArmConfig.X_WB``.
    flange_frame : name of the frame the camera is welded to (at ``ArmConfig.X_FC``).
    X_FC : (4, 4) nested tuple, the default camera pose in the flange frame.
    home_positions : (n,) the first IK seed; for a redundant arm also the nominal posture of
        the differential IK. None: the middle of each joint's range (0 for ranges wider than
        2 pi).
    seed_positions : further IK seeds, each (n,).
    base_yaw_offset : if not None, every seed's first joint is set to
        ``atan2(y, x) + base_yaw_offset`` of the camera position in the base frame (the first
        joint turns about the base z axis, and at ``q_1 = 0`` the arm reaches along the
        azimuth ``-base_yaw_offset``), so that the seeds reach towards the camera.
    kp, kd : (n,) tuned PD gains [N m / rad], [N m s / rad], or None (from the mass matrix at
        the initial posture, see :func:`vsdrake.diagrams.arm_plant.make_arm_camera_plant`).
    joint_centering_gain : gain [1/s] of the null-space motion towards ``home_positions``
        (only redundant arms have a null space; 0: none).
    """

    name: str
    urdf: str
    base_frame: str
    flange_frame: str
    X_FC: tuple = dataclasses.field(default_factory=_default_X_FC)
    home_positions: tuple | None = None
    seed_positions: tuple = ()
    base_yaw_offset: float | None = None
    kp: tuple | None = None
    kd: tuple | None = None
    joint_centering_gain: float = 0.0

    def __post_init__(self):
        for key in ("name", "urdf", "base_frame", "flange_frame"):
            value = getattr(self, key)
            if not isinstance(value, str) or not value:
                raise ValueError(f"ArmDescription.{key}: must be a non-empty string, got {value!r}")
        X = validate_pose(np.asarray(self.X_FC, dtype=float), "X_FC")
        object.__setattr__(self, "X_FC", _matrix(X))
        for key in ("home_positions", "kp", "kd"):
            object.__setattr__(self, key, _vector(getattr(self, key)))
        object.__setattr__(self, "seed_positions", tuple(_vector(q) for q in self.seed_positions))
        if not (np.isfinite(self.joint_centering_gain) and self.joint_centering_gain >= 0.0):
            raise ValueError(
                "ArmDescription.joint_centering_gain: must be >= 0, got "
                f"{self.joint_centering_gain}"
            )

    @property
    def X_FC_matrix(self) -> np.ndarray:
        """``X_FC`` as a (4, 4) array."""
        return np.array(self.X_FC)

    def replace(self, **changes) -> ArmDescription:
        """A copy with some attributes changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


#: A "camera looking down" posture of arm6 [rad] (flange z = -z_W, elbow up).
ARM6_HOME = (0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0)

#: The 6-joint arm with the published UR5e kinematics (``vsdrake/models/arm6.urdf``). Seeds:
#: the home posture and one on the other elbow branch, both looking down, base aimed at the
#: camera (at q_1 = 0 the arm reaches along -x_B). Gains: natural frequencies 70-100 rad/s
#: (160 rad/s for the light last joint), damping ratio about 1 at the home posture.
ARM6 = ArmDescription(
    name="arm6",
    urdf=model_path("arm6.urdf"),
    base_frame="base_link",
    flange_frame="flange",
    home_positions=ARM6_HOME,
    seed_positions=((0.0, 0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0),),
    base_yaw_offset=np.pi,
    kp=(6000.0, 12000.0, 5000.0, 150.0, 50.0, 10.0),
    kd=(150.0, 300.0, 130.0, 4.0, 1.2, 0.2),
)

#: Franka's "ready" posture [rad]: flange pointing down 0.3 m in front of the base, every joint
#: well inside its range.
PANDA_READY = (0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4)

#: The 7-joint arm with Franka Emika Panda's published kinematics and limits
#: (``vsdrake/models/panda.urdf``; flange ``panda_link8``). Seeds: the ready posture and a
#: lower, more stretched one, base aimed at the camera (at q_1 = 0 the arm reaches along +x_B).
#: The null space is drawn to the ready posture with a gain of 2/s (a time constant of 0.5 s,
#: short against the 2-10 s of a plan, slow against the 200 Hz command).
PANDA = ArmDescription(
    name="panda",
    urdf=model_path("panda.urdf"),
    base_frame="panda_link0",
    flange_frame="panda_link8",
    home_positions=PANDA_READY,
    seed_positions=((0.0, 0.3, 0.0, -1.8, 0.0, 2.1, np.pi / 4),),
    base_yaw_offset=0.0,
    joint_centering_gain=2.0,
)

#: The shipped arms by name (``--arm NAME``).
ARMS = {"arm6": ARM6, "panda": PANDA}


def arm_description(
    arm: str | os.PathLike | ArmDescription | None = None,
    *,
    base_frame: str | None = None,
    flange_frame: str | None = None,
    X_FC=None,
    joint_centering_gain: float | None = None,
) -> ArmDescription:
    """The description of a shipped arm (by name) or of a URDF file (by path).

    Parameters
    ----------
    arm : a name of :data:`ARMS`, a path to a ``.urdf`` file, an ``ArmDescription``, or None
        (``arm6``).
    base_frame, flange_frame : frame names; required for a URDF file, optional overrides for a
        shipped arm.
    X_FC : (4, 4) camera pose in the flange frame (None: the description's default, 0.05 m
        along the flange z axis).
    joint_centering_gain : override of the null-space gain [1/s] (None: the description's;
        a URDF arm: 1/s).

    Returns
    -------
    ArmDescription

    Raises
    ------
    ValueError
        An unknown name, a missing URDF file, or a URDF without its frame names.
    """
    if isinstance(arm, ArmDescription):
        desc = arm
    elif arm is None or str(arm) in ARMS:
        desc = ARMS["arm6" if arm is None else str(arm)]
    else:
        path = os.fspath(arm)
        if not path.lower().endswith(".urdf"):
            raise ValueError(f"unknown arm {path!r}: give one of {', '.join(ARMS)} or a .urdf file")
        if not os.path.isfile(path):
            raise ValueError(f"arm URDF {path!r}: no such file")
        if not base_frame or not flange_frame:
            raise ValueError(
                f"arm URDF {path!r}: give the names of its base and flange frames "
                "(--arm-base-frame, --arm-flange-frame; base_frame, flange_frame in a task file)"
            )
        stem = os.path.splitext(os.path.basename(path))[0] or "arm"
        desc = ArmDescription(
            stem, os.path.abspath(path), base_frame, flange_frame, joint_centering_gain=1.0
        )
    changes = {
        key: value
        for key, value in (
            ("base_frame", base_frame),
            ("flange_frame", flange_frame),
            ("X_FC", X_FC),
            ("joint_centering_gain", joint_centering_gain),
        )
        if value is not None
    }
    return desc.replace(**changes) if changes else desc


@dataclasses.dataclass(frozen=True)
class ArmChecks:
    """Thresholds of the checks that refuse, before moving, what the arm cannot do
    (:mod:`vsdrake.diagrams.arm_feasibility`); the reasons for each value are in that module.

    Attributes
    ----------
    position_tolerance_m, rotation_tolerance_rad : a pose counts as reached when the camera is
        this close to it (IK and path tracking).
    joint_limit_margin_rad : the path must keep every joint this far inside its limits.
    min_manipulability : the smallest singular value of the camera Jacobian (rad/s and m/s
        per rad/s of joint speed) allowed along the path.
    clearance_m : the smallest signed distance allowed along the path between the arm (and
        the camera) and the table, the target, or another non-adjacent link.
    max_point_step_m : the path is refined until no point of the arm moves more than this
        between two checked samples (half the clearance: no contact can hide between them).
    check_collisions : False skips the clearance check (the arm's URDF has no collision
        geometry, or the scene is not modelled).
    table_top_z : height [m] of the table top in the world (None: the base frame's
        ``z = 0`` plane, the arm standing on the table).
    table_size_m : edge of the square table [m], centred under the base.
    camera_size_m : ``(width, height, depth)`` of the camera housing, a box behind the
        camera's origin along its optical axis (collision geometry on the flange).
    sight_radius_m : if not None, the lines of sight from the camera to the target points
        must keep the arm's links out of the cone to a disc of this radius [m] (the rendered
        camera's discs: a hidden disc is a lost target); None: not checked.
    sight_margin_rad : the clear border the disc detector needs around each disc, as an angle
        [rad] (its pixel margin over the focal length in pixels): the cone's radius at a disc
        ``L`` metres from the camera is ``sight_radius_m + sight_margin_rad * L``.
    """

    position_tolerance_m: float = 1e-4
    rotation_tolerance_rad: float = 1e-3
    joint_limit_margin_rad: float = 0.02
    min_manipulability: float = 0.005
    clearance_m: float = 0.005
    max_point_step_m: float = 0.0025
    check_collisions: bool = True
    table_top_z: float | None = None
    table_size_m: float = 2.0
    camera_size_m: tuple = (0.05, 0.04, 0.04)
    sight_radius_m: float | None = None
    sight_margin_rad: float = 0.0

    def __post_init__(self):
        for key in (
            "position_tolerance_m",
            "rotation_tolerance_rad",
            "max_point_step_m",
            "table_size_m",
        ):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0.0):
                raise ValueError(f"ArmChecks.{key}: must be > 0, got {value!r}")
        for key in ("joint_limit_margin_rad", "min_manipulability", "clearance_m",
                    "sight_margin_rad"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0.0):
                raise ValueError(f"ArmChecks.{key}: must be >= 0, got {value!r}")
        if self.sight_radius_m is not None and not (
            np.isfinite(self.sight_radius_m) and self.sight_radius_m >= 0.0
        ):
            raise ValueError(f"ArmChecks.sight_radius_m: must be >= 0, got {self.sight_radius_m}")
        size = tuple(float(x) for x in self.camera_size_m)
        if len(size) != 3 or not all(np.isfinite(x) and x > 0.0 for x in size):
            raise ValueError(f"ArmChecks.camera_size_m: three sizes > 0, got {self.camera_size_m}")
        object.__setattr__(self, "camera_size_m", size)
