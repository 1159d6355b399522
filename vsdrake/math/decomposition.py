"""Decomposition of a Euclidean homography and selection of the true solution (numpy only).

Implements docs/method.md §3-§4 (paper Section II): :func:`decompose_homography` (Ma et al.
§5.3.3) -> :func:`filter_positive_depth` -> :func:`decompose_with_auxiliary` (an auxiliary
view picks the true solution). A pure rotation leaves the normal unobservable: its solution has
``n =`` :data:`NORMAL_UNKNOWN` (zeros, never a unit normal;
:attr:`HomographySolution.has_normal` is False). Conventions as in
:mod:`vsdrake.math.homography`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vsdrake.math.homography import (
    _as_rays,
    _condition,
    _dlt,
    _normalise,
    _points,
    _rays,
    scaled_depths,
    scaled_points,
)
from vsdrake.math.projection import normalize, validate_intrinsics
from vsdrake.math.se3 import skew, vee

__all__ = [
    "CASES",
    "NORMAL_UNKNOWN",
    "HomographySolution",
    "HomographyDecomposition",
    "decompose_homography",
    "filter_positive_depth",
    "decompose_with_auxiliary",
]

CASES = ("general", "pure_rotation", "along_normal", "trivial")
#: Normal of a pure-rotation solution: unobservable, flagged by zeros (read-only).
NORMAL_UNKNOWN = np.zeros(3)
NORMAL_UNKNOWN.setflags(write=False)

_COLLINEAR_TOL = 1e-6  # on height / longest side of every triple of points
_SIGNS = np.array([[1.0], [-1.0], [1.0], [-1.0]])


@dataclass(frozen=True)
class HomographySolution:
    """One solution ``H = R + T n^T`` (arrays stored as given).

    Attributes
    ----------
    R : (3, 3) ``R_fi``, rotates ``F_i`` coordinates into ``F_f`` (det +1).
    T : (3,) ``t_fi / d_i`` (origin of ``F_i`` in ``F_f`` over ``d_i``) [1].
    n : (3,) unit normal ``n_i`` in ``F_i`` into the object, or :data:`NORMAL_UNKNOWN`.
    """

    R: np.ndarray
    T: np.ndarray
    n: np.ndarray

    @property
    def R_if(self) -> np.ndarray:
        """(3, 3) ``R^T``: columns are the ``F_f`` axes in ``F_i``."""
        return self.R.T

    @property
    def tau(self) -> np.ndarray:
        """(3,) ``-R^T T = t_if / d_i``: final camera centre in ``F_i`` over ``d_i``."""
        return -self.R.T @ self.T

    @property
    def d_ratio(self) -> float:
        """``d_f / d_i = 1 + n^T R^T T`` (= det H); 1 for a pure rotation."""
        return float(1.0 + self.n @ (self.R.T @ self.T))

    @property
    def has_normal(self) -> bool:
        """False for a pure-rotation solution (``n`` is :data:`NORMAL_UNKNOWN`)."""
        return bool(np.any(self.n != 0.0))


@dataclass(frozen=True)
class HomographyDecomposition:
    """Result of :func:`decompose_with_auxiliary` (views: initial i, final f, auxiliary a).

    Attributes
    ----------
    solution : the chosen :class:`HomographySolution` (``R_fi``, ``t_fi/d_i``, ``n_i``).
    H, H_aux : (3, 3) normalised Euclidean homographies i -> f and i -> a.
    case : one of :data:`CASES`: ``"general"``, ``"along_normal"`` (``tau`` parallel to
        ``n_i``), ``"pure_rotation"`` (``T = 0``, ``n_i`` from the auxiliary view), or
        ``"trivial"`` (``H = I``, the initial view is the desired one: ``R = I``, ``T = 0``).
    normal_angle_deg : angle [deg] from the chosen normal to the closest admissible auxiliary
        normal; NaN if not computed.
    runner_up_angle_deg : the same for the best competing (i, f) solution; NaN if none.
    aux_rotation_deg : pure-rotation/trivial cases: rotation [deg] of the auxiliary solution
        that gave ``n_i`` (~0 for the assumed pure translation); NaN otherwise.
    n_admissible : number of (i, f) solutions passing :func:`filter_positive_depth`.
    candidates : those solutions. m_initial : (N, 3) rays of the initial image.
    warnings : notes for the user (never errors).
    """

    solution: HomographySolution
    H: np.ndarray
    H_aux: np.ndarray
    case: str
    normal_angle_deg: float
    runner_up_angle_deg: float
    aux_rotation_deg: float
    n_admissible: int
    candidates: tuple[HomographySolution, ...] = field(repr=False)
    m_initial: np.ndarray = field(repr=False)
    warnings: tuple[str, ...] = ()

    def scaled_depths(self, m_i: np.ndarray | None = None) -> np.ndarray:
        """(N,) ``Z_j^i / d_i`` (:func:`scaled_depths`); ``m_i`` defaults to ``m_initial``."""
        return scaled_depths(self.solution.n, self.m_initial if m_i is None else m_i)

    def scaled_points(self, m_i: np.ndarray | None = None) -> np.ndarray:
        """(N, 3) ``X_j^i / d_i`` in ``F_i`` (:func:`scaled_points`)."""
        return scaled_points(self.solution.n, self.m_initial if m_i is None else m_i)


# -------------------------------------------------------------------------- §2 decomposition


def _decompose(H: np.ndarray, U: np.ndarray, s: np.ndarray, Vt: np.ndarray, tol: float):
    """Ma et al. §5.3.3 for stacked normalised ``H`` (k, 3, 3) and their SVDs.

    Returns one ``(case, Rs, Ts, Ns)`` per homography, solutions stacked along axis 0.
    """
    s1, s3 = s[:, 0], s[:, 2]
    # two singular values equal (translation along the normal): radicand 0 exactly, u1 = u2
    a = np.where(1.0 - s3 < tol, 0.0, np.sqrt(np.maximum(1.0 - s3 * s3, 0.0)))
    b = np.where(s1 - 1.0 < tol, 0.0, np.sqrt(np.maximum(s1 * s1 - 1.0, 0.0)))
    c = np.sqrt(np.maximum(s1 * s1 - s3 * s3, 1e-300))
    v1, v2 = Vt[:, 0], Vt[:, 1]  # columns of V; v3 flipped so that det V = +1, then
    v3 = Vt[:, 2] * np.sign(np.linalg.det(Vt))[:, None]  # v2 x v1 = -v3, v2 x v3 = v1
    a, b, c = a[:, None, None], b[:, None, None], c[:, None, None]
    u = (a * v1[:, None] + _SIGNS[:2] * b * v3[:, None]) / c  # (k, 2, 3): u1, u2
    N = (_SIGNS[:2] * b * v1[:, None] - a * v3[:, None]) / c  # v2 x u
    Hv2 = np.einsum("kij,kj->ki", H, v2)
    # R = W U^T, U = [v2, u, N], W = [H v2, H u, H v2 x H u]; as v2 v2^T + u u^T = I - N N^T,
    # R = H + ((H v2) x (H u) - H N) N^T, with (H v2) x (H u) = [H v2] H u.
    Ht = np.swapaxes(H, 1, 2)
    D = u @ np.swapaxes(skew(Hv2) @ H, 1, 2) - N @ Ht
    Ur, _, Vr = np.linalg.svd(H[:, None] + D[..., None] * N[..., None, :])
    R = Ur @ Vr  # det W U^T = |H v2 x H u|^2 > 0, so this polar factor is proper (det +1)
    T = np.einsum("kmij,kmj->kmi", H[:, None] - R, N)
    out = []
    for j in range(H.shape[0]):
        if a[j, 0, 0] == 0.0 and b[j, 0, 0] == 0.0:  # pure rotation: R = closest rotation to H
            Rj = U[j] @ Vt[j]
            if np.linalg.det(Rj) < 0.0:
                Rj = (U[j] * [1.0, 1.0, -1.0]) @ Vt[j]
            out.append(("pure_rotation", Rj[None], np.zeros((1, 3)), np.zeros((1, 3))))
            continue
        along = a[j, 0, 0] == 0.0 or b[j, 0, 0] == 0.0
        k = [0, 0] if along else [0, 0, 1, 1]
        sg = _SIGNS[: len(k)]
        out.append(("along_normal" if along else "general", R[j, k], T[j, k] * sg, N[j, k] * sg))
    return out


def _solutions(Rs, Ts, Ns) -> tuple[HomographySolution, ...]:
    return tuple(HomographySolution(Rs[k], Ts[k], Ns[k]) for k in range(Rs.shape[0]))


def decompose_homography(H: np.ndarray, tol: float = 1e-6) -> list[HomographySolution]:
    """All solutions ``H = R + T N^T`` of a Euclidean homography (Ma et al. §5.3.3).

    Parameters
    ----------
    H : (3, 3), with the positive-depth sign of :func:`euclidean_homography`; its scale is
        normalised here (``sigma_2 = 1``).
    tol : two singular values are equal if ``sigma_1 - 1 < tol`` or ``1 - sigma_3 < tol``
        (translation along the normal); both, e.g. ``sigma_1 - sigma_3 < tol``, mean a pure
        rotation. Use ~1e-3 with noisy data.

    Returns
    -------
    list of :class:`HomographySolution` with ``det R = +1`` (orthonormalised by SVD):
    4 in general, ``(R1, T1, N1), (R1, -T1, -N1), (R2, T2, N2), (R2, -T2, -N2)``;
    2, ``(R1, +-T1, +-N1)``, for a translation along the normal (``u1 = u2``);
    1 for a pure rotation: ``R`` closest to ``H``, ``T = 0``, ``n =`` :data:`NORMAL_UNKNOWN`.
    """
    H = np.asarray(H, dtype=float)
    if H.shape != (3, 3) or not np.all(np.isfinite(H)):
        raise ValueError(f"H: expected a finite 3x3 matrix, got shape {H.shape}")
    U, s, Vt = np.linalg.svd(H)
    if not s[1] > 0.0:
        raise ValueError("H: degenerate homography (rank < 2)")
    return list(
        _solutions(*_decompose((H / s[1])[None], U[None], (s / s[1])[None], Vt[None], tol)[0][1:])
    )


def _admissible(Rs, Ts, Ns, m_src: np.ndarray, m_dst: np.ndarray) -> np.ndarray:
    """(k,) mask of the positive-depth tests of docs/method.md §3."""
    nf = np.einsum("kij,kj->ki", Rs, Ns)  # n_f = R N, and N^T R^T T = n_f^T T
    ok = (m_src @ Ns.T).min(axis=0) > 0.0
    ok &= (m_dst @ nf.T).min(axis=0) > 0.0
    return ok & (np.einsum("ki,ki->k", nf, Ts) > -1.0)


def filter_positive_depth(
    solutions: list[HomographySolution], m_src: np.ndarray, m_dst: np.ndarray
) -> list[HomographySolution]:
    """Keep the physically admissible solutions (docs/method.md §3, "4 -> 2"), in order.

    Kept if ``N^T m_src,j > 0`` and ``(R N)^T m_dst,j > 0`` for all j (positive depths in both
    views) and ``1 + N^T R^T T > 0`` (both cameras on the same side of the plane); not Ma's
    ``N^T e3 > 0`` shortcut. Pure-rotation solutions (no normal) are passed through.
    ``m_src``, ``m_dst``: (N, 3) normalised rays ``K^{-1} p~`` (or (N, 2)) of the two views.
    """
    ms, md = _as_rays(m_src, "m_src"), _as_rays(m_dst, "m_dst")
    if ms.shape != md.shape:
        raise ValueError(f"m_src and m_dst: shapes differ, {ms.shape} and {md.shape}")
    if not solutions:
        return []
    Rs, Ts, Ns = (np.stack([getattr(x, a) for x in solutions]) for a in "RTn")
    keep = _admissible(Rs, Ts, Ns, ms, md) | ~np.any(Ns != 0.0, axis=1)
    return [x for x, k in zip(solutions, keep.tolist(), strict=True) if k]


# ------------------------------------------------------------ §2 selection by auxiliary view


def _angles_deg(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(k,) angle [deg] from each unit row of A to the closest row of B, ``2 asin(|a-b|/2)``."""
    dist = np.sqrt(((A[:, None, :] - B[None, :, :]) ** 2).sum(axis=-1)).min(axis=1)
    return np.rad2deg(2.0 * np.arcsin(np.minimum(dist / 2.0, 1.0)))


