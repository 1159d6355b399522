"""Generators of task suites: the paper, roll and canonical suites and seeded random suites.

The shipped files are written from these generators by :mod:`vsdrake.tasks.builtin` (the arm
suite by :mod:`vsdrake.tasks.arm_suite`).
"""

from __future__ import annotations

import numpy as np

from vsdrake.geometry import distortion, projection, se3
from vsdrake.tasks.model import (
    DEFAULT_AUXILIARY_OFFSET_FRACTION,
    CameraModel,
    Task,
    TaskSuite,
    auxiliary_pose,
    view_image,
)

__all__ = [
    "PAPER_CAMERA",
    "DEFAULT_CAMERA",
    "DEFAULT_POINTS_O",
    "square_target",
    "paper_suite",
    "roll_suite",
    "canonical_suite",
    "random_suite",
    "look_at_view_pose",
]

#: The paper's camera: f = 0.01 m, 0.01 m square sensor, metric image coordinates.
PAPER_CAMERA = CameraModel(K=projection.paper_intrinsics(0.01), image_bounds=[[-0.005, 0.005]] * 2)
#: Default pixel camera of the random and canonical suites: 1280 x 960 px, f = 800 px
#: (77 x 62 deg field of view) -- wide enough that a 0.2 m target at 0.5 m with 10 deg tilt,
#: any roll and a 60 deg viewing cone stays >= 8% of the image size inside the border.
DEFAULT_CAMERA = CameraModel(
    K=[[800.0, 0.0, 640.0], [0.0, 800.0, 480.0], [0.0, 0.0, 1.0]],
    image_bounds=[[0.0, 1280.0], [0.0, 960.0]],
)


def square_target(side_m: float) -> np.ndarray:
    """(4, 3) corners of a square of side ``side_m`` in the plane z_O = 0, centred at O,
    ordered (+,+), (-,+), (-,-), (+,-)."""
    h = side_m / 2.0
    return np.array([[h, h, 0.0], [-h, h, 0.0], [-h, -h, 0.0], [h, -h, 0.0]])


#: Default target of the random and canonical suites: a 0.2 m square (as in ViSP's tutorials).
DEFAULT_POINTS_O = square_target(0.2)


def _zyz_task(name, t_i, zyz_i, t_d, zyz_d, **kw) -> Task:
    meta = kw.pop("meta", {})
    meta["pose_zyz_deg"] = {
        "initial": {"t_m": list(t_i), "angles_deg": list(zyz_i)},
        "desired": {"t_m": list(t_d), "angles_deg": list(zyz_d)},
    }
    return Task(
        name,
        se3.pose_from_zyz_deg(t_i, zyz_i),
        se3.pose_from_zyz_deg(t_d, zyz_d),
        meta=meta,
        **kw,
    )


_PAPER = "Allotta & Fioravanti, '3D motion planning for IBVS tasks', Section VI"


def paper_suite() -> TaskSuite:
    """The paper's Simulations 1 and 2 (Section VI): f = 0.01 m, 0.01 m sensor, 0.4 m square.

    Poses are the camera in the object frame, ``R = Rz(phi) Ry(theta) Rz(psi)``
    (docs/method.md §13).
    Simulation 2's initial view reaches 20.3 mm, outside the stated 5 mm half-sensor, so
    ``paper_sim2`` overrides the image bounds to +-25 mm (see its ``note``).
    """
    sim2_cam = CameraModel(K=PAPER_CAMERA.K, image_bounds=[[-0.025, 0.025]] * 2)
    tasks = (
        _zyz_task(
            "paper_sim1",
            (-0.6, 0.7, -1.0),
            (-35, 40, 65),
            (1.5, 2.8, -3.0),
            (90, -50, 170),
            meta={"source": f"{_PAPER}, Simulation 1"},
        ),
        _zyz_task(
            "paper_sim2",
            (-0.4, 0.5, -0.1),
            (-25, 30, 35),
            (0.6, 1.8, -0.1),
            (90, -100, 20),
            camera=sim2_cam,
            meta={
                "source": f"{_PAPER}, Simulation 2",
                "note": "Differs from the paper: its initial view extends to 20.3 mm from the "
                "image centre, outside the stated 10 mm x 10 mm sensor, so this task "
                "uses image_bounds of +-25 mm (a 50 mm sensor at f = 10 mm) to hold all "
                "three views with margin.",
            },
        ),
    )
    return TaskSuite(
        PAPER_CAMERA,
        square_target(0.4),
        tasks,
        meta={
            "description": "The paper's two simulations, poses exactly as in Section VI.",
            "source": _PAPER,
            "generator": "vsdrake.tasks.suites.paper_suite",
        },
    )


