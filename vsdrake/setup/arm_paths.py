"""The camera paths an arm task may take, in order of preference, for the up-front arm checks.

The planner chooses its path from the images only; whether the arm can follow it is a
question for the set-up, which knows the plant (ground truth is fine there). So the set-up
plans once from the run's own measurements (the same images, hence the same plan as the
loop's), then offers the arm the candidates in order (:func:`arm_path_candidates`):

1. the planned path (the run's policy: the run's own plan);
2. the other analytic path families that are feasible and keep the image safety margin (the
   run's, or the markers' margin of the rendered camera), largest image margin first;
3. the optimised path (unless it was the planned one, or the policy is ``analytic``).

Each candidate is a :class:`PathChoice` (how to plan it from the run's own images:
``families`` and ``policy`` of :func:`~vsdrake.setup.planning.plan_scenario`, and the plan so
made) with its camera poses ``X_OC`` at the true scale (the plan's scaled poses times the true
distance ``d_i``) and their times. They are computed lazily: the arm checks stop at the first
one the arm can follow (:func:`vsdrake.diagrams.arm_feasibility.check_arm_task`), and the
loop then runs that candidate's plan (:func:`vsdrake.setup.prepare.prepare_task`).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Iterator

import numpy as np

from vsdrake.control.servo import ControllerConfig
from vsdrake.geometry.se3 import pose
from vsdrake.planning.plan import DEFAULT_SAFETY_MARGIN, ImagePlan
from vsdrake.setup.planning import FEATURE_MARGIN_FACTOR, plan_scenario
from vsdrake.tasks.scenario import Scenario
from vsdrake.vision.decomposition import HomographyDecomposition

__all__ = ["PATH_SAMPLES", "PathChoice", "path_samples_O", "arm_path_candidates"]

_log = logging.getLogger(__name__)

#: Samples of each candidate path handed to the arm checks (besides the initial and desired
#: poses; the checks refine where the arm moves fast).
PATH_SAMPLES = 40


@dataclasses.dataclass(frozen=True)
class PathChoice:
    """One candidate camera path of an arm task: how it is planned, and the plan.

    Attributes
    ----------
    label : str
        Names it in messages and refusals (``"planned (screw)"``, ``"long"``,
        ``"optimized"``).
    families : tuple of str or None
        The path families of :func:`~vsdrake.setup.planning.plan_scenario` (None: all).
    policy : str
        The plan candidate choice of :func:`~vsdrake.setup.planning.plan_scenario`.
    plan : ImagePlan or None
        The plan made so from the run's own images (not compared).
    decomposition : HomographyDecomposition or None
        Its homography decomposition (not compared).
    """

    label: str
    families: tuple[str, ...] | None
    policy: str
    plan: ImagePlan | None = dataclasses.field(default=None, compare=False, repr=False)
    decomposition: HomographyDecomposition | None = dataclasses.field(
        default=None, compare=False, repr=False
    )

    def __str__(self) -> str:
        return self.label


def path_samples_O(
    plan: ImagePlan, X_OC_initial: np.ndarray, d_i: float, samples: int = PATH_SAMPLES
) -> tuple[list[np.ndarray], np.ndarray]:
    """Camera poses ``X_OC`` along ``plan`` at the true scale, from the initial to the final
    pose, and their times.

    Parameters
    ----------
    plan : ImagePlan
        The plan.
    X_OC_initial : numpy.ndarray
        (4, 4) the true initial camera pose in the object frame.
    d_i : float
        The true distance [m] of the initial camera to the target plane (the plan's path is
        scaled by it).
    samples : int
        Inner samples, evenly spread in time.

    Returns
    -------
    poses : list of numpy.ndarray
        ``samples + 2`` (4, 4) poses ``X_OC``, the initial and the final one included.
    t : numpy.ndarray
        (samples + 2,) their times [s].
    """
    t = np.linspace(0.0, plan.duration_s, samples + 2)
    ref = plan.sample(t)
    poses = [X_OC_initial @ pose(R, d_i * p) for R, p in zip(ref.R_d, ref.p_d_scaled, strict=True)]
    return poses, t


def _plan_margin_units(scenario: Scenario, safety_margin: float | None) -> float:
    """The image margin (K's units) a plan of ``scenario`` keeps (as
    :func:`~vsdrake.setup.planning.plan_scenario` does, markers of a size included)."""
    meas = scenario.measurements
    half = 0.5 * float(np.min(np.diff(np.asarray(meas.image_bounds, dtype=float), axis=1)))
    margin = DEFAULT_SAFETY_MARGIN if safety_margin is None else safety_margin
    if meas.feature_radius > 0.0:
        margin = max(margin, FEATURE_MARGIN_FACTOR * meas.feature_radius / half)
    return margin * half


def arm_path_candidates(
    scenario: Scenario,
    controller: ControllerConfig,
    X_OC_initial: np.ndarray,
    d_i: float,
    *,
    policy: str = "margin",
    duration_s: float | None = None,
    safety_margin: float | None = None,
    samples: int = PATH_SAMPLES,
    planned: tuple[ImagePlan, HomographyDecomposition] | None = None,
) -> Iterator[tuple[PathChoice, list[np.ndarray], np.ndarray]]:
    """The candidate camera paths of a task, lazily, in order of preference.

    Parameters
    ----------
    scenario : Scenario
        The task as the run's camera sees it (images, believed K, noise; the rendered
        camera's detected images), so that the planned candidate is the path the run plans.
    controller : ControllerConfig
        The task's controller (the plans' timing).
    X_OC_initial : numpy.ndarray
        (4, 4) the true initial camera pose in the object frame (for the true scale).
    d_i : float
        The true distance [m] of the initial camera to the target plane.
    policy : str
        The run's plan candidate choice.
    duration_s : float or None
        The run's fixed plan duration [s] (None: from the bounds).
    safety_margin : float or None
        The run's image safety margin (None: the planner's default).
    samples : int
        Inner samples of each path.
    planned : tuple of (ImagePlan, HomographyDecomposition) or None
        The run's own plan of ``scenario`` with these settings, if already made (None: it is
        made here).

    Yields
    ------
    tuple of (PathChoice, list of numpy.ndarray, numpy.ndarray)
        The candidate, its poses ``X_OC`` (4, 4) and their times [s]; nothing if the task
        cannot be planned (the run's planning then says why).
    """
    kw = {"duration_s": duration_s, "safety_margin": safety_margin}
    if planned is None:
        try:
            planned = plan_scenario(scenario, controller, policy=policy, **kw)
        except ValueError:
            return
    plan, dec = planned

    def with_samples(choice: PathChoice):
        return (choice, *path_samples_O(choice.plan, X_OC_initial, d_i, samples))

    yield with_samples(PathChoice(f"planned ({plan.variant})", None, policy, plan, dec))
    for family in _other_families(plan, _plan_margin_units(scenario, safety_margin)):
        choice = PathChoice(family, (family,), "analytic")
        choice = _planned_choice(scenario, controller, choice, kw, f"path family {family}")
        if choice is not None:
            yield with_samples(choice)
    if plan.variant != "optimized" and policy != "analytic":
        choice = PathChoice("optimized", None, "optimized")
        choice = _planned_choice(scenario, controller, choice, kw, "the optimised path")
        if choice is not None:
            yield with_samples(choice)


def _other_families(plan: ImagePlan, margin_units: float) -> list[str]:
    """The analytic path families besides ``plan``'s that are feasible and keep
    ``margin_units`` (K's units) of image margin, largest image margin first."""
    others = sorted(
        (
            c
            for c in plan.candidates
            if c.feasible
            and c.family != plan.variant
            and c.family != "optimized"
            and c.image_margin >= margin_units
        ),
        key=lambda c: -c.image_margin,
    )
    return [c.family for c in others]


def _planned_choice(
    scenario: Scenario, controller: ControllerConfig, choice: PathChoice, kw: dict, what: str
) -> PathChoice | None:
    """``choice`` planned from the run's own images with its families and policy (``kw``:
    the run's duration and safety margin), or None if it cannot be (logged, naming
    ``what``)."""
    families = {} if choice.families is None else {"families": choice.families}
    try:
        plan, dec = plan_scenario(scenario, controller, policy=choice.policy, **families, **kw)
    except ValueError as err:
        _log.debug("%s cannot be planned: %s", what, err)
        return None
    return dataclasses.replace(choice, plan=plan, decomposition=dec)
