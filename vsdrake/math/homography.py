"""Planar homography: estimation, Euclidean normalisation, decomposition, selection (numpy only).

Implements math.md §1–§3 (paper Section II). Conventions (:mod:`vsdrake.conventions`):
``X_f = R_fi X_i + t_fi``; the target plane is ``{X_i : n_i^T X_i = d_i}``, ``|n_i| = 1``,
``d_i > 0`` (``n_i`` points from the camera into the object). For points on the plane
``H = R_fi + (t_fi / d_i) n_i^T`` and ``Z_f m_f = Z_i H m_i`` with normalised rays
``m = K^{-1} p~ = [X/Z, Y/Z, 1]``.

Pipeline: :func:`euclidean_homography` (``sigma_2(H) = 1``, positive depths) ->
:func:`decompose_homography` (Ma et al. §5.3.3) -> :func:`filter_positive_depth` ->
:func:`decompose_with_auxiliary` (an auxiliary view picks the true solution) ->
:func:`scaled_depths` / :func:`scaled_points` / :func:`depth_ratios`.

A pure rotation (no baseline) leaves the plane normal unobservable: its single solution has
``n =`` :data:`NORMAL_UNKNOWN` (zeros, never a unit normal; see
:attr:`HomographySolution.has_normal`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from vsdrake.math.projection import normalize, validate_image_points, validate_intrinsics
from vsdrake.math.se3 import vee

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
]

#: Values of :attr:`HomographyDecomposition.case`.
CASES = ("general", "pure_rotation", "along_normal", "trivial")
#: Normal of a pure-rotation solution: unobservable, flagged by zeros (read-only).
NORMAL_UNKNOWN = np.zeros(3)
NORMAL_UNKNOWN.setflags(write=False)

_SQRT2 = float(np.sqrt(2.0))
_COLLINEAR_TOL = 1e-6  # on |det[q_a q_b q_c]| of Hartley-conditioned points (mean radius sqrt 2)
_SIGNS = np.array([[1.0], [-1.0], [1.0], [-1.0]])
_VIEWS = ("p_initial", "p_desired", "p_auxiliary")


@dataclass(frozen=True)
class HomographySolution:
    """One solution ``H = R + T n^T`` (arrays are stored as given, not copied).

    Attributes
    ----------
    R : (3, 3) ``R_fi``, rotates ``F_i`` coordinates into ``F_f`` (det +1).
    T : (3,) ``t_fi / d_i`` (the ``F_i`` origin in ``F_f``, over ``d_i``) [1].
    n : (3,) unit plane normal ``n_i`` in ``F_i`` pointing into the object, or
        :data:`NORMAL_UNKNOWN` for a pure rotation.
    """

    R: np.ndarray
    T: np.ndarray
    n: np.ndarray

    @property
    def R_if(self) -> np.ndarray:
        """(3, 3) ``R^T``: its columns are the ``F_f`` axes in ``F_i``."""
        return self.R.T

    @property
    def tau(self) -> np.ndarray:
        """(3,) ``-R^T T = t_if / d_i``: the final camera centre in ``F_i`` over ``d_i``."""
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
        ``n_i``), ``"pure_rotation"`` (``T = 0``, ``n_i`` from the auxiliary view) or
        ``"trivial"`` (``H = I``: the initial view is the desired one; ``R = I``, ``T = 0``).
    normal_angle_deg : angle [deg] between the chosen normal and the closest admissible
        auxiliary normal; NaN if not computed.
    runner_up_angle_deg : the same for the best competing (i, f) solution; NaN if none.
    aux_rotation_deg : rotation [deg] of the auxiliary solution that supplied ``n_i`` in the
        pure-rotation/trivial cases (~0 if the auxiliary view is, as assumed, a pure
        translation of the initial camera); NaN otherwise.
    n_admissible : number of (i, f) solutions passing :func:`filter_positive_depth`.
    candidates : those admissible (i, f) solutions.
    m_initial : (N, 3) normalised rays of the initial image.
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

    def scaled_points_final(self, m_i: np.ndarray | None = None) -> np.ndarray:
        """(N, 3) ``X_j^f / d_i = H m_j / (n_i^T m_j)`` in ``F_f`` (math.md §3)."""
        m = _as_rays(self.m_initial if m_i is None else m_i, "m_i")
        return (m @ self.H.T) * scaled_depths(self.solution.n, m)[:, None]

    def depth_ratios(self, H_ic: np.ndarray, m_i: np.ndarray | None = None) -> np.ndarray:
        """(N,) ``Z_j^c / d_i`` in a current view c (:func:`depth_ratios`)."""
        return depth_ratios(H_ic, self.m_initial if m_i is None else m_i, self.solution.n)


# ---------------------------------------------------------------------------- §1 estimation


@lru_cache(maxsize=64)
def _triples(n: int) -> np.ndarray:
    return np.array(list(itertools.combinations(range(n), 3)), dtype=np.intp).reshape(-1, 3)


def _condition(q: np.ndarray, name: str, tol: float) -> tuple[np.ndarray, float, np.ndarray]:
    """Hartley conditioning + collinearity test: centroid, scale, (N, 3) conditioned points."""
    n = q.shape[0]
    c = np.add.reduce(q, axis=0) / n
    d = q - c
    md = float(np.add.reduce(np.sqrt(np.add.reduce(d * d, axis=1)))) / n
    if not md > 1e-12 * (1.0 + abs(float(c[0])) + abs(float(c[1]))):
        raise ValueError(f"{name}: three collinear or repeated points (all points coincide)")
    s = _SQRT2 / md
    qh = np.empty((n, 3))
    qh[:, :2] = s * d
    qh[:, 2] = 1.0
    idx = _triples(n)
    det = np.abs(np.linalg.det(qh[idx]))
    k = int(np.argmin(det))
    if det[k] <= tol:
        raise ValueError(
            f"{name}: three collinear or repeated points (indices {idx[k].tolist()}, "
            f"conditioned |det| = {det[k]:.3g} <= {tol:g})"
        )
    return c, s, qh


def _dlt(src: tuple, dst: tuple) -> np.ndarray:
    """Normalised DLT from two :func:`_condition` outputs; arbitrary scale and sign."""
    (cs, ss, qs), (cd, sd, qd) = src, dst
    n = qs.shape[0]
    A = np.zeros((max(2 * n, 9), 9))  # a zero row for n = 4 keeps the null vector in Vt
    A[0 : 2 * n : 2, 3:6] = -qs
    A[0 : 2 * n : 2, 6:9] = qd[:, 1:2] * qs
    A[1 : 2 * n : 2, 0:3] = qs
    A[1 : 2 * n : 2, 6:9] = -qd[:, 0:1] * qs
    Hh = np.linalg.svd(A, full_matrices=False)[2][-1].reshape(3, 3)
    Ts = np.array([[ss, 0.0, -ss * cs[0]], [0.0, ss, -ss * cs[1]], [0.0, 0.0, 1.0]])
    Td_inv = np.array([[1.0 / sd, 0.0, cd[0]], [0.0, 1.0 / sd, cd[1]], [0.0, 0.0, 1.0]])
    return Td_inv @ Hh @ Ts


def _points(*named: tuple[str, np.ndarray]) -> list[np.ndarray]:
    """Validate image point arrays: (N, 2), N >= 4, finite, the same N for all."""
    pts = [validate_image_points(p, name) for name, p in named]
    if len({p.shape[0] for p in pts}) > 1:
        sizes = ", ".join(f"{name}: {p.shape[0]}" for (name, _), p in zip(named, pts, strict=True))
        raise ValueError(f"need the same number of points in every image, got {sizes}")
    return pts


def _rays(m2: np.ndarray) -> np.ndarray:
    m = np.ones((m2.shape[0], 3))
    m[:, :2] = m2
    return m


def check_no_three_collinear(q: np.ndarray, name: str = "points", tol: float = _COLLINEAR_TOL):
    """Raise ``ValueError`` if three points of ``q`` are collinear or two coincide.

    The points are Hartley-conditioned first (centroid 0, mean distance sqrt 2), so the test
    ``|det[q~_a q~_b q~_c]| <= tol`` is relative to the spread of the points.

    Parameters
    ----------
    q : (N, 2) points, N >= 3, any units.
    name : name used in the message.
    tol : tolerance on the conditioned determinant (twice the conditioned triangle area).
    """
    _condition(validate_image_points(q, name, min_points=3), name, tol)


def estimate_homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Normalised DLT (Hartley conditioning) of the homography ``G``: ``dst~ ∝ G src~``.

    Parameters
    ----------
    src, dst : (N, 2) corresponding points, N >= 4 (algebraic least squares on conditioned
        points for N > 4), no three collinear in either image.

    Returns
    -------
    (3, 3) ``G`` up to scale (unit Frobenius norm, arbitrary sign).
    """
    src, dst = _points(("src", src), ("dst", dst))
    G = _dlt(_condition(src, "src", _COLLINEAR_TOL), _condition(dst, "dst", _COLLINEAR_TOL))
    return G / np.linalg.norm(G)