def roll_suite() -> TaskSuite:
    """Pure rotations about the optical axis (90, 150, 170, 180 deg), fronto-parallel at 1 m.

    Same camera and target as the paper's Simulation 1; initial and desired positions coincide
    (0, 0, -1) m in O; the desired orientation is aligned with O, the initial one rolled.
    """
    tasks = tuple(
        _zyz_task(f"roll_{r:03d}", (0.0, 0.0, -1.0), (r, 0, 0), (0.0, 0.0, -1.0), (0, 0, 0))
        for r in (90, 150, 170, 180)
    )
    return TaskSuite(
        PAPER_CAMERA,
        square_target(0.4),
        tasks,
        meta={
            "description": "Rotation about the optical axis only (the classical IBVS "
            "'camera retreat' problem near 180 deg); camera and target of paper Simulation 1.",
            "generator": "vsdrake.tasks.suites.roll_suite",
        },
    )


def canonical_suite() -> TaskSuite:
    """Elementary motions in the spirit of ViSP's simulated-camera IBVS tutorials.

    Pixel camera :data:`DEFAULT_CAMERA`, 0.2 m square target, desired pose fronto-parallel at
    0.75 m (ViSP's ``cdMo``). ``visp_tutorial`` uses the initial pose of ViSP's
    ``tutorial-ibvs-4pts.cpp``: ``cMo = (0.15, -0.1, 1 m, thetau = (10, -10, 50) deg)``.
    """
    X_d = se3.pose(np.eye(3), [0.0, 0.0, -0.75])
    R45 = se3.rotation_x(np.deg2rad(45.0))
    tu = np.deg2rad([10.0, -10.0, 50.0])
    X_CO = se3.pose(
        se3.rotation_from_axis_angle(tu / np.linalg.norm(tu), np.linalg.norm(tu)), [0.15, -0.1, 1.0]
    )
    initial = {
        "z_translation": (se3.pose(np.eye(3), [0.0, 0.0, -1.5]), "pure z translation, 0.75 m"),
        "x_translation": (se3.pose(np.eye(3), [0.15, 0.0, -0.75]), "pure x translation, 0.15 m"),
        "rot_z_180": (
            se3.pose(se3.rotation_z(np.pi), [0.0, 0.0, -0.75]),
            "180 deg about the optical axis",
        ),
        "orbit_x_45": (
            se3.pose(R45, R45 @ [0.0, 0.0, -0.75]),
            "45 deg about the x axis through the target centre",
        ),
        "visp_tutorial": (
            se3.invert_pose(X_CO),
            "combined motion: initial pose of ViSP tutorial-ibvs-4pts.cpp",
        ),
        "lateral_shift": (
            se3.pose(np.eye(3), [0.3, -0.25, -0.75]),
            "translation parallel to the target plane, 0.39 m",
        ),
    }
    tasks = tuple(
        Task(name, X_i, X_d, meta={"description": text}) for name, (X_i, text) in initial.items()
    )
    return TaskSuite(
        DEFAULT_CAMERA,
        DEFAULT_POINTS_O,
        tasks,
        meta={
            "description": "Elementary motions (after ViSP's simulated IBVS examples); all "
            "views inside the image.",
            "generator": "vsdrake.tasks.suites.canonical_suite",
        },
    )


def look_at_view_pose(centre_O, distance, view_angle, view_azimuth, roll, tilt, tilt_azimuth):
    """Camera pose X_OC from the viewing parameters of :func:`random_suite` [m, rad].

    The camera centre is ``c = centre + distance * b`` with
    ``b = (sin a cos z, sin a sin z, -cos a)`` (a = ``view_angle`` from the target normal -z_O,
    z = ``view_azimuth``). ``R_look`` is the smallest rotation taking z_O to the ray
    ``-b`` (camera looking at the centre; ``R_look = I`` for a frontal view), and
    ``R_OC = R_look Rz(roll) Rot((cos t, sin t, 0), tilt)`` with t = ``tilt_azimuth``: the
    target centre is then seen ``tilt`` off the optical axis.
    """
    b = np.array(
        [
            np.sin(view_angle) * np.cos(view_azimuth),
            np.sin(view_angle) * np.sin(view_azimuth),
            -np.cos(view_angle),
        ]
    )
    R_look = se3.rotation_from_axis_angle(
        [np.sin(view_azimuth), -np.cos(view_azimuth), 0.0], view_angle
    )
    a = np.array([np.cos(tilt_azimuth), np.sin(tilt_azimuth), 0.0])
    R = R_look @ se3.rotation_z(roll) @ se3.rotation_from_axis_angle(a, tilt)
    return se3.pose(R, np.asarray(centre_O, dtype=float) + distance * b)


