"""Planar homography: estimation, Euclidean normalisation, decomposition, selection (numpy only).

Implements math.md §1–§3 (paper Section II). Conventions (:mod:`vsdrake.conventions`):
``X_f = R_fi X_i + t_fi``, plane ``{X_i : n_i^T X_i = d_i}`` with ``|n_i| = 1``, ``d_i > 0``
(``n_i`` points from the camera into the object), so ``H = R_fi + (t_fi / d_i) n_i^T`` and
``Z_f m_f = Z_i H m_i`` for normalised rays ``m = K^{-1} p~ = [X/Z, Y/Z, 1]``.

Pipeline: :func:`euclidean_homography` -> :func:`decompose_homography` (Ma et al. §5.3.3) ->
:func:`filter_positive_depth` -> :func:`decompose_with_auxiliary` (an auxiliary view picks the
true solution) -> :func:`scaled_depths`, :func:`scaled_points`, :func:`depth_ratios`.
A pure rotation leaves the normal unobservable: its solution has ``n =`` :data:`NORMAL_UNKNOWN`
(zeros, never a unit normal; :attr:`HomographySolution.has_normal` is False).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from vsdrake.math.projection import normalize, validate_image_points, validate_intrinsics
from vsdrake.math.se3 import skew, vee

__all__ = [
    "CASES",
    "NORMAL_UNKNOWN",
    "HomographySolution",
    "HomographyDecomposition",
    "check_no_three_collinear",
    "estimate_homography",
    "euclidean_homography",
    "decompose_homography",
    "filter_positive_depth",
    "decompose_with_auxiliary",
    "scaled_depths",
    "scaled_points",
    "depth_ratios",
    "four_point_basis",
    "frame_depth_ratios",
]

#: Values of :attr:`HomographyDecomposition.case`.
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


# ---------------------------------------------------------------------------- §1 estimation


@lru_cache(maxsize=64)
def _triples(n: int) -> np.ndarray:
    return np.array(list(itertools.combinations(range(n), 3)), dtype=np.intp).reshape(-1, 3)


def _condition(q: np.ndarray, names: tuple[str, ...], tol: float = _COLLINEAR_TOL):
    """Hartley conditioning of stacked views (V, N, 2) + collinearity test of each view.

    Returns the centroids (V, 2), scales (V,) and conditioned homogeneous points (V, N, 3).
    """
    n = q.shape[1]
    c = np.add.reduce(q, axis=1) / n
    d = q - c[:, None, :]
    md = np.add.reduce(np.sqrt(np.add.reduce(d * d, axis=2)), axis=1) / n
    same = ~(md > 1e-12 * (1.0 + np.abs(c).sum(axis=1)))
    if np.any(same):
        raise ValueError(
            f"{names[int(np.argmax(same))]}: three collinear or repeated points "
            "(all points coincide)"
        )
    s = np.sqrt(2.0) / md
    qh = np.ones(q.shape[:2] + (3,))
    qh[:, :, :2] = s[:, None, None] * d
    idx = _triples(n)
    tri = qh[:, idx]  # (V, T, 3, 3): rows are the homogeneous points of each triple
    e = tri[:, :, [1, 2, 0], :2] - tri[:, :, :, :2]
    longest2 = np.maximum(np.max(np.einsum("vtij,vtij->vti", e, e), axis=2), 1e-300)
    flat = np.abs(np.linalg.det(tri)) / longest2
    if np.any(flat <= tol):  # flat = 2 area / longest side^2 = height / longest side
        v, k = np.unravel_index(int(np.argmin(flat)), flat.shape)
        raise ValueError(
            f"{names[v]}: three collinear or repeated points (indices {idx[k].tolist()}, "
            f"height / longest side = {flat[v, k]:.3g} <= {tol:g})"
        )
    return c, s, qh


def _dlt(c: np.ndarray, s: np.ndarray, qh: np.ndarray) -> np.ndarray:
    """Normalised DLT from view 0 to each view j >= 1 (:func:`_condition` outputs).

    Returns (V - 1, 3, 3), arbitrary scale. For N = 4 the DLT interpolates and its null vector
    is computed in closed form (projective bases ``B = [q1 q2 q3] diag(l)``, ``B l = q4``,
    ``H = B_j B_0^{-1}``; non-singular by the collinearity test); for N > 4 by the SVD.
    """
    n = qh.shape[1]
    if n == 4:
        Q = np.swapaxes(qh[:, :3], 1, 2)  # columns q1, q2, q3
        B = Q * np.linalg.solve(Q, qh[:, 3, :, None])[:, None, :, 0]
        Hh = B[1:] @ np.linalg.inv(B[0])
    else:
        A = np.zeros((qh.shape[0] - 1, 2 * n, 9))
        qs, qd = qh[0], qh[1:]
        A[:, 0::2, 3:6] = -qs
        A[:, 0::2, 6:9] = qd[:, :, 1:2] * qs
        A[:, 1::2, 0:3] = qs
        A[:, 1::2, 6:9] = -qd[:, :, 0:1] * qs
        Hh = np.linalg.svd(A, full_matrices=False)[2][:, -1].reshape(-1, 3, 3)
    Ts = np.array([[s[0], 0.0, -s[0] * c[0, 0]], [0.0, s[0], -s[0] * c[0, 1]], [0.0, 0.0, 1.0]])
    Td_inv = np.zeros((qh.shape[0] - 1, 3, 3))
    Td_inv[:, 0, 0] = Td_inv[:, 1, 1] = 1.0 / s[1:]
    Td_inv[:, :2, 2] = c[1:]
    Td_inv[:, 2, 2] = 1.0
    return Td_inv @ Hh @ Ts


def _points(names: tuple[str, ...], *points: np.ndarray) -> np.ndarray:
    """Validated image points stacked as (V, N, 2): N >= 4 and the same N in every view."""
    pts = [validate_image_points(p, name) for name, p in zip(names, points, strict=True)]
    if len({p.shape[0] for p in pts}) > 1:
        got = ", ".join(f"{nm}: {p.shape[0]}" for nm, p in zip(names, pts, strict=True))
        raise ValueError(f"need the same number of points in every image, got {got}")
    return np.stack(pts)


def _rays(m2: np.ndarray) -> np.ndarray:
    """Homogeneous rays (..., N, 3) from normalised coordinates (..., N, 2)."""
    m = np.ones(m2.shape[:-1] + (3,))
    m[..., :2] = m2
    return m


def check_no_three_collinear(q: np.ndarray, name: str = "points", tol: float = _COLLINEAR_TOL):
    """Raise ``ValueError`` if three points of ``q`` (N, 2), N >= 3, are collinear or repeated.

    On Hartley-conditioned points (centroid 0, mean distance sqrt 2), each triple is tested
    by ``|det[q~_a q~_b q~_c]| / (longest side)^2 <= tol``: twice its area over its longest
    side squared, i.e. the height of the triangle relative to its size (scale invariant; two
    coincident points give 0). Every triple is tested (N choose 3; N is small).
    """
    _condition(validate_image_points(q, name, min_points=3)[None], (name,), tol)


def estimate_homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Normalised DLT (Hartley conditioning): ``G`` (3, 3) with ``dst~ ∝ G src~``.

    ``src``, ``dst``: (N, 2) points, N >= 4 (algebraic least squares for N > 4), no three
    collinear in either image. ``G`` is returned with unit Frobenius norm (sign arbitrary).
    """
    names = ("src", "dst")
    G = _dlt(*_condition(_points(names, src, dst), names))[0]
    return G / np.linalg.norm(G)