def _normalise(Hr: np.ndarray, m_src: np.ndarray, m_dst: np.ndarray, what: str):
    """Scale to ``sigma_2 = 1``, sign for positive depths; returns ``H`` and its SVD."""
    U, s, Vt = np.linalg.svd(Hr)
    if not s[1] > 0.0:
        raise ValueError(f"{what}: degenerate homography (rank < 2)")
    H, s = Hr / s[1], s / s[1]
    sg = np.einsum("ij,ij->i", m_dst, m_src @ H.T)  # Z_dst/Z_src |m_dst|^2 for the true sign
    if sg.max() < 0.0:
        H, U = -H, -U
    elif not sg.min() > 0.0:
        raise ValueError(
            f"{what}: inconsistent data, m_dst^T H m_src changes sign across points "
            f"({int(np.sum(sg > 0.0))} of {sg.size} positive): points on both sides of a "
            "camera or mismatched correspondences"
        )
    return H, U, s, Vt


def euclidean_homography(K: np.ndarray, p_src: np.ndarray, p_dst: np.ndarray) -> np.ndarray:
    """Euclidean homography ``H ∝ K^{-1} G K``, normalised as in math.md §1.

    ``H`` is estimated from the rays ``m = K^{-1} p~``, scaled to ``sigma_2(H) = 1`` and signed
    so that ``m_dst,j^T H m_src,j > 0`` for all j. For views i -> f of the plane it then equals
    ``R_fi + t_fi n_i^T / d_i``.

    Parameters
    ----------
    K : (3, 3) intrinsics (upper triangular, ``K[2, 2] = 1``).
    p_src, p_dst : (N, 2) corresponding image points in K's coordinates, N >= 4.

    Returns
    -------
    (3, 3) ``H``.

    Raises
    ------
    ValueError
        Bad shapes, NaN/inf, invalid ``K``, three collinear or repeated points, or depth
        signs that disagree across points (inconsistent data).
    """
    K = validate_intrinsics(K)
    ms, md = (normalize(K, p) for p in _points(("p_src", p_src), ("p_dst", p_dst)))
    Hr = _dlt(_condition(ms, "p_src", _COLLINEAR_TOL), _condition(md, "p_dst", _COLLINEAR_TOL))
    return _normalise(Hr, _rays(ms), _rays(md), "euclidean_homography")[0]


