"""Joint refinement of the three planning views: a small bundle adjustment (numpy only).

Model (conventions of :mod:`vsdrake.math.homography`; plane ``n^T X_i = 1`` in ``F_i``, i.e.
``d_i = 1``). Unknowns, ``14 + 2N`` of them:

* ``n`` (2 dof): the unit plane normal in ``F_i``, shared by both relative motions;
* ``R_f, T_f`` (6) and ``R_a, T_a`` (6): the motions initial -> desired and initial ->
  auxiliary (``T = t / d_i``);
* ``p_hat`` (2N): the noise-free initial image points (K's image units). A target point is
  ``X_j = m_j / (n^T m_j)``, ``m_j = K^{-1} [p_hat_j; 1]``, so its image in view v is
  ``pi(K H_v m_j)`` with ``H_v = R_v + T_v n^T`` (depth cancels in the projection).

Residuals (``6N``, K's image units): ``p_hat - p_i``, ``pi(K H_f m) - p_f``,
``pi(K H_a m) - p_a``; with independent isotropic image noise of standard deviation ``sigma``,
the minimum of ``|r|^2 / sigma^2`` is chi-square distributed with ``6N - (14 + 2N) = 4N - 14``
degrees of freedom (2 for four points: each homography is exactly determined by four points,
the shared normal adds 2 constraints), to first order. Fixing parameters (``free`` mask)
gives the restricted models (pure rotation ``T_f = 0``, trivial ``R_f = I, T_f = 0``, pure
translation of the auxiliary view ``R_a = I``).

Minimised by Levenberg-Marquardt, batched over P starting points (the candidate pairs of the
two decompositions), with right-multiplicative rotation updates ``R <- R exp([dtheta])`` and
normal updates ``n <- normalise(n + B dn)`` (``B``: (3, 2) orthonormal tangent basis at ``n``).
``(J^T J)^{-1} sigma^2`` at the minimum is the Gauss-Newton covariance of the parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsdrake.math.se3 import skew

__all__ = [
    "N_MOTION_PARAMS",
    "IDX_N",
    "IDX_THETA_F",
    "IDX_T_F",
    "IDX_THETA_A",
    "IDX_T_A",
    "JointFit",
    "tangent_basis",
    "joint_residuals",
    "refine_joint",
]

N_MOTION_PARAMS = 14
IDX_N, IDX_THETA_F, IDX_T_F = slice(0, 2), slice(2, 5), slice(5, 8)
IDX_THETA_A, IDX_T_A = slice(8, 11), slice(11, 14)


@dataclass(frozen=True)
class JointFit:
    """Refined parameters of P starting points (see the module docstring).

    Attributes
    ----------
    n : (P, 3); R_f, R_a : (P, 3, 3); T_f, T_a : (P, 3); p_hat : (P, N, 2).
    cost : (P,) sum of squared residuals [K's image units^2].
    cov : (P, 14 + 2N, 14 + 2N) ``(J^T J)^+`` over the free parameters (zero rows and columns
        for fixed ones); multiply by ``sigma^2`` for the covariance.
    B : (P, 3, 2) tangent basis of ``n`` the normal block of ``cov`` refers to.
    iterations : LM iterations run.
    """

    n: np.ndarray
    R_f: np.ndarray
    T_f: np.ndarray
    R_a: np.ndarray
    T_a: np.ndarray
    p_hat: np.ndarray
    cost: np.ndarray
    cov: np.ndarray
    B: np.ndarray
    iterations: int


def tangent_basis(n: np.ndarray) -> np.ndarray:
    """(P, 3, 2) orthonormal ``[b1 b2]`` with ``b1, b2 ⟂ n`` for unit normals ``n`` (P, 3)."""
    a = np.zeros_like(n)
    use_x = np.abs(n[:, 0]) < 0.9
    a[use_x, 0] = 1.0
    a[~use_x, 1] = 1.0
    b1 = a - np.einsum("pi,pi->p", a, n)[:, None] * n
    b1 /= np.sqrt(np.einsum("pi,pi->p", b1, b1))[:, None]
    b2 = n[:, [1, 2, 0]] * b1[:, [2, 0, 1]] - n[:, [2, 0, 1]] * b1[:, [1, 2, 0]]
    return np.stack([b1, b2], axis=2)


def _exp_so3(w: np.ndarray) -> np.ndarray:
    """(P, 3, 3) ``exp([w])`` (Rodrigues, series near 0)."""
    th = np.linalg.norm(w, axis=1)
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    W = skew(w)
    return np.eye(3) + a[:, None, None] * W + b[:, None, None] * (W @ W)


def _project(K, Kinv, n, R_f, T_f, R_a, T_a, p_hat):
    """Both views at once: rays m (P, N, 3), H (P, 2, 3, 3), projections q (P, 2, N, 2),
    depths-like z (P, 2, N)."""
    m = p_hat @ Kinv[:, :2].T + Kinv[:, 2]
    H = np.stack([R_f, R_a], axis=1) + np.stack([T_f, T_a], axis=1)[..., None] * n[:, None, None]
    y = np.einsum("pvij,pnj->pvni", K @ H, m)
    z = y[..., 2]
    return m, H, y[..., :2] / z[..., None], z


def joint_residuals(K, p_obs, n, R_f, T_f, R_a, T_a, p_hat) -> np.ndarray:
    """(P, 3, N, 2) residuals (initial, desired, auxiliary) of the model; see module doc.

    ``p_obs``: (3, N, 2) observed initial, desired and auxiliary images; the others as in
    :class:`JointFit`.
    """
    K = np.asarray(K, dtype=float)
    _, _, q, _ = _project(K, np.linalg.inv(K), n, R_f, T_f, R_a, T_a, p_hat)
    return np.concatenate([(p_hat - p_obs[0])[:, None], q - p_obs[1:]], axis=1)


def _residuals_jacobian(K, Kinv, p_obs, n, B, R_f, T_f, R_a, T_a, p_hat):
    P, N = p_hat.shape[:2]
    npar = N_MOTION_PARAMS + 2 * N
    m, H, q, z = _project(K, Kinv, n, R_f, T_f, R_a, T_a, p_hat)
    # A = d pi / dy K = (K[:2] - q K[2]) / z: (P, 2, N, 2, 3)
    A = (K[:2] - q[..., None] * K[2]) / z[..., None, None]
    AR = A @ np.stack([R_f, R_a], axis=1)[:, :, None]
    mm = m[:, None, :, None, :]
    dth = mm[..., [1, 2, 0]] * AR[..., [2, 0, 1]] - mm[..., [2, 0, 1]] * AR[..., [1, 2, 0]]
    nm = np.einsum("pnk,pk->pn", m, n)
    mB = np.einsum("pnk,pkj->pnj", m, B)
    AT = np.einsum("pvnik,pvk->pvni", A, np.stack([T_f, T_a], axis=1))
    dp = A @ (H @ Kinv[:, :2])[:, :, None]  # (P, 2, N, 2, 2)
    J = np.zeros((P, 3, N, 2, npar))
    jj = np.arange(N)
    for c in range(2):
        J[:, 0, jj, c, N_MOTION_PARAMS + 2 * jj + c] = 1.0
        J[:, 1:, jj, :, N_MOTION_PARAMS + 2 * jj + c] = np.moveaxis(dp[..., c], 2, 0)
    J[:, 1:, :, :, IDX_N] = AT[..., None] * mB[:, None, :, None, :]
    J[:, 1, :, :, IDX_THETA_F] = dth[:, 0]
    J[:, 2, :, :, IDX_THETA_A] = dth[:, 1]
    AnT = A * nm[:, None, :, None, None]
    J[:, 1, :, :, IDX_T_F] = AnT[:, 0]
    J[:, 2, :, :, IDX_T_A] = AnT[:, 1]
    r = np.concatenate([(p_hat - p_obs[0])[:, None], q - p_obs[1:]], axis=1)
    return r.reshape(P, -1), J.reshape(P, 6 * N, npar)


def refine_joint(
    K: np.ndarray,
    p_obs: np.ndarray,
    n: np.ndarray,
    R_f: np.ndarray,
    T_f: np.ndarray,
    R_a: np.ndarray,
    T_a: np.ndarray,
    *,
    sigma: float,
    free: np.ndarray | None = None,
    max_iter: int = 30,
    stop_chi2: float = np.inf,
) -> JointFit:
    """Levenberg-Marquardt on the joint model from P starting points (batched).

    Parameters
    ----------
    K : (3, 3) intrinsics. p_obs : (3, N, 2) observed initial, desired, auxiliary images.
    n : (P, 3) unit normals; R_f, R_a : (P, 3, 3); T_f, T_a : (P, 3) starting points (the
        initial image points start at the observed ones).
    sigma : noise level [K's units] that scales the stopping rules: a start stops when one
        step lowers ``|r|^2`` by less than ``1e-6 sigma^2`` (at the noise floor one step
        suffices), or when the Gauss-Newton model's minimum exceeds ``stop_chi2 sigma^2``
        (a start that no test could accept).
    free : (14 + 2N,) bool mask of the parameters to refine (default all).
    max_iter : iteration limit.
    """
    K = np.asarray(K, dtype=float)
    Kinv = np.linalg.inv(K)
    p_obs = np.asarray(p_obs, dtype=float)
    P, N = n.shape[0], p_obs.shape[1]
    npar = N_MOTION_PARAMS + 2 * N
    free = np.ones(npar, bool) if free is None else np.asarray(free, bool)
    st = [np.array(x, dtype=float, copy=True) for x in (n, R_f, T_f, R_a, T_a)]
    st.append(np.repeat(p_obs[0][None], P, axis=0))
    lam = np.full(P, 1e-4)
    active = np.ones(P, bool)
    sig2 = float(sigma) ** 2
    eye = np.eye(int(free.sum()))
    # round-off level of |r|^2: below it no decrease is meaningful
    tiny = 6 * N * (1e-14 * (np.abs(p_obs).max() + np.abs(K[:2, :3]).max())) ** 2
    it = 0
    B = tangent_basis(st[0])
    r, J = _residuals_jacobian(K, Kinv, p_obs, st[0], B, *st[1:])
    cost = np.einsum("pi,pi->p", r, r)
    for it in range(1, max_iter + 1):  # noqa: B007
        Jf = J[:, :, free]
        A = np.swapaxes(Jf, 1, 2) @ Jf
        g = np.einsum("pij,pi->pj", Jf, r)
        diag = np.einsum("pii->pi", A)
        damp = lam[:, None] * (diag + 1e-12 * diag.max(axis=1, keepdims=True))
        Ad = A + damp[:, :, None] * eye
        step = np.linalg.solve(Ad, -g[..., None])[..., 0]
        # cost after the step by the linear model of r (the damped step minimises it nearly)
        model = cost + 2.0 * np.einsum("pi,pi->p", g, step)
        model += np.einsum("pi,pij,pj->p", step, A, step)
        pred = cost - model
        # geodesic acceleration (Transtrum & Sethna): r'' along the step by finite
        # differences, a = -(A + damp)^-1 J^T r''; step + a/2 follows curved valleys
        full = np.zeros((P, npar))
        small = np.ones(P, bool)
        if it > 1:  # (the first step from a start that is exact needs none)
            full[:, free] = _GEO_H * step
            rh = _resid(K, Kinv, p_obs, _apply(st, B, full))
            rpp = (2.0 / _GEO_H) * ((rh - r) / _GEO_H - np.einsum("pij,pj->pi", Jf, step))
            acc = np.linalg.solve(Ad, -np.einsum("pij,pi->pj", Jf, rpp)[..., None])[..., 0]
            small = np.linalg.norm(acc, axis=1) <= 1.5 * np.linalg.norm(step, axis=1)
            step = step + np.where(small, 0.5, 0.0)[:, None] * acc
        full[:, free] = step
        cand = _apply(st, B, full)
        rc = _resid(K, Kinv, p_obs, cand)
        cc = np.einsum("pi,pi->p", rc, rc)
        ok = active & np.isfinite(cc) & (cc < cost) & small
        for s, c in zip(st, cand, strict=True):
            s[ok] = c[ok]
        err = np.abs(cc - model)  # the linear model's error: bounds what one more step gains
        cost = np.where(ok, cc, cost)
        lam = np.where(ok, np.maximum(lam / 10.0, 1e-12), lam * 10.0)
        done = (ok & (err < 1e-6 * sig2 + tiny)) | (pred < 1e-9 * sig2 + tiny)
        # no test could accept it: still above stop_chi2 after two steps, or converging there
        done |= (cost > stop_chi2 * sig2) & ((ok & (err < 0.5 * cost)) | (it >= 4))
        done |= cost > 1e6 * stop_chi2 * sig2
        done |= lam > 1e8
        active &= ~done
        if not np.any(active):
            break
        if np.any(ok):
            B = tangent_basis(st[0])
            r, J = _residuals_jacobian(K, Kinv, p_obs, st[0], B, *st[1:])
    Jf = J[:, :, free]  # at the last linearisation point (one converged step before the end)
    try:
        C = np.linalg.inv(A)
        if not np.all(np.isfinite(C)):
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        C = np.linalg.pinv(A, hermitian=True)
    cov = np.zeros((P, npar, npar))
    cov[:, free[:, None] & free[None, :]] = C.reshape(P, -1)
    return JointFit(*st[:5], p_hat=st[5], cost=cost, cov=cov, B=B, iterations=it)


_GEO_H = 0.1  # finite-difference step (fraction of the LM step) of the geodesic acceleration


def _resid(K, Kinv, p_obs, st):
    _, _, q, _ = _project(K, Kinv, *st)
    return np.concatenate([(st[5] - p_obs[0])[:, None], q - p_obs[1:]], axis=1).reshape(
        q.shape[0], -1
    )


def _apply(st, B, d):
    n, R_f, T_f, R_a, T_a, p_hat = st
    n2 = n + np.einsum("pij,pj->pi", B, d[:, IDX_N])
    n2 /= np.linalg.norm(n2, axis=1, keepdims=True)
    return [
        n2,
        R_f @ _exp_so3(d[:, IDX_THETA_F]),
        T_f + d[:, IDX_T_F],
        R_a @ _exp_so3(d[:, IDX_THETA_A]),
        T_a + d[:, IDX_T_A],
        p_hat + d[:, N_MOTION_PARAMS:].reshape(p_hat.shape),
    ]