def _pick(score: np.ndarray, floor: float) -> tuple[int, float, int, float, bool]:
    """Best index and score, runner-up index and score (inf if none), and whether the
    runner-up is clearly worse: ``runner >= max(floor, 2 * best)``."""
    sc = score.tolist()
    k = min(range(len(sc)), key=sc.__getitem__)
    k2 = min((j for j in range(len(sc)) if j != k), key=sc.__getitem__, default=-1)
    runner = sc[k2] if k2 >= 0 else float("inf")
    return k, sc[k], k2, runner, runner >= max(floor, 2.0 * sc[k])


_NAN = float("nan")
_NO_BASELINE = (
    "the auxiliary view has no baseline (it is a pure rotation of the initial view) and gives "
    "no plane normal; take it after a sideways camera translation of 5-10% of the distance"
)


def _by_aux_normal(cands: tuple[HomographySolution, ...], aux, amax: float):
    """General case: the (i, f) solution whose normal best matches an auxiliary one."""
    if aux is None:
        if len(cands) > 1:
            raise ValueError(f"{len(cands)} admissible solutions for H_if, and {_NO_BASELINE}")
        return cands[0], _NAN, _NAN, _NAN, (_NO_BASELINE,)
    Ns = np.stack([c.n for c in cands])
    k, angle, k2, runner, clear = _pick(_angles_deg(Ns, aux[1]), amax)
    if len(cands) == 1:
        w = f"the auxiliary view disagrees with the unique solution's normal by {angle:.3g} deg"
        return cands[0], angle, _NAN, _NAN, (w,) if angle >= amax else ()
    if angle >= amax:
        raise ValueError(
            f"the auxiliary view confirms no solution: best normal match {angle:.3g} deg >= "
            f"{amax:g} deg (noise, or the views are inconsistent)"
        )
    if clear:
        return cands[k], angle, runner, _NAN, ()
    spread = float(_angles_deg(Ns[k : k + 1], Ns[k2 : k2 + 1])[0])
    if spread >= amax:
        raise ValueError(
            f"the auxiliary view does not disambiguate the decomposition: normal matches "
            f"{angle:.3g} deg (best) and {runner:.3g} deg (runner-up); e.g. its camera centre "
            "equals, or is close to, the final one"
        )
    w = f"the admissible solutions nearly coincide (normals {spread:.3g} deg apart)"
    return cands[k], angle, runner, _NAN, (w,)