# -------------------------------------------------------------------------- §2 decomposition


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _decompose(H: np.ndarray, U: np.ndarray, s: np.ndarray, Vt: np.ndarray, tol: float):
    """Ma et al. §5.3.3 from the SVD of a normalised ``H``: ``case, Rs, Ts, Ns`` stacked."""
    s1, _, s3 = s.tolist()
    if s1 - s3 < tol:  # pure rotation: R = closest rotation to H
        R = U @ Vt
        if np.linalg.det(R) < 0.0:
            R = (U * [1.0, 1.0, -1.0]) @ Vt
        return "pure_rotation", R[None], np.zeros((1, 3)), np.zeros((1, 3))
    # Ma et al. make det V = +1; flipping V's sign leaves R, N and T unchanged, so we skip it.
    v1, v2, v3 = Vt  # the columns of V
    a, b = np.sqrt(max(1.0 - s3 * s3, 0.0)), np.sqrt(max(s1 * s1 - 1.0, 0.0))
    along = s1 - 1.0 < tol or 1.0 - s3 < tol  # two singular values equal: u1 = u2
    u = np.stack([a * v1 + b * v3] if along else [a * v1 + b * v3, a * v1 - b * v3])
    u /= np.sqrt(s1 * s1 - s3 * s3)
    Hv2, Hu, N = H @ v2, u @ H.T, _cross(v2, u)
    # R = W U^T with U = [v2, u, v2 x u], W = [H v2, H u, H v2 x H u], as a sum of outer products
    Rr = np.outer(Hv2, v2) + Hu[:, :, None] * u[:, None, :]
    Rr += _cross(Hv2, Hu)[:, :, None] * N[:, None, :]
    Ur, _, Vr = np.linalg.svd(Rr)
    R = Ur @ Vr  # det Rr = |Hv2 x Hu|^2 > 0, so this polar factor is proper (det +1)
    T = np.einsum("kij,kj->ki", H - R, N)
    k = [0, 0] if along else [0, 0, 1, 1]
    sg = _SIGNS[: len(k)]
    return ("along_normal" if along else "general"), R[k], T[k] * sg, N[k] * sg