def random_suite(
    n: int,
    seed: int,
    *,
    distance_m: tuple[float, float] = (0.5, 3.0),
    cone_deg: float = 60.0,
    roll_deg: float = 180.0,
    tilt_deg: float = 10.0,
    camera: CameraModel | None = None,
    points_O: np.ndarray | None = None,
    margin_fraction: float = 0.02,
    max_tries: int = 1000,
    tilt_min_deg: float = 0.0,
) -> TaskSuite:
    """``n`` random tasks whose initial and desired views are drawn independently.

    Distribution of one view (all uniform draws independent, from
    ``numpy.random.Generator(PCG64(seed))`` in a fixed order, so the result is a pure function
    of the arguments); see :func:`look_at_view_pose` for the pose they define:

    * distance from the camera centre to the target centroid ``~ U(distance_m)`` [m];
    * viewing direction uniform (in solid angle) on the spherical cap of half-angle
      ``cone_deg`` about the target normal, on the camera side (z_O < 0):
      ``cos(view_angle) ~ U(cos(cone_deg), 1)``, ``view_azimuth ~ U(0, 360)`` deg;
    * roll about the optical axis ``~ U(-roll_deg, roll_deg)``, relative to the look-at frame
      (which equals O's axes for a frontal view);
    * tilt of the optical axis off the target centroid ``~ U(tilt_min_deg, tilt_deg)`` in a
      direction ``~ U(0, 360)`` deg (a positive ``tilt_min_deg`` puts the target near the
      border of the view).

    A view is rejected and redrawn if a point has depth <= 0 or lies within
    ``margin_fraction`` of the image size of the border (or outside); for the initial view the
    same holds for its auxiliary view (default offset rule). With the defaults (camera
    :data:`DEFAULT_CAMERA`, target :data:`DEFAULT_POINTS_O`) every draw is valid (worst case
    at 0.5 m: 8% of the image size inside), so no rejection happens.

    ``points_O`` must lie in the plane z_O = 0 (z_O is the normal, pointing into the object).
    The parameters and the number of rejected draws are stored in ``meta``; each task's
    draws in ``meta["sample"]`` (degrees, metres). Raises ``ValueError`` for invalid
    parameters or if ``max_tries`` draws of one view all fail.
    """
    camera = DEFAULT_CAMERA if camera is None else camera
    P = DEFAULT_POINTS_O if points_O is None else projection.validate_target_points(points_O)
    lo, hi = (float(x) for x in distance_m)
    _check_random_suite(n, lo, hi, cone_deg, roll_deg, tilt_deg, tilt_min_deg,
                        margin_fraction, max_tries, P)
    views = _ViewDraws(np.random.Generator(np.random.PCG64(seed)), camera, P, margin_fraction,
                       (lo, hi), cone_deg, roll_deg, (tilt_min_deg, tilt_deg), max_tries)
    tasks = []
    for i in range(n):
        X_i, s_i = views.draw(True, f"initial view for task {i}")
        X_d, s_d = views.draw(False, f"desired view for task {i}")
        tasks.append(
            Task(
                f"random_s{seed}_{i:04d}",
                X_i,
                X_d,
                meta={"sample": {"initial": s_i, "desired": s_d}},
            )
        )
    meta = {
        "description": "Random tasks; distribution in random_suite's docstring.",
        "generator": "vsdrake.tasks.suites.random_suite",
        "n": int(n),
        "seed": int(seed),
        "distance_m": [lo, hi],
        "cone_deg": float(cone_deg),
        "roll_deg": float(roll_deg),
        "tilt_deg": float(tilt_deg),
        **({"tilt_min_deg": float(tilt_min_deg)} if tilt_min_deg else {}),
        "margin_fraction": float(margin_fraction),
        "max_tries": int(max_tries),
        "auxiliary_offset_fraction": DEFAULT_AUXILIARY_OFFSET_FRACTION,
        "rejected_views": views.rejected,
    }
    return TaskSuite(camera, P, tuple(tasks), meta=meta)


