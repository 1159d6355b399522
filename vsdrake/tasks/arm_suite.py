"""Arm suites: the built-in ``arm`` suite, and seeded random tasks over a table.

:func:`arm_suite` is generated here, shipped as ``vsdrake/data/tasks/arm.json`` and loaded with
``vsdrake.tasks.builtin.builtin_suite("arm")`` (``vsdrake tasks builtin arm``), like the other
built-in suites of :mod:`vsdrake.tasks.suites`. :func:`arm_random_suite` draws wide-workspace
tasks (``vsdrake tasks arm-random``): the target anywhere on the table in front of the arm.
"""

from __future__ import annotations

import numpy as np

from vsdrake.geometry import se3
from vsdrake.tasks.arm_spec import ArmSpec
from vsdrake.tasks.model import CameraModel, Task, TaskSuite
from vsdrake.tasks.suites import (
    DEFAULT_CAMERA,
    PAPER_CAMERA,
    canonical_suite,
    paper_suite,
    random_suite,
    square_target,
)

__all__ = ["ARM_TARGET_X_WO", "arm_suite", "arm_random_suite"]

#: Target pose of the arm suite: the target lies face up (``z_O = -z_W``, the camera looks
#: down at it) on a 0.1 m riser, 0.5 m in front of the arm base along ``x_W``, its x axis along
#: ``-y_W``. Chosen so that every task's camera path stays well inside the arm's workspace
#: (IK along the free-flying path: smallest singular value of the camera Jacobian >= 0.08,
#: joint-limit margin >= 0.4 rad) and that the real runs converge with joint-limit margins
#: >= 0.27 rad (``tests/diagrams/test_arm_suite.py``).
ARM_TARGET_X_WO = se3.pose(  # = Rz(-90 deg) Rx(180 deg), written exactly
    np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]), [0.5, 0.0, 0.1]
)
#: Scale factors of the arm suite: paper poses x 0.15 (0.4 m -> 0.06 m target), canonical
#: poses x 0.3 (0.2 m -> 0.06 m): the images are those of the unscaled tasks.
_ARM_PAPER_SCALE, _ARM_CANONICAL_SCALE = 0.15, 0.3


def _scaled(X: np.ndarray, s: float) -> np.ndarray:
    X = np.array(X, dtype=float)
    X[:3, 3] *= s
    return X


def arm_suite() -> TaskSuite:
    """Tasks for the camera on the 6-joint arm (``vsdrake run --plant arm``), in its workspace.

    A 0.06 m square target at :data:`ARM_TARGET_X_WO` (every task has this ``X_WO``), the
    pixel camera :data:`DEFAULT_CAMERA`. Scaling the translations of a task and the target by
    the same factor leaves every image unchanged, so the tasks are:

    * ``arm_sim1_scaled``: the paper's Simulation 1 scaled by 0.15 (the paper's camera, so the
      images are the paper's; the camera moves from 0.2 m to 0.66 m from the target);
    * ``arm_roll_180``: a 180 deg roll about the optical axis, fronto-parallel at 0.225 m;
    * ``arm_z_translation``, ``arm_orbit_x_45``, ``arm_visp_tutorial``,
      ``arm_lateral_shift``: the canonical suite's motions scaled by 0.3.
    """
    paper_file = paper_suite()
    paper = paper_file.task("paper_sim1")
    s = _ARM_PAPER_SCALE
    tasks = [
        Task(
            "arm_sim1_scaled",
            _scaled(paper.X_OC_initial, s),
            _scaled(paper.X_OC_desired, s),
            X_WO=ARM_TARGET_X_WO,
            camera=PAPER_CAMERA,
            meta={
                "description": f"paper Simulation 1 with translations and target x {s}",
                "source": f"{paper_file.meta['source']}, Simulation 1",
            },
        )
    ]
    canonical = canonical_suite()
    s = _ARM_CANONICAL_SCALE
    for name, arm_name in [
        ("rot_z_180", "arm_roll_180"),
        ("z_translation", "arm_z_translation"),
        ("orbit_x_45", "arm_orbit_x_45"),
        ("visp_tutorial", "arm_visp_tutorial"),
        ("lateral_shift", "arm_lateral_shift"),
    ]:
        t = canonical.task(name)
        tasks.append(
            Task(
                arm_name,
                _scaled(t.X_OC_initial, s),
                _scaled(t.X_OC_desired, s),
                X_WO=ARM_TARGET_X_WO,
                meta={"description": f"canonical '{name}' x {s}: {t.meta['description']}"},
            )
        )
    return TaskSuite(
        DEFAULT_CAMERA,
        square_target(0.4 * _ARM_PAPER_SCALE),
        tuple(tasks),
        meta={
            "description": "Tasks inside the workspace of the 6-joint arm (vsdrake/models/"
            "arm6.urdf, base at the world origin): scaled paper and canonical tasks, target "
            "0.5 m in front of the base.",
            "generator": "vsdrake.tasks.arm_suite.arm_suite",
        },
    )