def _solutions(Rs, Ts, Ns) -> list[HomographySolution]:
    return [HomographySolution(Rs[k], Ts[k], Ns[k]) for k in range(Rs.shape[0])]


def decompose_homography(H: np.ndarray, tol: float = 1e-6) -> list[HomographySolution]:
    """All solutions ``H = R + T N^T`` of a Euclidean homography (Ma et al. §5.3.3).

    Parameters
    ----------
    H : (3, 3) with the positive-depth sign of :func:`euclidean_homography`; the scale is
        normalised here (``sigma_2 = 1``).
    tol : threshold on ``sigma_1 - sigma_3`` for a pure rotation and on ``sigma_1 - 1``,
        ``1 - sigma_3`` for two equal singular values (use ~1e-3 with noisy data).

    Returns
    -------
    list of :class:`HomographySolution`, each with ``det R = +1`` (orthonormalised by SVD):
    4 in general, ``(R1, T1, N1), (R1, -T1, -N1), (R2, T2, N2), (R2, -T2, -N2)``; 2,
    ``(R1, +-T1, +-N1)``, for a translation along the normal; 1 for a pure rotation, with
    ``R`` the closest rotation to ``H``, ``T = 0`` and ``n =`` :data:`NORMAL_UNKNOWN`.
    """
    H = np.asarray(H, dtype=float)
    if H.shape != (3, 3) or not np.all(np.isfinite(H)):
        raise ValueError(f"H: expected a finite 3x3 matrix, got shape {H.shape}")
    U, s, Vt = np.linalg.svd(H)
    if not s[1] > 0.0:
        raise ValueError("H: degenerate homography (rank < 2)")
    return _solutions(*_decompose(H / s[1], U, s / s[1], Vt, tol)[1:])


def _admissible(Rs, Ts, Ns, m_src: np.ndarray, m_dst: np.ndarray) -> np.ndarray:
    """(k,) mask of the positive-depth tests of math.md §2."""
    nf = np.einsum("kij,kj->ki", Rs, Ns)  # R N = n_f; and N^T R^T T = n_f^T T
    ok = (m_src @ Ns.T).min(axis=0) > 0.0
    ok &= (m_dst @ nf.T).min(axis=0) > 0.0
    return ok & (np.einsum("ki,ki->k", nf, Ts) > -1.0)


