"""The arm of a run (``--plant arm``): which arm, where the target stands in its world, and the
checks, before anything moves, of what it can do.

:func:`arm_config_for` is the run's arm: the task file's ``arm`` section with the run's
``--arm`` options on top (:class:`~vsdrake.tasks.arm_spec.ArmSpec`), and with the rendered
camera the occlusion check on (a link in front of a disc loses the target).
:func:`check_arm_paths` offers the arm the candidate paths planned from the
run's own images (:func:`~vsdrake.setup.arm_paths.arm_path_candidates`, the run's own plan
first) and returns the first it can follow, or raises
:class:`~vsdrake.diagrams.arm_feasibility.ArmRefusal` (reach, joint limit, singularity,
collision, occlusion). :func:`vsdrake.setup.prepare.prepare_task` calls them (the target of a
task without ``X_WO`` placed in between).
"""

from __future__ import annotations

from dataclasses import replace

from vsdrake.control.servo import ControllerConfig
from vsdrake.diagrams.arm_feasibility import ArmModel, ArmRefusal, check_camera_pose
from vsdrake.diagrams.arm_model import ArmConfig, arm_config_from_spec
from vsdrake.diagrams.arm_plant import ArmTaskSetup, arm_task_setup
from vsdrake.planning.plan import ImagePlan
from vsdrake.setup.arm_paths import arm_path_candidates
from vsdrake.setup.config import RunConfig
from vsdrake.sim.metrics import plane_distance
from vsdrake.tasks import Task, TaskSuite
from vsdrake.tasks.arm_spec import ArmSpec
from vsdrake.tasks.arm_suite import arm_random_suite
from vsdrake.tasks.scenario import Scenario
from vsdrake.vision.decomposition import HomographyDecomposition

__all__ = ["arm_config_for", "check_arm_paths", "reaches_views", "reachable_arm_random_suite"]

#: Candidates drawn per task asked for, at most, by :func:`reachable_arm_random_suite`.
MAX_DRAWS_PER_TASK = 50

#: ``(plan, decomposition)`` of a planned task.
_Plan = tuple[ImagePlan, HomographyDecomposition]


def arm_config_for(suite: TaskSuite, config: RunConfig) -> ArmConfig:
    """The arm of a run: the task file's ``arm`` section with the run's ``--arm`` settings on
    top; with the rendered camera, the occlusion check at the board's disc radius (unless the
    settings give ``sight_radius_m``).

    Parameters
    ----------
    suite : TaskSuite
        The task file (its ``arm`` section, its target points).
    config : RunConfig
        The run's settings (``config.arm``, ``config.camera``).

    Returns
    -------
    ArmConfig

    Raises
    ------
    ValueError
        Naming the bad setting (an unknown arm, a missing URDF or frame, a bad value).
    """
    spec = config.arm if suite.arm is None else suite.arm.merged(config.arm)
    arm = arm_config_from_spec(spec)
    if config.camera == "rendered" and arm.checks.sight_radius_m is None:
        from vsdrake.diagrams.target_geometry import board_layout

        sight = replace(arm.checks, sight_radius_m=board_layout(suite.points_O)[0],
                        sight_margin_rad=arm.checks.sight_margin_rad or sight_margin_rad(suite))
        arm = replace(arm, checks=sight)
    return arm


def sight_margin_rad(suite: TaskSuite) -> float:
    """The clear border the disc detector needs around each disc, as an angle: the board's
    border margin :data:`~vsdrake.setup.disc_board.DISC_BORDER_MARGIN_PX` over the focal
    length in pixels (the shortest of the file's cameras: the widest angle).

    Parameters
    ----------
    suite : TaskSuite
        The task file (its cameras' K and ``pixel_size``).

    Returns
    -------
    float
        [rad]; 0 when no camera has a ``pixel_size``.
    """
    from vsdrake.setup.disc_board import DISC_BORDER_MARGIN_PX

    cameras = [suite.camera, *(t.camera for t in suite.tasks if t.camera is not None)]
    per_px = [c.pixel_size / min(c.K[0, 0], c.K[1, 1]) for c in cameras
              if c.pixel_size is not None]
    return DISC_BORDER_MARGIN_PX * max(per_px) if per_px else 0.0


