"""Statistical choice of the true homography solution with the auxiliary view (numpy only).

Every decision is a test against the image noise ``sigma`` (K's image units) on the joint
three-view fit of :mod:`vsdrake.math.refine` (``dof = 4N - 14`` residual degrees of freedom):

* **Which solution.** Each admissible (i, f) solution is refined jointly with each admissible
  (i, a) solution; the smallest residual wins. The runner-up (the best fit of another (i, f)
  solution, unless both fits converged to the same parameters within one standard deviation)
  is *rejected* when ``chi2 = |r|^2 / sigma^2 > chi2_(k=dof)`` quantile at
  :data:`AMBIGUITY_LEVEL`; otherwise the choice has **low confidence** (a warning; the
  runner-up is returned in ``alternatives`` so that the planner can prefer a path feasible for
  both). The confidence is the residual ratio ``|r_runner| / |r_best|``.
* **Consistency.** The views are refused (``ValueError``) only when the best fit's ``chi2``
  exceeds the ``dof`` quantile at ``false_refusal`` (default :data:`FALSE_REFUSAL`, 1e-6).
* **Special motions** (Wald tests on the best fit, level :data:`MODEL_LEVEL`, using the
  Gauss-Newton covariance ``sigma^2 (J^T J)^{-1}``): *trivial* (``R_f = I, T_f = 0``, 6 dof),
  *pure rotation* (``T_f = 0``, 3 dof), *translation along the normal* (``tau ⟂ n = 0``, 2
  dof), *no auxiliary baseline* (``T_a = 0``, 3 dof). An accepted trivial or pure-rotation
  model is refitted with those parameters fixed.

``sigma``: the caller's ``noise_std`` floored at :data:`NOISE_FLOOR_REL` times the mean focal
length (round-off: 1e-6 px at f = 1000 px), or, when ``noise_std`` is None, estimated as
``sqrt(|r_best|^2 / dof)`` (same floor); the views are then refused only if that estimate
exceeds :data:`MAX_UNKNOWN_NOISE_REL` times the focal length.

**Normal accuracy** (first order): ``n``'s error in the tangent plane has covariance
``Sigma_n = sigma^2 [(J^T J)^{-1}]_nn``; its angle is below ``normal_std_deg * sqrt(chi2_2
quantile at alpha)`` with probability ``1 - alpha`` (``normal_std_deg`` = the root of the largest
eigenvalue of ``Sigma_n``). ``J^T J`` grows with the parallax: roughly ``sigma_n ~ sigma /
(f |tau| s)`` for a baseline ``|tau| = |t|/d_i`` and a target of angular size ``s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsdrake.math import refine as rf
from vsdrake.math.se3 import vee
from vsdrake.math.stats import chi2_ppf_upper

__all__ = [
    "FALSE_REFUSAL",
    "AMBIGUITY_LEVEL",
    "MODEL_LEVEL",
    "NOISE_FLOOR_REL",
    "MAX_UNKNOWN_NOISE_REL",
    "JointChoice",
    "choose_solution",
]

FALSE_REFUSAL = 1e-6  #: probability of refusing consistent views (chi-square test)
AMBIGUITY_LEVEL = 1e-3  #: runner-up rejected when its chi2 is beyond this upper quantile
MODEL_LEVEL = 1e-3  #: restricted models (trivial, pure rotation, ...) kept unless rejected here
NOISE_FLOOR_REL = 1e-9  #: noise floor relative to the focal length (round-off)
MAX_UNKNOWN_NOISE_REL = 5e-3  #: noise not given: refuse if the estimate exceeds this x focal
_MOTION = np.s_[2:8]


@dataclass(frozen=True)
class JointChoice:
    """Outcome of :func:`choose_solution` (see the module docstring for the tests).

    Attributes
    ----------
    case : ``"general"``, ``"along_normal"``, ``"pure_rotation"`` or ``"trivial"``.
    R, T, n : refined ``R_fi``, ``t_fi/d_i``, ``n_i``. R_a, T_a : refined auxiliary motion.
    alternatives : ((R, T, n), ...) other solutions the data cannot reject (low confidence).
    k, l : indices of the chosen (i, f) and (i, a) starting solutions (-1: pure rotation).
    cost, runner_up_cost : ``|r|^2`` [K's units^2] of the best fit and the runner-up (inf
        if none). dof : residual degrees of freedom. sigma : noise level used [K's units];
        sigma_estimated : True if estimated from the residual.
    normal_std_deg : 1-sigma bound of the normal's angular error [deg] (largest axis).
    aux_baseline : False if the auxiliary motion has no significant translation.
    warnings : notes for the user.
    """

    case: str
    R: np.ndarray
    T: np.ndarray
    n: np.ndarray
    R_a: np.ndarray
    T_a: np.ndarray
    alternatives: tuple
    k: int
    l: int
    cost: float
    runner_up_cost: float
    dof: int
    sigma: float
    sigma_estimated: bool
    normal_std_deg: float
    aux_baseline: bool
    warnings: tuple[str, ...]


def _wald(x: np.ndarray, C: np.ndarray) -> float:
    """``x^T C^-1 x`` (C: covariance; pseudo-inverse if singular)."""
    try:
        w = float(x @ np.linalg.solve(C, x))
        if np.isfinite(w):
            return w
    except np.linalg.LinAlgError:
        pass
    return float(x @ np.linalg.pinv(C, rcond=1e-12, hermitian=True) @ x)


def _admissible_fit(fit: rf.JointFit, Kinv: np.ndarray) -> np.ndarray:
    m = fit.p_hat @ Kinv[:, :2].T + Kinv[:, 2]
    ok = np.einsum("pnk,pk->pn", m, fit.n).min(axis=1) > 0.0
    for R, T in ((fit.R_f, fit.T_f), (fit.R_a, fit.T_a)):
        H = R + T[:, :, None] * fit.n[:, None, :]
        ok &= np.einsum("pnk,pk->pn", m, H[:, 2]).min(axis=1) > 0.0
    return ok


def _fmt(x: float, unit_scale: float) -> str:
    return f"{x / unit_scale:.3g}"


def choose_solution(
    K: np.ndarray,
    p_obs: np.ndarray,
    H_a: np.ndarray,
    f_cands: tuple,
    a_cands: tuple,
    *,
    noise_std: float | None,
    pixel_size: float | None = None,
    false_refusal: float = FALSE_REFUSAL,
) -> JointChoice:
    """Refine every (i, f) x (i, a) candidate pair jointly and decide (module docstring).

    Parameters
    ----------
    K : (3, 3). p_obs : (3, N, 2) initial, desired, auxiliary images (K's units).
    H_a : (3, 3) normalised Euclidean homography i -> a (starts the auxiliary translation).
    f_cands, a_cands : ((R, T, n), ...) admissible decompositions of ``H_if`` and ``H_ia``;
        ``n`` all zeros for a pure-rotation solution (normal unknown).
    noise_std : image noise std [K's units], or None to estimate it.
    pixel_size : one pixel in K's units, for messages in pixels (None: K's units).
    false_refusal : probability of refusing consistent views.

    Raises
    ------
    ValueError
        Views inconsistent beyond the noise (chi-square test, residual in the message), or a
        plane normal that no view determines (pure rotation and no auxiliary baseline).
    """
    K = np.asarray(K, float)
    Kinv = np.linalg.inv(K)
    N = p_obs.shape[1]
    dof = 4 * N - 14
    floor = NOISE_FLOOR_REL * 0.5 * (abs(K[0, 0]) + abs(K[1, 1]))
    given = noise_std is not None
    sigma = max(float(noise_std), floor) if given else floor
    unit, uname = (pixel_size, "px") if pixel_size else (1.0, "image units (K's)")
    pairs = [(k, l) for k in range(len(f_cands)) for l in range(len(a_cands))]
    n0, Rf0, Tf0, Ra0, Ta0 = [], [], [], [], []
    for k, l in pairs:
        Rf, Tf, nf = f_cands[k]
        Ra, _, na = a_cands[l]
        nn = nf if np.any(nf) else na
        if not np.any(nn):
            raise ValueError(
                "the initial and desired views differ by a pure rotation and the auxiliary view "
                "has no baseline (it is a pure rotation of the initial view): no view gives the "
                "plane normal; take it after a sideways camera translation of 5-10% of the "
                "distance"
            )
        n0.append(nn)
        Rf0.append(Rf)
        Tf0.append(Tf if np.any(nf) else np.zeros(3))
        Ra0.append(Ra)
        Ta0.append((H_a - Ra) @ nn)  # least-squares T_a for this normal
    thr_ref = chi2_ppf_upper(false_refusal, dof)
    x0 = [np.array(x) for x in (n0, Rf0, Tf0, Ra0, Ta0)]
    r0 = rf.joint_residuals(K, p_obs, *x0, np.repeat(p_obs[0][None], len(pairs), 0))
    c0 = np.einsum("pi,pi->p", r0.reshape(len(pairs), -1), r0.reshape(len(pairs), -1))
    # per (i, f) start, keep the (i, a) starts that fit nearly as well as its best one
    cmin = {k: min(c0[j] for j in range(len(pairs)) if pairs[j][0] == k) for k, _ in pairs}
    keep = [j for j, (k, _) in enumerate(pairs)
            if c0[j] <= max(10.0 * cmin[k], cmin[k] + 10.0 * thr_ref * sigma**2)]  # fmt: skip
    pairs = [pairs[j] for j in keep]
    fit = rf.refine_joint(K, p_obs, *(x[keep] for x in x0), sigma=sigma, stop_chi2=1e4 * thr_ref)
    cost = np.where(_admissible_fit(fit, Kinv), fit.cost, np.inf)
    if not np.any(np.isfinite(cost)):
        raise ValueError("no joint solution of the three views has positive depths in all views")
    best = int(np.argmin(cost))
    c_best = float(cost[best])
    if not given:
        sigma = max(floor, float(np.sqrt(c_best / dof)))
    S = sigma**2 * fit.cov[best]
    res_best = np.sqrt(c_best / (6 * N))
    if given and c_best / sigma**2 > thr_ref:
        raise ValueError(
            f"the three views are inconsistent beyond the image noise: RMS reprojection "
            f"residual {_fmt(res_best, unit)} {uname} of the best joint fit (chi-square "
            f"{c_best / sigma**2:.3g} with {dof} dof > {thr_ref:.3g}, the false-refusal "
            f"probability {false_refusal:g} "
            f"quantile, for a noise std of {_fmt(sigma, unit)} {uname}); e.g. images of "
            "another target, or points in a different order"
        )
    if not given and sigma > MAX_UNKNOWN_NOISE_REL * abs(K[0, 0]):
        raise ValueError(
            f"the three views are inconsistent: RMS reprojection residual "
            f"{_fmt(res_best, unit)} {uname} (noise not given; the estimated noise std "
            f"{_fmt(sigma, unit)} {uname} exceeds {MAX_UNKNOWN_NOISE_REL:g} x the focal length)"
        )
    warns = []
    a_has = bool(np.any(a_cands[pairs[best][1]][2]))
    aux_baseline = _wald(fit.T_a[best], S[rf.IDX_T_A, rf.IDX_T_A]) > chi2_ppf_upper(MODEL_LEVEL, 3)
    aux_baseline = aux_baseline and a_has
    x6 = np.concatenate([_log(fit.R_f[best]), fit.T_f[best]])
    case = "general"
    if _wald(x6, S[_MOTION, _MOTION]) <= chi2_ppf_upper(MODEL_LEVEL, 6):
        case = "trivial"
    elif _wald(fit.T_f[best], S[rf.IDX_T_F, rf.IDX_T_F]) <= chi2_ppf_upper(MODEL_LEVEL, 3):
        case = "pure_rotation"
    if case != "general":
        return _rotation_case(K, p_obs, fit, best, pairs, a_cands, case, sigma, given, dof,
                              c_best, aux_baseline, unit, uname)  # fmt: skip
    n, R, T = fit.n[best], fit.R_f[best], fit.T_f[best]
    tau = -R.T @ T
    B = fit.B[best]
    Jw = np.zeros((2, S.shape[0]))  # w = B^T (I - n n^T) tau, linearised at the fit
    Jw[:, rf.IDX_N] = -(n @ tau) * np.eye(2)
    Jw[:, rf.IDX_THETA_F] = B.T @ _skew(tau)
    Jw[:, rf.IDX_T_F] = -B.T @ R.T
    if _wald(B.T @ tau, Jw @ S @ Jw.T) <= chi2_ppf_upper(MODEL_LEVEL, 2):
        case = "along_normal"
    k_best = pairs[best][0]
    others = [j for j in range(len(pairs)) if pairs[j][0] != k_best and np.isfinite(cost[j])]
    alternatives, c_run = (), np.inf
    if others:
        run = min(others, key=lambda j: cost[j])
        d = np.concatenate([B.T @ fit.n[run], _log(R.T @ fit.R_f[run]), fit.T_f[run] - T])
        same = _wald(d, S[:8, :8]) < 1.0
        if not same:
            c_run = float(cost[run])
            ratio = np.sqrt(c_run / c_best) if c_best > 0.0 else np.inf
            gap = np.rad2deg(np.arccos(np.clip(fit.n[run] @ n, -1.0, 1.0)))
            if c_run / sigma**2 <= chi2_ppf_upper(AMBIGUITY_LEVEL, dof):
                alternatives = ((fit.R_f[run], fit.T_f[run], fit.n[run]),)
                warns.append(
                    f"low confidence in the homography solution: the runner-up fits the three "
                    f"views nearly as well (RMS residuals {_fmt(res_best, unit)} and "
                    f"{_fmt(np.sqrt(c_run / (6 * N)), unit)} {uname}, ratio {ratio:.3g}; "
                    f"normals {gap:.3g} deg apart)"
                    + ("" if aux_baseline else "; the auxiliary view has no baseline")
                )
    if len(f_cands) > 1 and not aux_baseline and not alternatives:
        warns.append("the auxiliary view has no significant baseline")
    elif len(f_cands) == 1 and not aux_baseline:
        warns.append("the auxiliary view has no baseline (not needed: the solution is unique)")
    return JointChoice(case, R, T, n, fit.R_a[best], fit.T_a[best], alternatives, *pairs[best],
                       c_best, c_run, dof, sigma, not given, _normal_std_deg(S), aux_baseline,
                       tuple(warns))  # fmt: skip


def _normal_std_deg(S: np.ndarray) -> float:
    ev = np.linalg.eigvalsh(S[rf.IDX_N, rf.IDX_N])
    return float(np.rad2deg(np.sqrt(max(ev.max(), 0.0))))


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (3,), accurate near identity; angles up to pi."""
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    th = float(np.arccos(c))
    w = vee(R)
    if th < 1e-6:
        return w
    if th < np.pi - 1e-6:
        return w * (th / np.sin(th))
    M = (R + np.eye(3)) / 2.0
    u = M[int(np.argmax(np.diag(M)))]
    return th * u / np.linalg.norm(u)


def _rotation_case(K, p_obs, fit, best, pairs, a_cands, case, sigma, given, dof, c_best,
                   aux_baseline, unit, uname):  # fmt: skip
    """Trivial / pure rotation: refit with the i -> f motion restricted, n from the auxiliary
    view, which must be a pure translation of the initial camera (its rotation not rejected)."""
    if not aux_baseline:
        raise ValueError(
            f"H_if is a pure rotation ({case}), and the auxiliary view has no baseline (it is a "
            "pure rotation of the initial view) and gives no plane normal; take it after a "
            "sideways camera translation of 5-10% of the distance"
        )
    N = p_obs.shape[1]
    free = np.ones(rf.N_MOTION_PARAMS + 2 * N, bool)
    free[rf.IDX_T_F] = False
    R0 = fit.R_f[best]
    if case == "trivial":
        free[rf.IDX_THETA_F] = False
        R0 = np.eye(3)
    ls = sorted({l for _, l in pairs if np.any(a_cands[l][2])})
    P = len(ls)
    # start: each auxiliary solution with its own normal (n is determined by the auxiliary view)
    g = rf.refine_joint(
        K, p_obs, np.stack([a_cands[l][2] for l in ls]), np.repeat(R0[None], P, 0),
        np.zeros((P, 3)), np.stack([a_cands[l][0] for l in ls]),
        np.stack([a_cands[l][1] for l in ls]), sigma=sigma, free=free,
    )  # fmt: skip
    sig2 = sigma**2 if given else max(sigma**2, float(g.cost.min()) / dof)
    rot = [_wald(_log(g.R_a[j]), sig2 * g.cov[j][rf.IDX_THETA_A, rf.IDX_THETA_A]) for j in range(P)]
    thr = chi2_ppf_upper(MODEL_LEVEL, 3)
    ok = [j for j in range(P) if rot[j] <= thr]
    deg = [float(np.rad2deg(np.linalg.norm(_log(g.R_a[j])))) for j in range(P)]
    if not ok:
        raise ValueError(
            f"H_if is a pure rotation ({case}), so n_i must come from the auxiliary view, assumed "
            f"to be a pure translation of the initial camera; but its solutions rotate by "
            f"{', '.join(f'{x:.3g}' for x in deg)} deg (significant for the image noise)"
        )
    j = min(ok, key=lambda q: rot[q])
    R = np.eye(3) if case == "trivial" else g.R_f[j]
    alts = tuple((R, np.zeros(3), g.n[q]) for q in ok if q != j)
    warns = [f"n_i from the auxiliary view, assumed a pure translation (its rotation: "
             f"{deg[j]:.3g} deg)"]  # fmt: skip
    if alts:
        warns.append("low confidence in the plane normal: both auxiliary solutions are pure "
                     "translations within the noise")  # fmt: skip
    S = sig2 * g.cov[j]
    return JointChoice(case, R, np.zeros(3), g.n[j], g.R_a[j], g.T_a[j], alts, -1, ls[j],
                       float(g.cost[j]), np.inf, dof, float(np.sqrt(sig2)), not given,
                       _normal_std_deg(S), True, tuple(warns))  # fmt: skip