def _as_rays(m: np.ndarray, name: str) -> np.ndarray:
    """(N, 3) rays with unit third component, from (N, 3) rays or (N, 2) coordinates."""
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
    """Keep the physically admissible solutions (math.md §2, "4 -> 2").

    Kept if ``N^T m_src,j > 0`` and ``(R N)^T m_dst,j > 0`` for all j (positive depths in both
    views) and ``1 + N^T R^T T > 0`` (both cameras on the same side of the plane). Ma's
    ``N^T e3 > 0`` shortcut is not used (it fails in the paper's Section IV views).
    Pure-rotation solutions (no normal) cannot be tested and are passed through.

    Parameters
    ----------
    solutions : from :func:`decompose_homography`.
    m_src, m_dst : (N, 3) normalised rays ``K^{-1} p~`` (or (N, 2)) of the two views.

    Returns
    -------
    list of the kept solutions, in order.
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
    """(k,) angle [deg] from each unit row of A to the closest row of B (``2 asin(|a-b|/2)``)."""
    dist = np.sqrt(((A[:, None, :] - B[None, :, :]) ** 2).sum(axis=-1)).min(axis=1)
    return np.rad2deg(2.0 * np.arcsin(np.minimum(dist / 2.0, 1.0)))


def _rotation_deg(Rs: np.ndarray) -> np.ndarray:
    """(k,) rotation angles [deg] of stacked rotations."""
    c = (np.trace(Rs, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.rad2deg(np.arctan2(np.linalg.norm(vee(Rs), axis=-1), c))


def _pick(score: np.ndarray, amax: float) -> tuple[int, float, int, float, bool]:
    """Best index and score, runner-up index and score (inf), and whether the gap is clear."""
    sc = score.tolist()
    k = min(range(len(sc)), key=sc.__getitem__)
    k2 = min((j for j in range(len(sc)) if j != k), key=sc.__getitem__, default=-1)
    runner = sc[k2] if k2 >= 0 else float("inf")
    return k, sc[k], k2, runner, runner >= max(amax, 2.0 * sc[k])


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

    ``H_if`` and ``H_ia`` are estimated and normalised (:func:`euclidean_homography`),
    decomposed and filtered (:func:`filter_positive_depth`, all points, both views). Both are
    written in ``F_i``, so the true ``n_i`` is in both admissible sets: ``(k*, l*) = argmin
    ||N_k - N'_l||``. Accepted if that angle is below ``max_normal_angle_deg`` and the best
    competing (i, f) solution's angle is at least ``max(max_normal_angle_deg, 2 * best)``, or
    if the competing normal is itself within ``max_normal_angle_deg`` of the chosen one (the
    solutions nearly coincide near a translation along the normal; a warning is added). A
    unique admissible (i, f) solution is taken as is (the auxiliary angle is only reported).

    Pure rotation (``sigma_1 - sigma_3 < tol_pure_rotation``; ``"trivial"`` if also ``H = I``
    within it): ``R_fi`` = closest rotation to ``H`` (``I`` if trivial), ``T = 0``, and ``n_i``
    from the admissible (i, a) solution whose rotation is closest to identity. This **assumes
    that the auxiliary view is a pure translation of the initial camera**: that rotation must
    be below ``max_normal_angle_deg`` and the runner-up's at least ``max(max, 2 * best)``.

    Parameters
    ----------
    K : (3, 3) intrinsics.
    p_initial, p_desired, p_auxiliary : (N, 2) image points (N >= 4, same order, no three
        collinear) of the views i, f and a, in K's coordinates.
    tol_pure_rotation : threshold on ``sigma_1 - sigma_3`` (~1e-3 with noisy images).
    max_normal_angle_deg : acceptance threshold [deg], see above.

    Returns
    -------
    :class:`HomographyDecomposition`.

    Raises
    ------
    ValueError
        Invalid input (shapes, NaN/inf, ``K``, collinear or repeated points, inconsistent
        depth signs), no admissible solution, or an auxiliary view that does not
        disambiguate (e.g. its centre equals the final one, or it has no baseline).
    """
    K = validate_intrinsics(K)
    pts = _points(("p_initial", p_initial), ("p_desired", p_desired), ("p_auxiliary", p_auxiliary))
    m2 = [normalize(K, p) for p in pts]
    ci, cf, ca = (_condition(m, nm, _COLLINEAR_TOL) for m, nm in zip(m2, _VIEWS, strict=True))
    mi, mf, ma = (_rays(m) for m in m2)
    H, U, s, Vt = _normalise(_dlt(ci, cf), mi, mf, "initial -> desired")
    Ha, Ua, sa, Vta = _normalise(_dlt(ci, ca), mi, ma, "initial -> auxiliary")
    tol, amax, nan = tol_pure_rotation, max_normal_angle_deg, float("nan")
    case, Rs, Ts, Ns = _decompose(H, U, s, Vt, tol)
    case_a, Ras, Tas, Nas = _decompose(Ha, Ua, sa, Vta, tol)
    no_baseline = case_a == "pure_rotation"
    why = (
        "the auxiliary view has no baseline w.r.t. the initial one (pure rotation, sigma_1 - "
        f"sigma_3 = {sa[0] - sa[2]:.3g} < {tol:g}) and gives no plane normal; translate the "
        "camera sideways (5-10% of the distance) to take it"
    )
    if not no_baseline:
        keep = _admissible(Ras, Tas, Nas, mi, ma)
        Ras, Nas = Ras[keep], Nas[keep]
        if Ras.shape[0] == 0:
            raise ValueError("initial -> auxiliary: no decomposition passes the depth tests")
    warns: list[str] = []
    angle = runner = aux_rot = nan

    if case == "pure_rotation":
        if no_baseline:
            raise ValueError("initial -> desired is a pure rotation, and " + why)
        R = Rs[0]
        if float(np.abs(H - np.eye(3)).max()) < tol:
            case, R = "trivial", np.eye(3)
        l, aux_rot, _, rot2, clear = _pick(_rotation_deg(Ras), amax)
        if aux_rot >= amax or not clear:
            raise ValueError(
                f"initial -> desired is a {case} case, so n_i must come from the auxiliary "
                "view, assumed to be a pure translation of the initial camera; but its "
                f"admissible solutions rotate by {aux_rot:.3g} (best) and {rot2:.3g} deg "
                f"(threshold {amax:g} deg): rotated or too small auxiliary motion"
            )
        warns.append(
            "n_i taken from the auxiliary view, assumed to be a pure translation of the "
            f"initial camera (its estimated rotation: {aux_rot:.3g} deg)"
        )
        chosen = HomographySolution(R, np.zeros(3), Nas[l])
        candidates = (HomographySolution(R, np.zeros(3), NORMAL_UNKNOWN),)
    else:
        keep = _admissible(Rs, Ts, Ns, mi, mf)
        Rs, Ts, Ns = Rs[keep], Ts[keep], Ns[keep]
        candidates = tuple(_solutions(Rs, Ts, Ns))
        k = 0
        if not candidates:
            raise ValueError("initial -> desired: no decomposition passes the depth tests")
        if no_baseline:
            if len(candidates) > 1:
                raise ValueError(f"{len(candidates)} admissible solutions, and " + why)
            warns.append(why)
        else:
            k, angle, k2, r, clear = _pick(_angles_deg(Ns, Nas), amax)
            if len(candidates) == 1:
                if angle >= amax:
                    warns.append(
                        f"the auxiliary view disagrees with the unique solution by {angle:.3g} deg"
                    )
            else:
                runner = r
                if angle >= amax:
                    raise ValueError(
                        f"the auxiliary view confirms no solution: best normal match "
                        f"{angle:.3g} deg >= {amax:g} deg (noise or inconsistent views)"
                    )
                if not clear:
                    spread = float(_angles_deg(Ns[k : k + 1], Ns[k2 : k2 + 1])[0])
                    if spread >= amax:
                        raise ValueError(
                            "the auxiliary view does not disambiguate the decomposition: normal "
                            f"matches {angle:.3g} deg (best) and {runner:.3g} deg (runner-up); "
                            "e.g. its camera centre equals (or is close to) the final one"
                        )
                    warns.append(
                        f"the admissible solutions nearly coincide (normals "
                        f"{spread:.3g} deg apart, near translation along the normal)"
                    )
        chosen = candidates[k]

    return HomographyDecomposition(
        chosen, H, Ha, case, angle, runner, aux_rot, len(candidates), candidates, mi, tuple(warns)
    )