def _normalise(Hr: np.ndarray, m: np.ndarray, names: tuple[str, ...]):
    """Scale (k, 3, 3) views 0 -> j to ``sigma_2 = 1`` with positive depths: ``H, U, s, Vt``.

    ``m``: (k + 1, N, 3) rays of view 0 and the k others; ``names``: one per homography.
    """
    U, s, Vt = np.linalg.svd(Hr)
    if not np.all(s[:, 1] > 0.0):
        raise ValueError(f"{names}: degenerate homography (rank < 2)")
    H, s = Hr / s[:, 1, None, None], s / s[:, 1:2]
    sg = np.einsum("kij,kij->ki", m[1:], m[0] @ np.swapaxes(H, 1, 2))  # Z_j/Z_0 |m_j|^2
    flip = sg.max(axis=1) < 0.0
    bad = ~flip & ~(sg.min(axis=1) > 0.0)
    if np.any(bad):
        j = int(np.argmax(bad))
        raise ValueError(
            f"{names[j]}: inconsistent data, m_dst^T H m_src changes sign across points "
            f"({int(np.sum(sg[j] > 0.0))} of {sg.shape[1]} positive): points on both sides "
            "of a camera or mismatched correspondences"
        )
    H[flip] *= -1.0
    U[flip] *= -1.0
    return H, U, s, Vt