def _check_random_suite(n, lo, hi, cone_deg, roll_deg, tilt_deg, tilt_min_deg,
                        margin_fraction, max_tries, P) -> None:
    """Raise ``ValueError`` naming the parameter and its ``vsdrake tasks random`` option."""
    # (parameter, its `vsdrake tasks random` option, requirement, value, holds)
    for key, option, need, value, holds in [
        ("n", "--n", ">= 1", n, n >= 1),
        ("distance_m", "--distance-min, --distance-max", "0 < min <= max", [lo, hi],
         0.0 < lo <= hi),
        ("cone_deg", "--cone-deg", "in [0, 90)", cone_deg, 0.0 <= cone_deg < 90.0),
        ("roll_deg", "--roll-deg", "in [0, 180]", roll_deg, 0.0 <= roll_deg <= 180.0),
        ("tilt_deg", "--tilt-deg", "in [0, 90)", tilt_deg, 0.0 <= tilt_deg < 90.0),
        ("tilt_min_deg", "--tilt-min-deg", "in [0, tilt_deg]", tilt_min_deg,
         0.0 <= tilt_min_deg <= tilt_deg),
        ("margin_fraction", "--margin", "in [0, 0.5)", margin_fraction,
         0.0 <= margin_fraction < 0.5),
        ("max_tries", "--max-tries", ">= 1", max_tries, max_tries >= 1),
    ]:
        if not holds:  # also False for NaN
            raise ValueError(f"random_suite: {key} ({option}): must be {need}, got {value}")
    if np.max(np.abs(P[:, 2])) > 1e-9 * np.max(np.abs(P)):
        raise ValueError("random_suite: points_O must lie in the plane z_O = 0")


class _ViewDraws:
    """The view draws of one :func:`random_suite`: six uniform numbers per draw, a view
    redrawn (and counted in ``rejected``) until it and, for an initial view, its auxiliary
    view see every point in front of the camera and inside the shrunk image bounds."""

    def __init__(self, rng, camera, P, margin_fraction, distance, cone_deg, roll_deg, tilt,
                 max_tries):
        self.rng, self.K, self.P, self.centre = rng, camera.K, P, P.mean(axis=0)
        self.lens = camera.distortion  # the points must be on the sensor: distorted
        self.bounds = camera.image_bounds + np.outer(margin_fraction * camera.image_size,
                                                     [1.0, -1.0])
        self.margin_fraction, self.distance, self.max_tries = margin_fraction, distance, max_tries
        self.cos_cone, self.roll_deg, self.tilt = np.cos(np.deg2rad(cone_deg)), roll_deg, tilt
        self.rejected = 0
        self.why = {"behind": 0, "outside": 0}  # rejections of the current view, by reason

    def ok(self, X_OC) -> bool:
        try:
            p = view_image(self.K, X_OC, self.P)
        except ValueError:
            self.why["behind"] += 1
            return False
        if self.lens is not None:
            p = distortion.distort_pixels(p, self.K, self.lens)
        if not np.all(projection.inside_bounds(p, self.bounds)):
            self.why["outside"] += 1
            return False
        return True

    def sample(self) -> dict:
        """One draw of the viewing parameters (degrees, metres)."""
        (lo, hi), (tilt_min, tilt_max) = self.distance, self.tilt
        u = self.rng.random(6)
        s = {
            "distance_m": lo + (hi - lo) * u[0],
            "view_angle_deg": float(np.rad2deg(np.arccos(1.0 - (1.0 - self.cos_cone) * u[1]))),
            "view_azimuth_deg": 360.0 * u[2],
            "roll_deg": self.roll_deg * (2.0 * u[3] - 1.0),
            "tilt_deg": tilt_min + (tilt_max - tilt_min) * u[4],
            "tilt_azimuth_deg": 360.0 * u[5],
        }
        return {k: float(v) for k, v in s.items()}

    def draw(self, with_auxiliary: bool, what: str):
        """``(X_OC, parameters)`` of the first valid draw (``ValueError`` after max_tries)."""
        self.why.update(behind=0, outside=0)
        for _ in range(self.max_tries):
            s = self.sample()
            X = look_at_view_pose(self.centre, s["distance_m"], *np.deg2rad(list(s.values())[1:]))
            offset = [DEFAULT_AUXILIARY_OFFSET_FRACTION * s["distance_m"], 0.0, 0.0]
            if self.ok(X) and (not with_auxiliary or self.ok(auxiliary_pose(X, offset))):
                return X, s
            self.rejected += 1
        lo = self.distance[0]
        raise ValueError(
            f"random_suite: no valid {what} in {self.max_tries} draws (--max-tries): "
            f"{self.why['outside']} with a point outside the image or within --margin "
            f"{self.margin_fraction:g} of its border, {self.why['behind']} with a point behind "
            "the camera (counting the auxiliary view of initial views); the field of view is "
            f"too small for the target at --distance-min {lo:g} m, or --cone-deg / --tilt-deg "
            "too large"
        )