# ---------------------------------------------------------------- §3 scaled reconstruction


def _inverse_scaled_depths(n_i: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``n_i^T m_j`` (> 0 required) for validated rays ``m``."""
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
    """Scaled depths ``Z_j^i / d_i = 1 / (n_i^T m_j)`` in the initial view (math.md §3).

    Parameters
    ----------
    n_i : (3,) unit plane normal in ``F_i`` (into the object).
    m_i : (N, 3) normalised rays ``K^{-1} p~`` (rescaled to a unit third component, which
        must be positive) or (N, 2) normalised coordinates.

    Returns
    -------
    (N,) ``Z_j / d_i`` [1]. ``ValueError`` if some ``n_i^T m_j <= 0`` or ``n_i`` is not unit.
    """
    return 1.0 / _inverse_scaled_depths(n_i, _as_rays(m_i, "m_i"))


def scaled_points(n_i: np.ndarray, m_i: np.ndarray) -> np.ndarray:
    """(N, 3) scaled structure ``X_j^i / d_i = m_j / (n_i^T m_j)`` in ``F_i``.

    Arguments and errors as :func:`scaled_depths`.
    """
    m = _as_rays(m_i, "m_i")
    return m / _inverse_scaled_depths(n_i, m)[:, None]


def depth_ratios(H: np.ndarray, m_i: np.ndarray, n_i: np.ndarray) -> np.ndarray:
    """Scaled depths in a current view c: ``Z_j^c / d_i = e3^T H m_j / (n_i^T m_j)``.

    Parameters
    ----------
    H : (3, 3) Euclidean homography initial -> current from :func:`euclidean_homography`.
    m_i : (N, 3) or (N, 2) normalised rays of the initial view.
    n_i : (3,) unit plane normal in ``F_i``.

    Returns
    -------
    (N,) ``Z_j^c / d_i`` [1]. ``ValueError`` if a point is behind either camera.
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