def euclidean_homography(K: np.ndarray, p_src: np.ndarray, p_dst: np.ndarray) -> np.ndarray:
    """Euclidean homography ``H ∝ K^{-1} G K`` (3, 3), normalised as in math.md §1.

    Estimated from the rays ``m = K^{-1} p~``, scaled to ``sigma_2(H) = 1`` and signed so that
    ``m_dst,j^T H m_src,j > 0`` for all j: for views i -> f it equals ``R_fi + t_fi n_i^T/d_i``.
    ``K``: (3, 3) intrinsics; ``p_src``, ``p_dst``: (N, 2) image points, N >= 4.

    Raises ``ValueError`` for bad shapes, NaN/inf, invalid ``K``, three collinear or repeated
    points, or depth signs that disagree across points (inconsistent data).
    """
    names = ("p_src", "p_dst")
    m2 = normalize(validate_intrinsics(K), _points(names, p_src, p_dst))
    return _normalise(_dlt(*_condition(m2, names)), _rays(m2), ("euclidean_homography",))[0][0]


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
    """(k,) mask of the positive-depth tests of math.md §2."""
    nf = np.einsum("kij,kj->ki", Rs, Ns)  # n_f = R N, and N^T R^T T = n_f^T T
    ok = (m_src @ Ns.T).min(axis=0) > 0.0
    ok &= (m_dst @ nf.T).min(axis=0) > 0.0
    return ok & (np.einsum("ki,ki->k", nf, Ts) > -1.0)


def _as_rays(m: np.ndarray, name: str) -> np.ndarray:
    """(N, 3) rays with third component 1, from (N, 3) rays (third > 0) or (N, 2) points."""
    m = np.asarray(m, dtype=float)
    if m.ndim != 2 or m.shape[1] not in (2, 3) or m.shape[0] < 1:
        raise ValueError(f"{name}: expected rays of shape (N, 3) or (N, 2), got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name}: contains NaN or inf")
    if m.shape[1] == 2:
        return _rays(m)
    if not np.all(m[:, 2] > 0.0):
        raise ValueError(f"{name}: rays need a positive third component (points in front)")
    return m / m[:, 2:3]


def filter_positive_depth(
    solutions: list[HomographySolution], m_src: np.ndarray, m_dst: np.ndarray
) -> list[HomographySolution]:
    """Keep the physically admissible solutions (math.md §2, "4 -> 2"), in order.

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


# ---------------------------------------------------------------- §3 scaled reconstruction


def _inverse_scaled_depths(n_i: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``n_i^T m_j`` (must be > 0) for validated rays ``m``."""
    n = np.asarray(n_i, dtype=float)
    if n.shape != (3,) or not np.all(np.isfinite(n)):
        raise ValueError(f"n_i: expected a finite (3,) vector, got shape {n.shape}")
    if abs(float(n @ n) - 1.0) > 1e-6:
        raise ValueError(f"n_i: must be a unit normal, |n_i| = {np.linalg.norm(n):.6g}")
    w = m @ n
    if not np.all(w > 0.0):
        raise ValueError(
            f"n_i^T m_j <= 0 for points {np.flatnonzero(~(w > 0.0)).tolist()}: point behind "
            "the camera or inconsistent normal"
        )
    return w


