"""From three images and K to a planned reference image trajectory (numpy only).

This is the whole planner of the paper, Sections II-IV: estimate and decompose the homography
(initial -> desired, disambiguated with the auxiliary view), then plan the scaled camera path
and map it to the image.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from vsdrake.planning.optimized_path import OPTIMIZED
from vsdrake.planning.plan import ImagePlan, PlanLimits, PlanningError, plan_image_trajectory
from vsdrake.planning.timelaw import quintic_rate
from vsdrake.vision.decomposition import HomographyDecomposition, decompose_with_auxiliary

__all__ = ["plan_from_images", "EndCorrectedPlan"]


def plan_from_images(
    K: np.ndarray,
    p_initial: np.ndarray,
    p_desired: np.ndarray,
    p_auxiliary: np.ndarray,
    *,
    image_bounds: np.ndarray | None = None,
    limits: PlanLimits | None = None,
    policy: str = "margin",
    optimizer=None,
    safety_margin: float | None = None,
    noise_std: float | None = None,
    pixel_size: float | None = None,
    tol_pure_rotation: float | None = None,
    max_normal_angle_deg: float | None = None,
    families: tuple[str, ...] | None = None,
) -> tuple[ImagePlan, HomographyDecomposition]:
    """Plan the reference image trajectory from the initial, desired and auxiliary images.

    Parameters
    ----------
    K : (3, 3) intrinsics (as the planner believes them).
    p_initial, p_desired, p_auxiliary : (N, 2) images of the planar target.
    image_bounds : (2, 2) image bounds, or None to skip the image-margin preference.
    limits : velocity bounds and timing (:class:`~vsdrake.planning.plan.PlanLimits`).
    policy : candidate choice (:data:`~vsdrake.planning.plan.POLICIES`, see
        ``plan_image_trajectory``).
    optimizer : optional path optimiser ``problem -> OptimizerResult`` (dependency injection;
        :func:`vsdrake.optim.drake_path_optimizer`), run when no analytic candidate keeps
        ``safety_margin`` (fraction of the image half-size; default
        :data:`~vsdrake.planning.plan.DEFAULT_SAFETY_MARGIN`).
    noise_std : image noise std in K's units (0: exact images; None: estimated), for the
        statistical decisions of ``decompose_with_auxiliary``.
    pixel_size : one pixel in K's units (residuals in the warnings in pixels).
    tol_pure_rotation, max_normal_angle_deg : deprecated and ignored.
    families : the candidate path families (None: all of
        :data:`~vsdrake.planning.paths.PATH_FAMILIES`), e.g. one family chosen at set-up
        because the robot can follow it.

    When the decomposition has low confidence (another solution fits within the noise), the
    plan prefers a path family that is feasible under every such solution (planned under the
    chosen one; a warning says so, or says that none is).

    Returns
    -------
    plan : the :class:`~vsdrake.planning.plan.ImagePlan` (its warnings include those of the
        decomposition).
    decomposition : the chosen homography solution with its diagnostics.

    Raises
    ------
    ValueError
        Bad images or K (see ``decompose_with_auxiliary``), or no feasible path
        (:class:`~vsdrake.planning.plan.PlanningError`).
    """
    dec = decompose_with_auxiliary(K, p_initial, p_desired, p_auxiliary, noise_std=noise_std,
                                   pixel_size=pixel_size, tol_pure_rotation=tol_pure_rotation,
                                   max_normal_angle_deg=max_normal_angle_deg)

    def plan_under(sol, families=None):
        kw = {} if families is None else {"families": families}
        if safety_margin is not None:
            kw["safety_margin"] = safety_margin
        return plan_image_trajectory(
            K, dec.m_initial, sol.R_if, sol.tau, sol.n, image_bounds=image_bounds,
            limits=limits, policy=policy, optimizer=optimizer, **kw,
        )  # fmt: skip

    plan = plan_under(dec.solution, families)
    notes = list(dec.warnings)
    if dec.alternatives and families is None:
        plan, note = _feasible_for_all(plan, dec, plan_under)
        notes.append(note)
    if notes:
        plan = replace(plan, warnings=tuple(notes) + plan.warnings)
    return _ending_at(plan, p_desired), dec


@dataclass(frozen=True)
class EndCorrectedPlan(ImagePlan):
    """An :class:`ImagePlan` whose reference image points are shifted by ``s(tau)
    end_offset`` (``s`` the quintic time law), so that it starts at the initial image and
    ends exactly at the measured desired image although the planned (refined) motion's
    final image differs from it by the fit residual. ``end_offset``: (N, 2) image units.
    ``reference_at`` (inherited) adds the offset through
    :class:`~vsdrake.planning.batch.PlanBatch`."""

    end_offset: np.ndarray = None

    def sample_phase(self, tau, t=None):
        out = super().sample_phase(tau, t)
        tau = np.clip(np.atleast_1d(np.asarray(tau, dtype=float)), 0.0, 1.0)
        rate = quintic_rate(tau) / self.duration_s if self.duration_s > 0 else 0.0 * tau
        off = self.end_offset
        return replace(
            out,
            features_desired=out.features_desired + out.s[:, None, None] * off,
            features_desired_dot=out.features_desired_dot + np.multiply.outer(rate, off),
        )


def _ending_at(plan: ImagePlan, p_desired: np.ndarray) -> EndCorrectedPlan:
    """``plan`` whose reference ends exactly at the measured desired image ``p_desired``.

    The refined model's final image differs from the measured desired one by the fit's
    residual (noise, calibration error); the plain plan is sampled once, at its end (the
    per-frame stacks of this plain plan are never needed).
    """
    end = np.asarray(p_desired, dtype=float) - plan.sample_phase(1.0).features_desired[0]
    return EndCorrectedPlan(**{f.name: getattr(plan, f.name) for f in fields(plan)},
                            end_offset=end)  # fmt: skip


def _feasible_for_all(plan: ImagePlan, dec: HomographyDecomposition, plan_under):
    """Re-plan among the path families feasible under the chosen solution and every
    alternative (planned under the chosen one), if some are; with a note."""
    ok = {r.family for r in plan.candidates if r.feasible and r.image_margin >= 0.0}
    for alt in dec.alternatives:
        try:
            rep = plan_under(alt).candidates
        except PlanningError:
            rep = ()
        ok &= {r.family for r in rep if r.feasible and r.image_margin >= 0.0}
    if not ok:
        return plan, ("no path family is feasible (inside the image) under both homography "
                      f"solutions; planned under the best one ({plan.variant})")  # fmt: skip
    if plan.variant in ok:
        return plan, f"the path ({plan.variant}) is feasible under both homography solutions"
    analytic = tuple(r.family for r in plan.candidates
                     if r.family in ok and r.family != OPTIMIZED)
    if not analytic:  # only the optimised path is feasible under both: keep it
        return plan, f"the path ({plan.variant}) is feasible under both homography solutions"
    plan = plan_under(dec.solution, analytic)
    return plan, f"path {plan.variant} chosen: feasible under both homography solutions"