def arm_random_suite(
    n: int,
    seed: int,
    *,
    arm: str | None = None,
    target_distance_m: tuple[float, float] = (0.3, 0.75),
    target_azimuth_deg: float = 45.0,
    table_z: float = 0.0,
    distance_m: tuple[float, float] = (0.2, 0.6),
    cone_deg: float = 65.0,
    roll_deg: float = 180.0,
    tilt_deg: float = 10.0,
    side_m: float = 0.06,
    camera: CameraModel | None = None,
) -> TaskSuite:
    """``n`` random arm tasks: the target anywhere on the table in front of the arm's base.

    The arm's base is at the world origin, standing on the table (top at ``z = table_z``).
    Each task's target (a square of side ``side_m``) lies face up on the table (``z_O =
    -z_W``) at a distance ``~ U(target_distance_m)`` from the base's vertical axis, azimuth
    ``~ U(-target_azimuth_deg, target_azimuth_deg)`` about ``x_W`` ("in front"), turned by
    ``~ U(-180, 180)`` deg about the vertical. The initial and desired views are those of
    :func:`~vsdrake.tasks.suites.random_suite` (same ``seed``): distance to the target
    ``~ U(distance_m)``, viewing direction uniform on the cap of half-angle ``cone_deg``
    about the target normal, roll ``~ U(-roll_deg, roll_deg)``, tilt ``~ U(0, tilt_deg)``.
    The target poses come from their own stream (``PCG64([seed, 18])``), so the views are the
    same as ``random_suite``'s for the seed.

    Parameters
    ----------
    n, seed : number of tasks, seed.
    arm : a shipped arm's name for the file's ``arm`` section, or None (none: arm6).
    target_distance_m, target_azimuth_deg, table_z : the target's placement [m], [deg], [m].
    distance_m, cone_deg, roll_deg, tilt_deg : the views (see ``random_suite``).
    side_m : the target's side [m].
    camera : the camera (default :data:`~vsdrake.tasks.suites.DEFAULT_CAMERA`).

    Returns
    -------
    TaskSuite (every task with its ``X_WO``; the draws in each task's ``meta["target"]``).

    Raises
    ------
    ValueError
        For invalid parameters (naming the ``vsdrake tasks arm-random`` option).
    """
    lo, hi = (float(x) for x in target_distance_m)
    _check_table_placement(lo, hi, target_azimuth_deg, side_m, table_z)
    views = random_suite(n, seed, distance_m=distance_m, cone_deg=cone_deg, roll_deg=roll_deg,
                         tilt_deg=tilt_deg, camera=camera, points_O=square_target(side_m))
    rng = np.random.Generator(np.random.PCG64([seed, 18]))
    tasks = []
    for i, t in enumerate(views.tasks):
        X_WO, target = _table_target(rng, (lo, hi), target_azimuth_deg, table_z)
        tasks.append(Task(f"arm_random_s{seed}_{i:04d}", t.X_OC_initial, t.X_OC_desired,
                          X_WO=X_WO, meta={**t.meta, "target": target}))
    meta = {
        **views.meta,
        "description": "Random arm tasks, the target on the table in front of the base; "
                       "distribution in arm_random_suite's docstring.",
        "generator": "vsdrake.tasks.arm_suite.arm_random_suite",
        "target_distance_m": [lo, hi],
        "target_azimuth_deg": float(target_azimuth_deg),
        "table_z": float(table_z),
        "side_m": float(side_m),
    }
    return TaskSuite(views.camera, views.points_O, tuple(tasks), meta=meta,
                     arm=None if arm is None else ArmSpec(arm))


def _check_table_placement(
    lo: float, hi: float, target_azimuth_deg: float, side_m: float, table_z: float
) -> None:
    """Refuse a bad target placement of :func:`arm_random_suite`, naming its option."""
    for key, option, need, value, holds in [
        ("target_distance_m", "--target-distance-min, --target-distance-max",
         "0 <= min <= max", [lo, hi], 0.0 <= lo <= hi),
        ("target_azimuth_deg", "--target-azimuth-deg", "in [0, 180]", target_azimuth_deg,
         0.0 <= target_azimuth_deg <= 180.0),
        ("side_m", "--side", "> 0", side_m, side_m > 0.0),
        ("table_z", "--table-z", "finite", table_z, bool(np.isfinite(table_z))),
    ]:  # fmt: skip
        if not holds:
            raise ValueError(f"arm_random_suite: {key} ({option}): must be {need}, got {value}")


def _table_target(
    rng: np.random.Generator, distance_m: tuple[float, float], azimuth_deg: float, table_z: float
) -> tuple[np.ndarray, dict]:
    """One target face up on the table, from three draws of ``rng``.

    Parameters
    ----------
    rng : numpy.random.Generator
        The targets' stream.
    distance_m : tuple of float
        ``(lo, hi)`` the range of the distance from the base's vertical axis [m].
    azimuth_deg : float
        The azimuth about ``x_W`` is ``~ U(-azimuth_deg, azimuth_deg)`` [deg].
    table_z : float
        The table top's height [m].

    Returns
    -------
    X_WO : numpy.ndarray
        (4, 4) the target pose in the world (``z_O = -z_W``, turned ``~ U(-180, 180)`` deg
        about the vertical).
    target : dict
        The draws: ``distance_m``, ``azimuth_deg``, ``yaw_deg``.
    """
    lo, hi = distance_m
    u = rng.random(3)
    r = lo + (hi - lo) * u[0]
    azimuth = np.deg2rad(azimuth_deg * (2.0 * u[1] - 1.0))
    yaw = np.pi * (2.0 * u[2] - 1.0)
    X_WO = se3.pose(
        se3.rotation_z(yaw) @ se3.rotation_x(np.pi),
        [r * np.cos(azimuth), r * np.sin(azimuth), table_z],
    )
    target = {
        "distance_m": float(r),
        "azimuth_deg": float(np.rad2deg(azimuth)),
        "yaw_deg": float(np.rad2deg(yaw)),
    }
    return X_WO, target