def scaled_depths(n_i: np.ndarray, m_i: np.ndarray) -> np.ndarray:
    """(N,) scaled depths ``Z_j^i / d_i = 1 / (n_i^T m_j)`` in the initial view (math.md §3).

    ``n_i``: (3,) unit normal in ``F_i`` (into the object). ``m_i``: (N, 3) rays ``K^{-1} p~``
    (rescaled to third component 1, which must be positive) or (N, 2) normalised points.
    Raises ``ValueError`` if ``n_i`` is not unit or some ``n_i^T m_j <= 0``.
    """
    return 1.0 / _inverse_scaled_depths(n_i, _as_rays(m_i, "m_i"))


def scaled_points(n_i: np.ndarray, m_i: np.ndarray) -> np.ndarray:
    """(N, 3) scaled structure ``X_j^i / d_i = m_j / (n_i^T m_j)`` in ``F_i``.

    Arguments and errors as :func:`scaled_depths`.
    """
    m = _as_rays(m_i, "m_i")
    return m / _inverse_scaled_depths(n_i, m)[:, None]


def depth_ratios(H: np.ndarray, m_i: np.ndarray, n_i: np.ndarray) -> np.ndarray:
    """(N,) scaled depths in a current view c, ``Z_j^c / d_i = e3^T H m_j / (n_i^T m_j)``.

    ``H``: (3, 3) Euclidean homography initial -> current from :func:`euclidean_homography`
    (no decomposition needed). ``m_i``, ``n_i`` as in :func:`scaled_depths`.
    Raises ``ValueError`` if a point is behind either camera.
    """
    H = np.asarray(H, dtype=float)
    if H.shape != (3, 3) or not np.all(np.isfinite(H)):
        raise ValueError(f"H: expected a finite 3x3 matrix, got shape {H.shape}")
    m = _as_rays(m_i, "m_i")
    z = (m @ H[2]) / _inverse_scaled_depths(n_i, m)
    if not np.all(z > 0.0):
        raise ValueError(
            f"e3^T H m_j <= 0 for points {np.flatnonzero(~(z > 0.0)).tolist()}: point behind "
            "the current camera"
        )
    return z


# ------------------------------------------------------------------- per-frame fast path


def four_point_basis(m: np.ndarray) -> np.ndarray:
    """Projective basis ``B = [m1 m2 m3] diag(l)`` with ``B 1 = m4`` of 4 rays (4, 3).

    Then ``H = B_dst B_src^{-1}`` is the exact homography of 4 correspondences (math.md §1:
    the DLT interpolates 4 points). Raises ``ValueError`` when three rays are (nearly) coplanar
    through the centre, i.e. three image points collinear.
    """
    Q = m[:3].T
    det = np.linalg.det(Q)
    scale = float(np.prod(np.linalg.norm(m[:3], axis=1)))
    lam = np.linalg.solve(Q, m[3]) if abs(det) > 1e-12 * scale else None
    if lam is None or np.min(np.abs(lam)) < 1e-9:
        raise ValueError("image: three collinear or repeated points (target seen edge-on)")
    return Q * lam


def frame_depth_ratios(
    B_src_inv: np.ndarray, m_src: np.ndarray, c_src: np.ndarray, m_dst: np.ndarray
) -> np.ndarray:
    """``Z_j^dst / d_i`` for 4 points from the exact 4-point homography (the controller's
    per-frame measurement of law L2; same result as :func:`euclidean_homography` followed by
    :func:`depth_ratios`, at a fraction of the cost).

    Parameters
    ----------
    B_src_inv : (3, 3) inverse of :func:`four_point_basis` of the source (initial) rays.
    m_src : (4, 3) source rays; c_src : (4,) ``n_i^T m_src,j``.
    m_dst : (4, 3) rays of the current image.
    """
    H = four_point_basis(m_dst) @ B_src_inv
    H = H / np.linalg.svd(H, compute_uv=False)[1]
    Hm = m_src @ H.T
    sg = np.einsum("ij,ij->i", Hm, m_dst)
    if np.all(sg < 0.0):
        Hm = -Hm
    elif not np.all(sg > 0.0):
        raise ValueError("current image: inconsistent depth signs (a point behind the camera?)")
    zeta = Hm[:, 2] / c_src
    if not np.all(zeta > 0.0):
        raise ValueError("current image: a target point is behind the camera")
    return zeta
