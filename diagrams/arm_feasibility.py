"""Refuse, before anything moves, what the arm cannot do: reach, limits, singularity, collision.

The set-up of an arm task knows the camera poses the run will ask of the arm: the initial and
desired poses, and the planned path at the true scale (set-up may use ground truth for the
plant). :func:`check_camera_path` follows such a list of camera poses ``X_WC`` with the arm
the way its resolved-rate controller will, and returns the first sample that fails and why;
:func:`check_camera_pose` checks one pose; :func:`check_arm_task` does both for a task and
raises :class:`ArmRefusal`. They are functions of an
:class:`~vsdrake.diagrams.arm_workcell.ArmModel` (the arm, its camera mount, the table and the
target, built once) and the poses.

The rules (thresholds in :class:`~vsdrake.diagrams.arm_description.ArmChecks`):

* **reach**: a pose is reachable when Drake's ``InverseKinematics`` (joint limits as bounds,
  several seeds; :func:`~vsdrake.diagrams.arm_model.solve_camera_ik`) puts the camera within
  1e-6 m and 1e-5 rad of it. Along a path the arm cannot jump between IK branches: each
  sample is reached from the previous joint positions by resolved-rate steps (Drake's
  ``DoDifferentialInverseKinematics``, the controller's own solve, null-space centering
  included), so the check follows the branch the real arm follows from its initial posture.
  A sample not reached within ``position_tolerance_m`` / ``rotation_tolerance_rad`` with no
  joint at a limit is out of reach;
* **joint limits**: the path must keep every joint ``joint_limit_margin_rad`` (0.02 rad)
  inside its URDF limits: the controller brakes before a limit and its feedback corrections
  around the plan need a little room;
* **singularity**: the manipulability measure is ``sigma_min(J)``, the smallest singular value
  of the camera's 6 x n Jacobian (rows ``[omega; v]`` in SI units, i.e. the linear part
  normalised by a length of 1 m, about the arms' reach): the smallest camera speed (rad/s,
  m/s) one unit of joint speed buys in the worst direction, so a twist ``V`` needs joint
  speeds up to ``|V| / sigma_min``. Yoshikawa's ``sqrt(det(J J^T))`` is the product of all
  six singular values: it mixes units, shrinks for a whole slender arm without saying which
  direction is lost, and has no speed meaning, so it is reported (``PathReport.yoshikawa``)
  but not used. Threshold ``min_manipulability`` = 0.005: in the measured wide-workspace
  suite (36 tasks of ``vsdrake tasks arm-random``, seeds 1-3, arm6) the path closest to a
  singularity that still converged started at ``sigma_min`` = 0.0076 (the wrist above the
  base axis) with the base joint at 85% of its speed limit in the simulation; the joint speed
  scales as ``1 / sigma_min``, so below about 0.0065 the same motion saturates the joints
  and the arm falls behind the reference. Every other converged path kept ``sigma_min`` >=
  0.046; a path through a singularity (``sigma_min`` -> 0) is refused;
* **collision**: the arm (its URDF collision geometry), the camera housing
  (``camera_size_m``, a box behind the camera origin) and the scene — a table under the base
  (top at the base's ``z = 0`` plane unless ``table_top_z``) and the target board (the
  target's points with a margin, and a riser under it down to the table when the target
  lies flat above the table) — must keep a signed distance of at least ``clearance_m``
  (5 mm) along the path (SceneGraph ``ComputeSignedDistancePairwiseClosestPoints``). The
  arm follows the planned camera path to about a millimetre (camera paths of the arm and of
  the free-flying camera differ by <= 0.6 mm on the built-in arm suite) and the link
  geometry is an envelope of the links, so 5 mm is margin enough without refusing paths
  that pass links close by. Pairs of adjacent links are filtered (Drake's default for bodies
  joined by a joint or a weld, which also filters the base against the table); pairs of the
  arm's links closer than the clearance in the arm's home posture (a compact wrist) are
  filtered too. The path is refined (geodesic interpolation of the camera pose) until no
  point of the arm moves more than ``max_point_step_m`` (half the clearance) between two
  checked samples, so no contact can hide between samples.

* **occlusion** (only with ``sight_radius_m``, set for the rendered camera to the discs'
  radius): at every checked sample (the refined ones too: a link sweeps through a line of
  sight between two given samples, 0.2 s apart on a typical plan, unseen by them) no link
  may come into the cone from the camera to a target disc, where it would hide the disc
  from the detector, widened by
  ``sight_margin_rad``: the detector needs a clear border of a few pixels around each disc
  (a link that grazes a disc's rim joins or bites its blob, and the disc is lost), so the
  rendered camera's check keeps :data:`~vsdrake.setup.disc_board.DISC_BORDER_MARGIN_PX`
  over the focal length in pixels of angle around each disc, ``sight_margin_rad * L``
  metres at a disc ``L`` metres away.

The initial pose must be reachable (the plant starts there). The desired pose is refused
for reach when Drake's IK finds no solution and no candidate path reaches it either (the IK
is local: a path followed from the initial posture may find a solution its seeds miss).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence

import numpy as np
from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsStatus
from vsdrake.diagrams.arm_model import UnreachableError, solve_camera_ik
from vsdrake.diagrams.arm_systems import diffik_parameters, solve_differential_ik
from vsdrake.diagrams.arm_workcell import ArmModel, ArmScene

from vsdrake.geometry.se3 import (
    axis_angle_from_rotation,
    pose,
    rotation_from_axis_angle,
    validate_pose,
)

__all__ = [
    "ArmRefusal",
    "ArmScene",
    "ArmModel",
    "PathFailure",
    "PathReport",
    "REFUSAL_KINDS",
    "check_camera_pose",
    "check_camera_path",
    "check_arm_task",
    "ArmTaskCheck",
    "interpolate_poses",
]

_log = logging.getLogger(__name__)

#: The reasons of a refusal.
REFUSAL_KINDS = ("reach", "joint_limit", "singularity", "collision", "occlusion")
#: How far beyond the sight cones [m] their slack is measured (a refined path sample is not
#: checked for occlusion while the arm and the camera moved less than the slack).
SIGHT_LOOK_M = 0.02
#: Longest joint step [rad] of one resolved-rate iteration of the path check.
_MAX_ITERATION_STEP = 0.2
#: Iterations allowed to reach one sample.
_MAX_ITERATIONS = 40
#: A joint this close to its (margin-shrunk) limit [rad] counts as at the limit (the QP meets
#: its bounds to the solver's tolerance).
_AT_LIMIT = 1e-3


class ArmRefusal(UnreachableError):
    """The arm cannot do what the task asks; raised at set-up, before anything moves.

    Attributes
    ----------
    kind : one of :data:`REFUSAL_KINDS`.
    where : what failed, e.g. ``"desired pose"`` or ``"path sample 17 of 41"``.
    on_path : the failure is on a path (another candidate path may work), not at the
        initial or desired pose.
    details : JSON-ready dict (kind, where, and what is known: sample, t, p_WC, joints,
        pair, values and thresholds; per candidate path when several were tried).
    """

    def __init__(
        self,
        message: str,
        kind: str,
        where: str,
        *,
        on_path: bool = False,
        details: dict | None = None,
    ):
        super().__init__(message)
        self.kind, self.where, self.on_path = kind, where, on_path
        self.details = {"kind": kind, "where": where, **(details or {})}


@dataclasses.dataclass(frozen=True)
class PathFailure:
    """The first sample of a path the arm cannot do.

    Attributes
    ----------
    index : index of the given pose (for a refined sample: of the next given pose).
    fraction : where between pose ``index - 1`` and ``index`` (1: at pose ``index``).
    kind : one of :data:`REFUSAL_KINDS`.
    message : why, naming the sample, the camera position and the joints or geometry.
    details : JSON-ready dict of the numbers in the message.
    """

    index: int
    fraction: float
    kind: str
    message: str
    details: dict


@dataclasses.dataclass(frozen=True)
class PathReport:
    """The outcome of :func:`check_camera_path`.

    Attributes
    ----------
    failure : the first failing sample, or None (the arm can follow the path).
    q : (S, n) joint positions at the checked samples up to the failure [rad].
    sample : (S,) position of each checked sample along the given list (``k - 1 + f``).
    manipulability : (S,) ``sigma_min`` of the camera Jacobian.
    yoshikawa : (S,) ``sqrt(det(J J^T))`` (reported, not used).
    clearance : (S,) smallest signed distance [m] of an unfiltered pair (capped at the
        clearance plus 5 cm; ``inf`` without collision checks).
    joint_margin : (S,) smallest distance of a joint to its limit [rad].
    """

    failure: PathFailure | None
    q: np.ndarray
    sample: np.ndarray
    manipulability: np.ndarray
    yoshikawa: np.ndarray
    clearance: np.ndarray
    joint_margin: np.ndarray

    @property
    def ok(self) -> bool:
        """The arm can follow the whole path."""
        return self.failure is None


def interpolate_poses(X_a: np.ndarray, X_b: np.ndarray, fractions) -> list[np.ndarray]:
    """Poses between ``X_a`` and ``X_b`` (4, 4): straight line of the origin, geodesic rotation.

    Parameters
    ----------
    X_a : numpy.ndarray
        (4, 4) the pose at fraction 0.
    X_b : numpy.ndarray
        (4, 4) the pose at fraction 1.
    fractions : iterable of float
        Fractions in [0, 1].

    Returns
    -------
    list of numpy.ndarray
        (4, 4) poses, one per fraction.
    """
    u, th = axis_angle_from_rotation(X_a[:3, :3].T @ X_b[:3, :3])
    return [
        pose(
            X_a[:3, :3] @ rotation_from_axis_angle(u, f * th),
            (1.0 - f) * X_a[:3, 3] + f * X_b[:3, 3],
        )
        for f in fractions
    ]


def _pose_error(X: np.ndarray, X_target: np.ndarray) -> np.ndarray:
    """``[theta u; dp]`` (6,) in W, from ``X`` to ``X_target``."""
    u, th = axis_angle_from_rotation(X_target[:3, :3] @ X[:3, :3].T)
    return np.concatenate([th * u, X_target[:3, 3] - X[:3, 3]])


def _fmt(x) -> str:
    return "[" + ", ".join(f"{v:.3f}" for v in np.ravel(x)) + "]"


@dataclasses.dataclass
class _Sample:
    """Where a checked sample is, for the messages."""

    index: int
    fraction: float
    count: int
    t: float | None

    @property
    def label(self) -> str:
        where = (
            f"path sample {self.index} of {self.count}"
            if self.fraction >= 1.0
            else f"path between samples {self.index - 1} and {self.index} of {self.count} "
            f"(fraction {self.fraction:.3f})"
        )
        return where + ("" if self.t is None else f", t = {self.t:.2f} s")


def _step_towards(
    arm: ArmModel, q: np.ndarray, X_target: np.ndarray, lower, upper, centering: float
) -> tuple[np.ndarray, bool, object]:
    """Resolved-rate iterations from ``q`` towards ``X_target`` (Drake's differential IK with
    the position limits ``lower``/``upper``, null-space centering ``centering`` [1/step] in the
    first iteration); ``(q, reached, status)``."""
    checks, plant, ctx = arm.checks, arm.plant, arm.plant_context
    lower = np.minimum(lower, q)  # a joint already in the margin may stay where it is
    upper = np.maximum(upper, q)
    status = None
    for it in range(_MAX_ITERATIONS):
        e = _pose_error(arm.camera_pose(q), X_target)
        if (
            np.linalg.norm(e[3:]) <= checks.position_tolerance_m
            and np.linalg.norm(e[:3]) <= checks.rotation_tolerance_rad
        ):
            return q, True, status
        step = np.full(arm.n, _MAX_ITERATION_STEP)
        params = diffik_parameters(
            arm.n,
            1.0,
            (lower, upper),
            (-step, step),
            None,
            arm.q_home,
            centering if it == 0 else 0.0,
        )
        plant.SetVelocities(ctx, np.zeros(arm.n))
        result = solve_differential_ik(plant, ctx, e, arm.camera_frame, params)
        status = result.status
        if result.joint_velocities is None:
            return q, False, status
        dq = np.asarray(result.joint_velocities).ravel()
        if status == DifferentialInverseKinematicsStatus.kStuck and np.linalg.norm(dq) < 1e-9:
            return q, False, status
        q = np.clip(q + dq, lower, upper)
    e = _pose_error(arm.camera_pose(q), X_target)
    ok = (
        np.linalg.norm(e[3:]) <= checks.position_tolerance_m
        and np.linalg.norm(e[:3]) <= checks.rotation_tolerance_rad
    )
    return q, ok, status


def _unreached(arm: ArmModel, q, X_target, lower, upper, where: _Sample) -> tuple[str, str, dict]:
    """Why a sample was not reached: a joint at its (margin-shrunk) limit, or reach."""
    e = _pose_error(arm.camera_pose(q), X_target)
    dp, dr = float(np.linalg.norm(e[3:])), float(np.linalg.norm(e[:3]))
    at_low = np.flatnonzero(q <= lower + _AT_LIMIT)
    at_high = np.flatnonzero(q >= upper - _AT_LIMIT)
    p = _fmt(X_target[:3, 3])
    details = {"residual_m": dp, "residual_rad": dr, "p_WC": X_target[:3, 3].tolist()}
    if at_low.size or at_high.size:
        joints = _joint_names(arm)
        parts = [f"{joints[j]} at its lower limit {arm.lower[j]:.4g} rad" for j in at_low]
        parts += [f"{joints[j]} at its upper limit {arm.upper[j]:.4g} rad" for j in at_high]
        details["joints"] = [joints[j] for j in [*at_low, *at_high]]
        return (
            "joint_limit",
            (
                f"the arm cannot reach {where.label} (camera at p_W = {p} m) within its joint "
                f"limits: {', '.join(parts)} (margin {arm.checks.joint_limit_margin_rad:g} rad) "
                f"stops it {dp:.3g} m, {dr:.3g} rad short"
            ),
            details,
        )
    return (
        "reach",
        (
            f"the arm cannot reach {where.label} (camera at p_W = {p} m): it gets no closer than "
            f"{dp:.3g} m, {dr:.3g} rad (tolerance {arm.checks.position_tolerance_m:g} m, "
            f"{arm.checks.rotation_tolerance_rad:g} rad)"
        ),
        details,
    )


def _joint_names(arm: ArmModel) -> list[str]:
    names = [""] * arm.n
    for j in arm.plant.GetJointIndices(arm.model):
        joint = arm.plant.get_joint(j)
        if joint.num_positions() == 1:
            names[joint.position_start()] = joint.name()
    return names


def _sample_failure(
    arm: ArmModel, q: np.ndarray, X: np.ndarray, where: _Sample, values: dict,
    sight: dict | None = None,
) -> tuple[str, str, dict] | None:
    """Singularity, collision or occlusion at a reached sample (and its values into
    ``values``; ``sight``: the state of the occlusion check along a path)."""
    checks = arm.checks
    J = arm.jacobian(q)
    sv = np.linalg.svd(J, compute_uv=False)
    values["manipulability"] = float(sv[-1] if sv.size >= 6 else 0.0)
    values["yoshikawa"] = float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))
    values["joint_margin"] = float(np.min(np.minimum(q - arm.lower, arm.upper - q)))
    p = _fmt(X[:3, 3])
    if values["manipulability"] < checks.min_manipulability:
        return (
            "singularity",
            (
                f"the arm is too close to a singularity at {where.label} (camera at p_W = {p} m): "
                f"manipulability sigma_min(J) = {values['manipulability']:.4g} < "
                f"{checks.min_manipulability:g}"
            ),
            {"manipulability": values["manipulability"], "p_WC": X[:3, 3].tolist()},
        )
    values["clearance"] = np.inf
    if arm.collisions:
        pair = arm.closest_pair(q, checks.clearance_m + 0.05)
        values["clearance"] = checks.clearance_m + 0.05 if pair is None else pair[0]
        if pair is not None and pair[0] < checks.clearance_m:
            d, a, b = pair
            what = "in contact" if d <= 0.0 else f"{d:.3g} m apart"
            return (
                "collision",
                (
                    f"{a} and {b} collide at {where.label} (camera at p_W = {p} m): {what}, "
                    f"less than the clearance {checks.clearance_m:g} m"
                ),
                {"distance_m": d, "pair": [a, b], "p_WC": X[:3, 3].tolist()},
            )
    if checks.sight_radius_m is not None:  # every checked sample, the refined ones too
        return _sight_failure(arm, q, X, where, sight)
    return None


def _sight_failure(arm: ArmModel, q, X, where: _Sample, sight: dict | None):
    """Occlusion at a reached sample, or None. ``sight`` (updated) holds the joints, camera
    position and slack of the last sample checked: a refined sample is skipped while no
    point of the arm and not the camera (the cones' apex) can have moved by that slack."""
    checks = arm.checks
    c = X[:3, 3]
    if sight and where.fraction < 1.0:
        moved = arm.point_step(sight["q"], q) + float(np.linalg.norm(c - sight["c"]))
        if moved < sight["slack"]:
            return None
    blocked, slack = arm.sight_check(q, X, checks.sight_radius_m, checks.sight_margin_rad,
                                     SIGHT_LOOK_M)
    if sight is not None:
        sight.update(q=np.array(q, dtype=float), c=np.array(c, dtype=float), slack=slack)
    if blocked is None:
        return None
    j, link, depth = blocked
    border = (f" and {1e3 * checks.sight_margin_rad:.3g} mrad of clear border around it"
              if checks.sight_margin_rad > 0.0 else "")
    return (
        "occlusion",
        (
            f"{link} hides target point {j} from the camera at {where.label} (camera at "
            f"p_W = {_fmt(c)} m), {depth:.3g} m in front of the camera (the line of sight to the "
            f"point must keep its {checks.sight_radius_m:g} m disc{border} clear)"
        ),
        {"point": j, "link": link, "depth_m": depth, "p_WC": c.tolist()},
    )


def check_camera_pose(arm: ArmModel, X_WC: np.ndarray, what: str = "camera pose") -> np.ndarray:
    """Joint positions placing the camera at ``X_WC`` (the ones the plant starts from).

    Parameters
    ----------
    arm : ArmModel
        The arm in its scene.
    X_WC : numpy.ndarray
        (4, 4) the camera pose in the world.
    what : str
        Its name in the message.

    Returns
    -------
    numpy.ndarray
        (n,) joint positions [rad] (:func:`~vsdrake.diagrams.arm_model.solve_camera_ik`).

    Raises
    ------
    ArmRefusal
        ``kind == "reach"``: no IK solution within the tolerance; the message names the pose
        and the best residual.
    """
    try:
        return solve_camera_ik(arm.plant, arm.camera_frame, X_WC, arm.config)
    except UnreachableError as err:
        text = str(err).split(": best IK residual", 1)
        residual = text[1] if len(text) > 1 else ""
        raise ArmRefusal(
            f"reach: the arm cannot reach the {what} (camera at p_W = {_fmt(X_WC[:3, 3])} m): "
            f"best IK residual{residual}",
            "reach",
            what,
            details={"p_WC": np.asarray(X_WC)[:3, 3].tolist()},
        ) from None


def check_camera_path(
    arm: ArmModel,
    X_WC_path: Sequence[np.ndarray],
    q_start: np.ndarray | None = None,
    t: Sequence[float] | None = None,
) -> PathReport:
    """Follow the camera poses ``X_WC_path`` with the arm; the first sample it cannot do.

    From ``q_start`` (default: the IK solution at the first pose, the plant's initial
    posture), each pose is reached from the previous joint positions by resolved-rate steps
    (the controller's solve, joint limits shrunk by the margin, null-space centering for a
    redundant arm); intervals where a point of the arm would move more than
    ``max_point_step_m`` are refined by geodesic interpolation. At every checked sample:
    reached (else reach or joint limit), manipulability (singularity), clearance
    (collision) and, with ``sight_radius_m``, the lines of sight (occlusion), the rules of
    this module's docstring.

    Parameters
    ----------
    arm : ArmModel.
    X_WC_path : camera poses (4, 4), e.g. the planned path at the true scale.
    q_start : (n,) joint positions at the first pose, or None.
    t : times [s] of the poses (for the messages and the null-space centering rate), or None.

    Returns
    -------
    PathReport (``report.ok``; ``report.failure`` names the sample and why).
    """
    path = [validate_pose(X, "X_WC") for X in X_WC_path]
    count = len(path)
    if count == 0:
        raise ValueError("check_camera_path: empty path")
    checks = arm.checks
    margin = checks.joint_limit_margin_rad
    lower, upper = arm.lower + margin, arm.upper - margin
    q = check_camera_pose(arm, path[0], "first path pose") if q_start is None else q_start
    rows: dict[str, list] = {
        k: [] for k in ("q", "sample", "manipulability", "yoshikawa", "clearance", "joint_margin")
    }

    def report(failure=None):
        return PathReport(failure, *(np.array(rows[k], dtype=float) for k in rows))

    sight: dict = {}  # the last sample the lines of sight were checked at

    def visit(q_k, X, where: _Sample) -> PathFailure | None:
        values: dict = {}
        found = _sample_failure(arm, q_k, X, where, values, sight)
        rows["q"].append(q_k)
        rows["sample"].append(where.index - 1 + where.fraction)
        for key in ("manipulability", "yoshikawa", "clearance", "joint_margin"):
            rows[key].append(values.get(key, np.nan))
        if found is None:
            return None
        kind, message, details = found
        return PathFailure(where.index, where.fraction, kind, message, details)

    failure = visit(q, path[0], _Sample(0, 1.0, count, None if t is None else t[0]))
    if failure is not None:
        return report(failure)
    for k in range(1, count):
        dt = None if t is None else float(t[k] - t[k - 1])
        centering = arm.config.joint_centering_gain * (0.1 if dt is None else dt)
        steps: list = []
        between = _Between(path[k - 1], path[k])
        failure = _follow(arm, q, between, 0.0, 1.0, lower, upper, centering, steps)
        for fraction, q_j, X_j in steps:
            tj = None if t is None else t[k - 1] + fraction * (t[k] - t[k - 1])
            found = visit(q_j, X_j, _Sample(k, fraction, count, tj))
            if found is not None:
                return report(found)
        if failure is not None:
            tj = None if t is None else t[k - 1] + failure[0] * (t[k] - t[k - 1])
            kind, message, details = _unreached(
                arm, *failure[1:], lower, upper, _Sample(k, failure[0], count, tj)
            )
            return report(PathFailure(k, failure[0], kind, message, details))
        q = steps[-1][1]
    return report()


#: The finest refinement of an interval between two given poses (a fraction of it).
_MIN_FRACTION = 1.0 / 1024


class _Between:
    """The poses between two given poses (:func:`interpolate_poses`, axis-angle computed once)."""

    def __init__(self, X_a: np.ndarray, X_b: np.ndarray):
        self.X_a, self.X_b = X_a, X_b
        self.u, self.th = axis_angle_from_rotation(X_a[:3, :3].T @ X_b[:3, :3])

    def at(self, f: float) -> np.ndarray:
        if f == 1.0:
            return self.X_b
        return pose(
            self.X_a[:3, :3] @ rotation_from_axis_angle(self.u, f * self.th),
            (1.0 - f) * self.X_a[:3, 3] + f * self.X_b[:3, 3],
        )


def _follow(arm, q_a, between: _Between, f_a, f_b, lower, upper, centering, steps):
    """Reach the pose at fraction ``f_b`` of the way between two given poses from ``q_a`` (at
    ``f_a``), halving the step where the pose is not reached in one go or a point of the arm
    would move more than ``max_point_step_m``; the samples reached are appended to
    ``steps`` as ``(fraction, q, X)``. Returns None, or ``(fraction, q, X)`` of the pose not
    reached."""
    X = between.at(f_b)
    share = f_b - f_a
    q_b, reached, _ = _step_towards(arm, q_a, X, lower, upper, centering * share)
    if reached and (
        arm.point_step(q_a, q_b) <= arm.checks.max_point_step_m or share <= _MIN_FRACTION
    ):
        steps.append((f_b, q_b, X))
        return None
    if share <= _MIN_FRACTION:
        return f_b, q_b, X
    f_m = 0.5 * (f_a + f_b)
    failure = _follow(arm, q_a, between, f_a, f_m, lower, upper, centering, steps)
    if failure is not None:
        return failure
    return _follow(arm, steps[-1][1], between, f_m, f_b, lower, upper, centering, steps)


@dataclasses.dataclass(frozen=True)
class ArmTaskCheck:
    """The outcome of :func:`check_arm_task` (which raises instead when nothing works).

    Attributes
    ----------
    q_initial : (n,) the initial joint positions [rad].
    chosen : index of the first candidate path the arm can follow (None: none was given).
    label : that candidate's label as given (None: none was given).
    reports : ``[(label, PathReport)]`` of the candidates checked, in order.
    """

    q_initial: np.ndarray
    chosen: int | None
    label: str | None
    reports: tuple


def check_arm_task(
    arm: ArmModel,
    X_WC_initial: np.ndarray,
    X_WC_desired: np.ndarray,
    candidates=(),
) -> ArmTaskCheck:
    """Refuse up front what the arm cannot do in a task; else the first feasible path.

    Parameters
    ----------
    arm : ArmModel (with the task's target in its scene).
    X_WC_initial, X_WC_desired : (4, 4) the task's camera poses in the world.
    candidates : iterable (may be lazy) of ``(label, X_WC_path, t)``: the camera paths the
        run may take, in order of preference (e.g. the planned path, the other path families,
        the optimised path), each a list of (4, 4) poses from the initial to the desired pose
        and their times [s] (or None). Checked in order until one passes.

    Returns
    -------
    ArmTaskCheck

    Raises
    ------
    ArmRefusal
        The initial pose is out of reach, or the desired one and no candidate path reaches it
        (``kind == "reach"``), or no candidate path passes :func:`check_camera_path` (the
        kind of the first candidate's failure; the message lists every candidate's failing
        sample and why).
    """
    q0 = check_camera_pose(arm, X_WC_initial, "initial camera pose")
    try:
        check_camera_pose(arm, X_WC_desired, "desired camera pose")
        goal = None
    except ArmRefusal as err:  # unless a candidate path reaches it (the IK is local)
        goal = err
    reports, failures = [], []
    for i, (label, path, t) in enumerate(candidates):
        report = check_camera_path(arm, [X_WC_initial, *list(path)[1:]], q0, t)
        reports.append((label, report))
        if report.ok:
            _log_choice(label, goal, failures)
            return ArmTaskCheck(q0, i, label, tuple(reports))
        failures.append((label, report.failure))
    if goal is not None:
        if failures:
            goal.details["candidates"] = [
                {"path": str(lab), "kind": f.kind, "message": f.message} for lab, f in failures
            ]
        raise goal
    if not failures:
        return ArmTaskCheck(q0, None, None, ())
    raise _no_feasible_path(failures)


def _log_choice(label, goal: ArmRefusal | None, failures: list) -> None:
    """Say why the path ``label`` was chosen: it reaches the desired pose the IK missed
    (``goal``), the candidates before it failed (``failures``: ``[(label, PathFailure)]``)."""
    if goal is not None:
        _log.info(
            "the desired pose is reached along path %s although the IK from "
            "its seeds missed it (%s)",
            label,
            goal,
        )
    if failures:
        _log.info(
            "arm path %r chosen: %s",
            label,
            "; ".join(f"{lab}: {f.message}" for lab, f in failures),
        )


def _no_feasible_path(failures: list) -> ArmRefusal:
    """The refusal when no candidate path passes (``failures``: ``[(label, PathFailure)]``,
    at least one): the first failure's kind, every candidate's failing sample and why."""
    first = failures[0][1]
    text = "; ".join(f"path '{lab}': {f.message}" for lab, f in failures)
    what = (
        f"none of the {len(failures)} candidate paths is feasible for the arm"
        if len(failures) > 1
        else "the arm cannot follow the planned path"
    )
    return ArmRefusal(
        f"{first.kind.replace('_', ' ')}: {what}: {text}",
        first.kind,
        f"path '{failures[0][0]}'",
        on_path=True,
        details={
            **first.details,
            "candidates": [
                {
                    "path": str(lab),
                    "kind": f.kind,
                    "sample": f.index,
                    "fraction": f.fraction,
                    "message": f.message,
                }
                for lab, f in failures
            ],
        },
    )