def _by_aux_translation(R: np.ndarray, aux, amax: float, case: str):
    """Pure rotation: ``n_i`` from the auxiliary solution with the smallest rotation."""
    if aux is None:
        raise ValueError(f"H_if is a pure rotation ({case}), and {_NO_BASELINE}")
    Ra, Na = aux
    rot = np.arctan2(np.linalg.norm(vee(Ra), axis=-1), (np.trace(Ra, 0, 1, 2) - 1.0) / 2.0)
    l, best, _, runner, clear = _pick(np.rad2deg(rot), 0.0)
    if best >= amax or not clear:
        raise ValueError(
            f"H_if is a pure rotation ({case}), so n_i must come from the auxiliary view, "
            "assumed to be a pure translation of the initial camera; but its admissible "
            f"solutions rotate by {best:.3g} and {runner:.3g} deg (limit {amax:g} deg)"
        )
    w = f"n_i from the auxiliary view, assumed a pure translation (its rotation: {best:.3g} deg)"
    return HomographySolution(R, np.zeros(3), Na[l]), _NAN, _NAN, best, (w,)


def decompose_with_auxiliary(
    K: np.ndarray,
    p_initial: np.ndarray,
    p_desired: np.ndarray,
    p_auxiliary: np.ndarray,
    *,
    tol_pure_rotation: float = 1e-6,
    max_normal_angle_deg: float = 5.0,
) -> HomographyDecomposition:
    """``R_fi``, ``t_fi/d_i`` and ``n_i`` from the initial, desired and auxiliary images.

    ``H_if`` and ``H_ia`` are estimated as in :func:`euclidean_homography`, decomposed and
    filtered (:func:`filter_positive_depth`, all points in both views). Both are written in
    ``F_i``, so the true ``n_i`` is in both sets: ``(k*, l*) = argmin ||N_k - N'_l||`` is
    accepted if its angle is below ``max_normal_angle_deg`` and the best other (i, f)
    solution's is at least ``max(max_normal_angle_deg, 2 * best)``, or if the two (i, f)
    normals are themselves closer than ``max_normal_angle_deg`` (they nearly coincide near a
    translation along the normal; warning). A unique admissible (i, f) solution is taken as is.

    Pure rotation (see :func:`decompose_homography`; ``"trivial"`` if also ``max|H - I| <
    tol_pure_rotation``): ``R_fi`` = closest rotation to ``H`` (``I`` if trivial), ``T = 0``,
    and ``n_i`` from the admissible (i, a) solution with the smallest rotation. This **assumes
    that the auxiliary view is a pure translation of the initial camera**: that rotation must
    be below ``max_normal_angle_deg`` and half the runner-up's.

    Parameters
    ----------
    K : (3, 3) intrinsics.
    p_initial, p_desired, p_auxiliary : (N, 2) image points of views i, f, a in K's
        coordinates (N >= 4, same order, no three collinear).
    tol_pure_rotation : singular-value tolerance (~1e-3 with noisy images).
    max_normal_angle_deg : acceptance threshold [deg], see above.

    Raises
    ------
    ValueError
        Invalid input (shapes, NaN/inf, ``K``, collinear or repeated points, inconsistent
        depth signs), no admissible solution, or an auxiliary view that does not disambiguate
        (e.g. its centre equals the final one, or it has no baseline when one is needed).
    """
    names = ("p_initial", "p_desired", "p_auxiliary")
    m2 = normalize(validate_intrinsics(K), _points(names, p_initial, p_desired, p_auxiliary))
    m = _rays(m2)
    Hs, Us, ss, Vts = _normalise(_dlt(*_condition(m2, names)), m, ("H_if", "H_ia"))
    tol, amax = tol_pure_rotation, max_normal_angle_deg
    (case, Rs, Ts, Ns), (case_a, Ra, Ta, Na) = _decompose(Hs, Us, ss, Vts, tol)
    aux = None  # admissible (R', N') of H_ia, if it has a baseline
    if case_a != "pure_rotation":
        keep = _admissible(Ra, Ta, Na, m[0], m[2])
        if not np.any(keep):
            raise ValueError("H_ia: no decomposition passes the positive-depth tests")
        aux = Ra[keep], Na[keep]
    if case == "pure_rotation":
        if float(np.abs(Hs[0] - np.eye(3)).max()) < tol:
            case, Rs = "trivial", np.eye(3)[None]
        result = _by_aux_translation(Rs[0], aux, amax, case)
        cands = (HomographySolution(Rs[0], np.zeros(3), NORMAL_UNKNOWN),)
    else:
        keep = _admissible(Rs, Ts, Ns, m[0], m[1])
        cands = _solutions(Rs[keep], Ts[keep], Ns[keep])
        if not cands:
            raise ValueError("H_if: no decomposition passes the positive-depth tests")
        result = _by_aux_normal(cands, aux, amax)
    sol, angle, runner, aux_rot, warns = result
    return HomographyDecomposition(
        solution=sol, H=Hs[0], H_aux=Hs[1], case=case, normal_angle_deg=angle,
        runner_up_angle_deg=runner, aux_rotation_deg=aux_rot, n_admissible=len(cands),
        candidates=cands, m_initial=m[0], warnings=warns,
    )  # fmt: skip