def check_arm_paths(
    suite: TaskSuite,
    task: Task,
    config: RunConfig,
    controller: ControllerConfig,
    arm: ArmConfig,
    scenario: Scenario,
    planned: _Plan | None,
) -> ArmTaskSetup:
    """Check, before anything moves, that the arm can do the task: reach its initial and
    desired camera poses and follow one of its candidate paths, planned from the run's own
    images with the run's settings (the run's own plan ``planned`` first).

    Parameters
    ----------
    suite : TaskSuite
        The task file (its target points: the board among the obstacles).
    task : Task
        The task.
    config : RunConfig
        The run's settings (its policy, duration and safety margin plan the candidates).
    controller : ControllerConfig
        The task's controller settings (the candidates' timing).
    arm : ArmConfig
        The run's arm.
    scenario : Scenario
        The task placed in the arm's world (its ``X_WO``), as the run's camera saw it.
    planned : tuple of (ImagePlan, HomographyDecomposition) or None
        The run's plan of ``scenario`` (None: classical IBVS, no path; the two poses are
        checked only).

    Returns
    -------
    ArmTaskSetup
        The plant factory of ``arm``, ``X_WO``, and ``path``: the
        :class:`~vsdrake.setup.arm_paths.PathChoice` the arm can follow (None without a plan).

    Raises
    ------
    ArmRefusal
        What the arm cannot do, naming the task, the pose or the path sample and why.
    """
    candidates = ()
    if planned is not None:
        candidates = arm_path_candidates(
            scenario,
            controller,
            task.X_OC_initial,
            plane_distance(task.X_OC_initial, suite.points_O),
            policy=config.policy,
            duration_s=config.duration_s,
            safety_margin=config.safety_margin,
            planned=planned,
        )
    placed = replace(task, X_WO=scenario.X_WO)
    return arm_task_setup(placed, arm, points_O=suite.points_O, candidates=candidates)


def reaches_views(model: ArmModel, task: Task) -> bool:
    """Whether the arm reaches both camera poses of a placed task (the run's first check).

    Parameters
    ----------
    model : ArmModel
        The arm (no scene needed: the inverse kinematics only).
    task : Task
        A task with its ``X_WO``.

    Returns
    -------
    bool
        True if :func:`~vsdrake.diagrams.arm_feasibility.check_camera_pose` finds joint
        positions for ``X_WO X_OC_initial`` and for ``X_WO X_OC_desired``.
    """
    try:
        for X_OC in (task.X_OC_initial, task.X_OC_desired):
            check_camera_pose(model, task.X_WO @ X_OC)
    except ArmRefusal:
        return False
    return True


def reachable_arm_random_suite(n: int, seed: int, *, arm: str | None = None,
                               **options) -> TaskSuite:
    """``n`` random arm tasks whose two camera poses the arm reaches (``tasks arm-random
    --reachable``).

    The tasks of :func:`~vsdrake.tasks.arm_suite.arm_random_suite` with the same seed and
    options are drawn in order (its task ``i`` does not depend on how many are drawn) and
    those the arm does not reach (:func:`reaches_views`) are left out: the result is the
    first ``n`` reachable tasks of that sequence, with their names. The path between the poses
    is checked by the run, as for any task.

    Parameters
    ----------
    n : int
        Tasks to keep.
    seed : int
        The seed of ``arm_random_suite``.
    arm : str or None
        A shipped arm's name (None: arm6); also the file's ``arm`` section.
    **options
        The other keyword arguments of ``arm_random_suite``.

    Returns
    -------
    TaskSuite
        Its ``meta`` says ``reachable: true`` and how many tasks were drawn (``drawn``).

    Raises
    ------
    ValueError
        Fewer than ``n`` reachable among ``MAX_DRAWS_PER_TASK * n`` drawn (naming
        ``--reachable``).
    """
    model = ArmModel(arm_config_from_spec(None if arm is None else ArmSpec(arm)))
    limit = MAX_DRAWS_PER_TASK * max(1, n)
    kept: list[Task] = []
    checked = 0
    suite = arm_random_suite(min(limit, 2 * n), seed, arm=arm, **options)
    while len(kept) < n:
        if checked == len(suite.tasks):
            if checked >= limit:
                raise ValueError(
                    f"--reachable: only {len(kept)} of {checked} drawn tasks are within the "
                    f"arm's reach; bring the targets and views closer to the base, or lower --n"
                )
            suite = arm_random_suite(min(limit, 2 * checked), seed, arm=arm, **options)
        task = suite.tasks[checked]
        checked += 1
        if reaches_views(model, task):
            kept.append(task)
    meta = {**suite.meta, "n": n, "reachable": True, "drawn": checked}
    return TaskSuite(suite.camera, suite.points_O, tuple(kept), meta=meta, arm=suite.arm)
