"""From three images and K to a planned reference image trajectory (numpy only).

This is the whole planner of the paper, Sections II-IV: estimate and decompose the homography
(initial -> desired, disambiguated with the auxiliary view), then plan the scaled camera path
and map it to the image.
"""

from __future__ import annotations

import numpy as np

from .decomposition import HomographyDecomposition, decompose_with_auxiliary
from .planning import ImagePlan, PlanLimits, plan_image_trajectory

__all__ = ["plan_from_images"]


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
    tol_pure_rotation: float = 1e-6,
    max_normal_angle_deg: float = 5.0,
) -> tuple[ImagePlan, HomographyDecomposition]:
    """Plan the reference image trajectory from the initial, desired and auxiliary images.

    Parameters
    ----------
    K : (3, 3) intrinsics (as the planner believes them).
    p_initial, p_desired, p_auxiliary : (N, 2) images of the planar target.
    image_bounds : (2, 2) image bounds, or None to skip the image-margin preference.
    limits : velocity bounds and timing (:class:`~vsdrake.math.planning.PlanLimits`).
    policy : candidate choice (:data:`~vsdrake.math.planning.POLICIES`, see
        ``plan_image_trajectory``).
    optimizer : optional path optimiser ``problem -> OptimizerResult`` (dependency injection;
        :func:`vsdrake.optim.drake_path_optimizer`), run when no analytic candidate keeps
        ``safety_margin`` (fraction of the image half-size; default
        :data:`~vsdrake.math.planning.DEFAULT_SAFETY_MARGIN`).
    tol_pure_rotation, max_normal_angle_deg : homography decomposition tolerances.

    Returns
    -------
    plan : the :class:`~vsdrake.math.planning.ImagePlan` (its warnings include those of the
        decomposition).
    decomposition : the chosen homography solution with its diagnostics.

    Raises
    ------
    ValueError
        Bad images or K (see ``decompose_with_auxiliary``), or no feasible path
        (:class:`~vsdrake.math.planning.PlanningError`).
    """
    dec = decompose_with_auxiliary(
        K,
        p_initial,
        p_desired,
        p_auxiliary,
        tol_pure_rotation=tol_pure_rotation,
        max_normal_angle_deg=max_normal_angle_deg,
    )
    sol = dec.solution
    plan = plan_image_trajectory(
        K,
        dec.m_initial,
        sol.R_if,
        sol.tau,
        sol.n,
        image_bounds=image_bounds,
        limits=limits,
        policy=policy,
        optimizer=optimizer,
        **({} if safety_margin is None else {"safety_margin": safety_margin}),
    )
    if dec.warnings:
        from dataclasses import replace

        plan = replace(plan, warnings=tuple(dec.warnings) + plan.warnings)
    return plan, dec
