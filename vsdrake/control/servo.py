"""The adaptive IBVS controller as pure functions: its settings (:class:`ControllerConfig`), what
it knows (:class:`ServoModel`), its state (:class:`ServoState`) and one frame's update.

One call of :func:`servo_step` is what the controller does at each camera frame (period ``T``):

1. validate the measured features ``x`` (NaN/inf are rejected with a message);
2. depth estimates ``Z^`` by the configured depth law (:attr:`ControllerConfig.depth_law`,
   :mod:`~vsdrake.control.depth`: ``plane`` = law L2, ``point`` = law L1, ``true`` = oracle
   depths, ``constant`` = desired-view depths from the scaled reconstruction), corrected with
   the frame;
3. ``J^ = J(x, Z^)``, ``V = J^+ (beta x_d_dot + k (x_d - x))`` within the velocity bounds, where
   ``beta`` slows the reference when the bounds would be exceeded;
4. the law's prediction for the next frame under the new twist.

Under image noise (``config.noise_std > 0``, the noise the controller believes, in K's image
units) the plane law filters its depth ratios and weights its adaptation by the excitation
(:mod:`~vsdrake.control.depth`), and once the reference is at rest and the image error has been
within ``settle_sigma`` noise standard deviations for ``settle_hold_s``, the feedback gain
falls as ``k / (1 + n k T)`` after ``n`` more such frames (down to ``min_gain``): the camera
then moves by the running mean of the measured error instead of following each frame's noise
(back to ``k`` if the error grows beyond twice that level). Tracking a plan (the reference
twist ``V_desired_scaled`` given), the feedback ``k e`` is inverted
with :func:`~vsdrake.control.law.noise_aware_pinv` (the most likely pose correction given
the noisy error and the prior ``tracking_prior_m`` / ``tracking_prior_rad``), so the
directions that the image barely resolves (a small, far target's tilt/sideways pair) are not
driven by the noise into the target's mirror pose. With exact images (``noise_std == 0``)
nothing of this is active.

Batches: a :class:`ServoModel` and a :class:`ServoState` hold M >= 1 tasks (a leading task
axis on every array; :meth:`ServoModel.stack`), and :func:`servo_step` updates all of them at
once with one set of array operations; a single task is a batch of one. Tasks of one batch
share the :class:`ControllerConfig` and the number of points N; nothing is reduced across the
task axis, so a task's commands never depend on its batch-mates.

Used unchanged by the Drake controller system and by the plain numpy baseline loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from functools import cached_property

import numpy as np

from vsdrake.control import barrier as bar
from vsdrake.control import depth as dep
from vsdrake.control.interaction import interaction_matrix_normalized
from vsdrake.control.latency import LatencyInput, commanded_window, predict_features
from vsdrake.control.law import bound_twists, pinv_solve
from vsdrake.geometry.projection import normalize
from vsdrake.planning.bounds import DEFAULT_VELOCITY_BOUNDS, VelocityBounds
from vsdrake.vision.homography import (
    depth_ratios,
    euclidean_homography,
    four_point_basis_batch,
    frame_depth_ratios_batch,
)

__all__ = [
    "DEPTH_MODES",
    "THETA_ESTIMATORS",
    "ControllerConfig",
    "ServoModel",
    "ServoState",
    "initial_state",
    "servo_step",
    "averaging_gain",
    "sigma_normalised",
]


DEPTH_MODES = tuple(dep.DEPTH_LAWS)
#: How the ``plane`` law estimates ``1/d_i`` with exact images (:class:`ControllerConfig`).
THETA_ESTIMATORS = ("least_squares", "gradient")


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the adaptive IBVS controller.

    Attributes
    ----------
    period_s : camera/control period ``T`` [s] (25 Hz by default).
    gain : feedback gain ``k`` [1/s].
    feedforward : use the planned image rates ``x_d_dot``.
    max_linear_speed_mps, max_angular_speed_radps : the robot's velocity bounds (defaults
        :data:`~vsdrake.planning.bounds.DEFAULT_VELOCITY_BOUNDS`); time the plan for them with
        :meth:`plan_limits`.
    depth_mode : one of :data:`DEPTH_MODES`; ``true`` is an oracle for comparison only.
    distance_guess_m : prior ``d^_i`` of the distance from the initial camera to the plane.
    observer : gains of the depth observers.
    rcond, damping : pseudo-inverse settings (see :func:`~vsdrake.control.law.damped_pinv`).
    beta_ramp_s : a slowed reference regains full speed over at least this time [s].
    slow_reference : slow the reference when the bounds would be exceeded (default); if
        False the twist is only scaled into the bounds (comparison mode).
    noise_std : image noise std the controller assumes (K's image units; 0: exact images).
    settle_sigma : the error counts as at the noise level within this many noise std.
    min_gain : lower bound of the averaging gain at rest under noise [1/s].
    settle_hold_s : the full gain is kept this long after the error first reaches the noise
        level (the remaining transient dies out before the averaging starts) [s].
    tracking_prior_m, tracking_prior_rad : under noise, tracking a plan, the prior size of the pose
        correction that the feedback makes (the camera is believed within about this of its
        reference): the feedback is the most likely correction given the noisy image error
        (:func:`~vsdrake.control.law.noise_aware_pinv`), so it no longer drives the
        directions that the image barely resolves [m, rad].
    delay_compensation : predict late images to the present from the twists commanded since
        capture (:mod:`~vsdrake.control.latency`) whenever the image's age is known: a camera
        delay in the simulated loop (``--camera-delay-frames``), or the age measured from the
        images' capture times (``vsdrake serve``). Without a delay it changes nothing.
    theta_estimator : how the ``plane`` law estimates ``theta = 1/d_i`` with exact images:
        ``"least_squares"`` (default: recursive least squares on the frame-to-frame image
        motion, :func:`~vsdrake.control.depth.plane_rls_update`, exact after the first frames
        of motion) or ``"gradient"`` (the normalised-gradient observer
        :func:`~vsdrake.control.depth.plane_correct`, slow while the camera starts moving; for
        comparison, docs/method.md §10). Under noise it is always least squares.
    exact_fit_std : with exact images, the per-frame image error the least-squares estimate
        assumes (integration and actuation error; normalised image units, i.e. rad): it only
        weighs the prior ``1/d^_i`` against the first frames of motion.
    visibility_barrier : keep the measured points inside the image bounds of the
        :class:`ServoModel` (if it has any) with the barrier of :mod:`~vsdrake.control.barrier`:
        the reference slows, and only if the feedback alone would carry a point out is the
        twist changed.
    barrier_rate : ``alpha`` [1/s], the fastest exponential approach of a point to a border.
    barrier_level : the points are kept this far inside the border, as a fraction of the
        image half-size (smaller axis), plus three noise std (``noise_std``), and at most half
        the reference's own distance to the border.
    """

    period_s: float = 0.04
    gain: float = 2.0
    feedforward: bool = True
    max_linear_speed_mps: float = DEFAULT_VELOCITY_BOUNDS.linear_mps
    max_angular_speed_radps: float = DEFAULT_VELOCITY_BOUNDS.angular_radps
    depth_mode: str = "plane"
    distance_guess_m: float = 1.0
    observer: dep.ObserverGains = field(default_factory=dep.ObserverGains)
    rcond: float = 1e-9
    damping: float = 0.0
    beta_ramp_s: float = 0.5
    slow_reference: bool = True
    noise_std: float = 0.0
    settle_sigma: float = 4.0
    min_gain: float = 0.05
    settle_hold_s: float = 1.0
    tracking_prior_m: float = 0.05
    tracking_prior_rad: float = 0.05
    delay_compensation: bool = True
    theta_estimator: str = "least_squares"
    exact_fit_std: float = 1e-5
    visibility_barrier: bool = True
    barrier_rate: float = 5.0
    barrier_level: float = 0.002

    def __post_init__(self):
        for key in (
            "period_s",
            "gain",
            "max_linear_speed_mps",
            "max_angular_speed_radps",
            "distance_guess_m",
            "beta_ramp_s",
            "tracking_prior_m",
            "tracking_prior_rad",
            "exact_fit_std",
            "barrier_rate",
        ):
            value = getattr(self, key)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"ControllerConfig.{key} must be a positive number, got {value}")
        if self.theta_estimator not in THETA_ESTIMATORS:
            raise ValueError(
                f"theta_estimator must be one of {THETA_ESTIMATORS}, got {self.theta_estimator!r}"
            )
        if self.depth_mode not in DEPTH_MODES:
            raise ValueError(f"depth_mode must be one of {DEPTH_MODES}, got {self.depth_mode!r}")
        if not (np.isfinite(self.noise_std) and self.noise_std >= 0.0):
            raise ValueError(f"ControllerConfig.noise_std must be >= 0, got {self.noise_std}")
        if not (self.settle_sigma > 0.0 and self.min_gain > 0.0):
            raise ValueError("ControllerConfig.settle_sigma and min_gain must be > 0")
        if not (np.isfinite(self.barrier_level) and self.barrier_level >= 0.0):
            raise ValueError(
                f"ControllerConfig.barrier_level must be >= 0, got {self.barrier_level}"
            )
        if self.damping < 0.0 or self.rcond < 0.0:
            raise ValueError("ControllerConfig.damping and rcond must be >= 0")

    @cached_property
    def depth_law(self) -> dep.DepthLaw:
        """The configured depth law (:func:`~vsdrake.control.depth.make_depth_law`: the
        ``depth_mode``, the observer gains, the period, the distance guess, and for ``plane``
        the noise and the ``theta_estimator``), built once."""
        return dep.make_depth_law(
            self.depth_mode,
            gains=self.observer,
            period_s=self.period_s,
            distance_guess_m=self.distance_guess_m,
            noise_std=self.noise_std,
            theta_estimator=self.theta_estimator,
            exact_fit_std=self.exact_fit_std,
        )

    @property
    def velocity_bounds(self) -> VelocityBounds:
        return VelocityBounds(self.max_linear_speed_mps, self.max_angular_speed_radps)

    def plan_limits(self, duration_s: float | None = None):
        """The :class:`~vsdrake.planning.plan.PlanLimits` that time a plan for this
        controller: its velocity bounds and distance guess (``duration_s`` fixes the
        duration)."""
        from vsdrake.planning.plan import PlanLimits

        return PlanLimits(
            max_linear_speed_mps=self.max_linear_speed_mps,
            max_angular_speed_radps=self.max_angular_speed_radps,
            distance_guess_m=self.distance_guess_m,
            duration_s=duration_s,
        )


def _rows(a, shape) -> np.ndarray:
    """``a`` as float with a leading task axis (a single task's value gets one)."""
    a = np.asarray(a, dtype=float)
    return a.reshape((-1,) + shape) if a.ndim == len(shape) + 1 else a.reshape((1,) + shape)


@dataclass(frozen=True)
class ServoModel:
    """What the controller knows, for M >= 1 tasks: images and the scaled reconstruction,
    never ground truth.

    Attributes
    ----------
    K : (M, 3, 3) array
        Intrinsics the controller believes.
    p_initial : (M, N, 2) array
        Initial images (image units).
    m_initial : (M, N, 3) array
        Their normalised rays.
    n_i : (M, 3) array
        Plane normals in the initial camera frames (homography decomposition).
    zeta_desired : (M, N) array
        Desired-view depth ratios ``Z_j^f / d_i`` (for the ``constant`` law).
    image_bounds : (M, 2, 2) array or None
        ``[[u_min, u_max], [v_min, v_max]]`` within which the features are measured, for the
        visibility barrier (default None: unbounded, no barrier).

    One task's arrays without the task axis are accepted (a batch of one).
    """

    K: np.ndarray
    p_initial: np.ndarray
    m_initial: np.ndarray
    n_i: np.ndarray
    zeta_desired: np.ndarray
    image_bounds: np.ndarray | None = None

    def __post_init__(self):
        n = np.asarray(self.p_initial).shape[-2]
        if self.image_bounds is None:
            unbounded = np.array([[-np.inf, np.inf]] * 2)
            M = len(_rows(self.p_initial, (n, 2)))
            object.__setattr__(self, "image_bounds", np.broadcast_to(unbounded, (M, 2, 2)))
        for name, shape in (
            ("K", (3, 3)),
            ("p_initial", (n, 2)),
            ("m_initial", (n, 3)),
            ("n_i", (3,)),
            ("zeta_desired", (n,)),
            ("image_bounds", (2, 2)),
        ):
            object.__setattr__(self, name, _rows(getattr(self, name), shape))
        c = np.einsum("mnk,mk->mn", self.m_initial, self.n_i)
        if not np.all(c > 0.0):
            raise ValueError("ServoModel: a target point is behind the initial camera for n_i")
        K = self.K
        object.__setattr__(self, "_c_initial", c)
        # per-task intrinsics as (M, 1) columns, broadcast over the points
        ij = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2))
        object.__setattr__(self, "_k", tuple(K[:, i, j, None].copy() for i, j in ij))
        object.__setattr__(self, "_k3", tuple(K[:, i, j, None, None].copy() for i, j in ij))
        basis_inv = None
        if self.num_points == 4:
            basis, ok = four_point_basis_batch(self.m_initial)
            if not ok.all():
                raise ValueError("image: three collinear or repeated points (target seen edge-on)")
            basis_inv = np.linalg.inv(basis)
        object.__setattr__(self, "_basis_inv", basis_inv)

    @property
    def num_points(self) -> int:
        return self.p_initial.shape[1]

    @property
    def num_tasks(self) -> int:
        return self.p_initial.shape[0]

    def normalize(self, p: np.ndarray) -> np.ndarray:
        """Image points (M, N, 2) to normalised coordinates (M, N, 2), each task with its K
        (:func:`~vsdrake.geometry.projection.normalize`)."""
        return normalize(self.K, p)

    def interaction(self, x_n: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """Interaction matrices (M, 2N, 6) in each task's image coordinates, from normalised
        points ``x_n`` (M, N, 2) and depths ``Z`` (M, N)
        (:func:`~vsdrake.control.interaction.interaction_matrix`)."""
        L = interaction_matrix_normalized(x_n, Z).reshape(self.num_tasks, -1, 2, 6)
        fx, s, _, fy, _ = self._k3
        L[:, :, 0] *= fx
        L[:, :, 0] += s * L[:, :, 1]
        L[:, :, 1] *= fy
        return L.reshape(self.num_tasks, -1, 6)

    def focal_scale(self) -> np.ndarray:
        """(M, 1, 2) ``[f_x, f_y]``: image error to normalised error."""
        return np.stack([self._k[0], self._k[3]], axis=-1)

    def depth_ratios(self, p: np.ndarray, x_n: np.ndarray | None = None):
        """``Z_j / d_i`` (M, N) of the points in current images ``p`` (M, N, 2), from the
        homography initial -> current (docs/method.md §5), and ``why`` (M,): 0 where valid,
        else a key of :data:`~vsdrake.vision.homography.FRAME_RATIO_FAULTS` (degenerate view).
        ``x_n``: the images normalised already (:meth:`normalize`), if at hand."""
        x_n = self.normalize(p) if x_n is None else x_n
        m = np.ones(x_n.shape[:-1] + (3,))
        m[..., :2] = x_n
        if self._basis_inv is not None:
            return frame_depth_ratios_batch(self._basis_inv, self.m_initial, self._c_initial, m)
        zeta, why = np.ones(x_n.shape[:-1]), np.zeros(len(p), dtype=int)
        for i in range(len(p)):  # N != 4: the DLT, task by task
            try:
                H = euclidean_homography(self.K[i], self.p_initial[i], p[i])
                zeta[i] = depth_ratios(H, self.m_initial[i], self.n_i[i])
            except ValueError:
                why[i] = 3
        return zeta, why

    def take(self, idx: np.ndarray) -> ServoModel:
        """The tasks ``idx`` (indices or a boolean mask) as a model of their own (the derived
        per-task constants are sliced, not recomputed)."""
        out = object.__new__(ServoModel)
        for f in fields(self):
            object.__setattr__(out, f.name, getattr(self, f.name)[idx])
        object.__setattr__(out, "_c_initial", self._c_initial[idx])
        object.__setattr__(out, "_k", tuple(k[idx] for k in self._k))
        object.__setattr__(out, "_k3", tuple(k[idx] for k in self._k3))
        object.__setattr__(
            out, "_basis_inv", None if self._basis_inv is None else self._basis_inv[idx]
        )
        return out

    @classmethod
    def stack(cls, models) -> ServoModel:
        """One model of the tasks of several models (same number of points)."""
        models = list(models)
        return cls(*(np.concatenate([getattr(m, f.name) for m in models]) for f in fields(cls)))

    @classmethod
    def from_views(cls, K, p_initial, n_i, H_if, image_bounds=None) -> ServoModel:
        """One task, from the initial image, the plane normal, the homography initial ->
        desired and (for the visibility barrier) the image bounds (2, 2)."""
        p_initial = np.asarray(p_initial, dtype=float)
        m = np.column_stack([normalize(K, p_initial), np.ones(len(p_initial))])
        return cls(
            np.asarray(K, float),
            p_initial,
            m,
            np.asarray(n_i, float),
            depth_ratios(H_if, m, n_i),
            None if image_bounds is None else np.asarray(image_bounds, float),
        )


@dataclass(frozen=True)
class ServoState:
    """Discrete state of the controller between two frames, for M tasks.

    Attributes
    ----------
    V_WC_C : (M, 6) array
        Twist commands ``[omega; v]`` [rad/s, m/s] held over the next frame.
    time_scale : (M,) array
        ``beta`` in ``[0, 1]``, the rate at which the reference advances.
    depth_estimate : (M, N) array
        Depths used at the last update [m].
    rest_frames : (M,) array
        Frames since the error settled at the noise level (gain averaging).
    law : LawState
        The depth law's state (:attr:`ControllerConfig.depth_law`; e.g.
        :class:`~vsdrake.control.depth.PlaneState`), predicted for the next frame.
    """

    V_WC_C: np.ndarray
    time_scale: np.ndarray
    depth_estimate: np.ndarray
    rest_frames: np.ndarray
    law: dep.LawState

    def take(self, idx) -> ServoState:
        """The tasks ``idx`` (indices or a boolean mask)."""
        return ServoState(
            self.V_WC_C[idx],
            self.time_scale[idx],
            self.depth_estimate[idx],
            self.rest_frames[idx],
            self.law.take(idx),
        )

    def put(self, idx, part: ServoState) -> ServoState:
        """A copy with the tasks ``idx`` replaced by those of ``part``."""
        out = {}
        for name in ("V_WC_C", "time_scale", "depth_estimate", "rest_frames"):
            a = getattr(self, name).copy()
            a[idx] = getattr(part, name)
            out[name] = a
        return ServoState(**out, law=self.law.put(idx, part.law))


def initial_state(model: ServoModel, config: ControllerConfig) -> ServoState:
    """State before the first frame: at rest, depths from the scaled reconstruction and ``d^_i``,
    the depth law's initial state."""
    c = model._c_initial  # Z_j / d_i = 1 / c_j
    M = model.num_tasks
    return ServoState(
        V_WC_C=np.zeros((M, 6)),
        time_scale=np.ones(M),
        depth_estimate=config.distance_guess_m / c,
        rest_frames=np.zeros(M),
        law=config.depth_law.initial_state(model),
    )


def sigma_normalised(model: ServoModel, config: ControllerConfig) -> np.ndarray:
    """The assumed image noise in normalised units (``noise_std`` over the focal length),
    (M,)."""
    return config.noise_std / np.sqrt(model.K[:, 0, 0] * model.K[:, 1, 1])


def averaging_gain(config: ControllerConfig, rest_frames):
    """Feedback gain after ``rest_frames`` (float or (M,)) frames at the noise level: ``k``
    for the first ``settle_hold_s``, then ``k / (1 + n k T)`` after ``n`` more frames, at
    least ``min_gain``."""
    k = config.gain
    n = np.asarray(rest_frames, dtype=float) - round(config.settle_hold_s / config.period_s)
    g = np.where(
        n <= 0.0,
        k,
        np.maximum(min(config.min_gain, k), k / (1.0 + np.maximum(n, 0.0) * k * config.period_s)),
    )
    return float(g) if g.ndim == 0 else g


def _rest_frames(config, sigma, state, error, xd_dot, model) -> np.ndarray:
    """(M,) update of the count of frames at rest at the noise level (0 without noise)."""
    if config.noise_std <= 0.0:
        return np.zeros(len(error))
    error_n = error.reshape(len(error), -1, 2) / model.focal_scale()
    level = config.settle_sigma * sigma
    e = np.max(np.abs(error_n), axis=(1, 2))
    counting = (sigma > 0.0) & (state.time_scale >= 1.0) & np.all(xd_dot == 0.0, axis=1)
    rest = np.where(
        e < level, state.rest_frames + 1.0, np.where(e > 2.0 * level, 0.0, state.rest_frames)
    )
    return np.where(counting, rest, 0.0)


def _present(model, x, x_n, Z, latency: LatencyInput, T: float):
    """``(x, x_n, Z)`` predicted from the images' capture to now over the commands since
    (tasks whose age is 0 unchanged)."""
    delayed = latency.image_age > 0.0
    durations = commanded_window(
        np.where(delayed, latency.image_age, 0.0), T, latency.history.shape[1]
    )
    x_now, Z_now = predict_features(model.K, x, Z, latency.history, durations)
    if not np.isfinite(x_now).all():
        raise ValueError(
            "controller: a point is predicted at or behind the camera over the "
            f"images' delay of {np.max(latency.image_age):.3f} s"
        )
    keep = ~delayed
    x_now[keep], Z_now[keep] = x[keep], Z[keep]
    return x_now, model.normalize(x_now.reshape(x_n.shape)), Z_now


def _visibility_box(model, config, x, x_d):
    """``(lower, upper)`` (M, 2N) of the visibility barrier, or None (off, or no point of any
    task bounded)."""
    if not config.visibility_barrier or not np.isfinite(model.image_bounds).any():
        return None
    half = 0.5 * np.min(model.image_bounds[:, :, 1] - model.image_bounds[:, :, 0], axis=1)
    level = np.where(np.isfinite(half), config.barrier_level * half, 0.0) + 3.0 * config.noise_std
    return bar.velocity_box(x, x_d, model.image_bounds, config.barrier_rate, level)


def _keep_inside(J, V, box, config):
    """``V`` where the barrier holds; elsewhere (the feedback alone carries a point out) the
    nearest twist that keeps it, scaled into the velocity bounds again."""
    bad = ~bar.inside_box(np.einsum("mrj,mj->mr", J, V), *box)
    if not bad.any():
        return V
    V = V.copy()
    W = bar.project_into_box(J[bad], V[bad], box[0][bad], box[1][bad])
    n = np.maximum(np.sqrt((W.reshape(-1, 2, 3) ** 2).sum(axis=-1)), 1e-300)
    scale = np.minimum(
        1.0,
        np.minimum(config.max_angular_speed_radps / n[:, 0], config.max_linear_speed_mps / n[:, 1]),
    )
    V[bad] = W * scale[:, None]
    return V


def servo_step(
    model: ServoModel,
    config: ControllerConfig,
    state: ServoState,
    features: np.ndarray,
    features_desired: np.ndarray,
    features_desired_dot: np.ndarray,
    depth_true: np.ndarray | None = None,
    V_desired_scaled: np.ndarray | None = None,
    *,
    latency: LatencyInput | None = None,
) -> ServoState:
    """One frame of the adaptive IBVS controller for M tasks (see the module docstring).

    Parameters
    ----------
    model, config, state : the controller (M tasks).
    features, features_desired, features_desired_dot : (M, 2N) stacked ``[u1, v1, ...]``
        per task ((2N,) for a batch of one).
    depth_true : (M, N) true depths, needed only by the ``true`` (oracle) mode.
    V_desired_scaled : (M, 6) the plans' reference twists ``[omega; v / d_i]`` (optional).
        Under noise in the ``plane`` mode the feedforward is this twist (translation times
        the estimated ``d_i``) instead of ``J^+ x_d_dot``: image-space feedforward follows the
        noisy image along the planar pose ambiguity of small, far targets. Given under noise
        (a planned loop), the feedback uses the noise-aware inverse
        (:func:`~vsdrake.control.law.noise_aware_pinv`).
    latency : LatencyInput or None
        The images' age and the commands of the last frames (``delay_compensation``). The
        depth estimators then compare each image with the previous one under the twist that
        moved the camera between their captures, and the control law acts on the image
        predicted to the present (:mod:`~vsdrake.control.latency`) with the depths predicted
        with it. None, or ages of 0: today's law.

    Returns
    -------
    The new :class:`ServoState`.

    Raises
    ------
    ValueError
        On NaN/inf measurements or references, missing oracle depths, or a degenerate view
        without a previous estimate (the batch stops: its tasks are rerun one by one).
    """
    M, n = model.num_tasks, model.num_points
    x, x_d, xd_dot = _checked_inputs(M, n, features, features_desired, features_desired_dot)
    T = config.period_s
    p = x.reshape(M, n, 2)
    x_n = model.normalize(p)
    sigma = sigma_normalised(model, config)
    delayed = latency is not None and bool(np.any(latency.image_age > 0.0))
    V_prev = latency.twist_between_images(T) if delayed else state.V_WC_C
    law = config.depth_law
    Z, corrected = law.correct(model, state.law, dep.DepthFrame(p, x_n, V_prev, sigma, depth_true))
    x_now, xn_now, Z_now = _present(model, x, x_n, Z, latency, T) if delayed else (x, x_n, Z)
    error = x_d - x_now
    if not config.feedforward:
        xd_dot = np.zeros_like(x)
    rest = _rest_frames(config, sigma, state, error, xd_dot, model)
    J = model.interaction(xn_now, Z_now)
    V_fb, V_ff = _feedback_and_feedforward(
        config, J, error, xd_dot, rest, law.inverse_distance(corrected), V_desired_scaled
    )
    V, beta = _commanded_twist(model, config, state, J, x_now, x_d, V_fb, V_ff)
    V_next = latency.twist_to_next_image(T, V) if delayed else V  # until the next image
    return ServoState(
        V_WC_C=V,
        time_scale=np.asarray(beta, dtype=float).reshape(M),
        depth_estimate=Z_now,
        rest_frames=rest,
        law=law.predict(corrected, x_n, V_next),
    )


def _commanded_twist(model, config, state, J, x_now, x_d, V_fb, V_ff):
    """``(V, beta)``: the twists (M, 6) sent and the reference's time scales (M,), the
    feedback ``V_fb`` and feedforward ``V_ff`` within the velocity bounds, the reference
    ramped up from ``state.time_scale`` and slowed so that the points ``x_now`` keep inside
    the visibility barrier (when it is on)."""
    beta_cap = np.minimum(1.0, state.time_scale + config.period_s / config.beta_ramp_s)
    box = _visibility_box(model, config, x_now, x_d)  # the points now (a late image predicted)
    if box is not None:  # slow the reference so that the points keep inside (the barrier)
        y_fb, y_ff = np.einsum("mrj,mj->mr", J, V_fb), np.einsum("mrj,mj->mr", J, V_ff)
        beta_cap = np.minimum(beta_cap, bar.largest_safe_scale(y_fb, y_ff, *box))
    V, beta = bound_twists(
        V_fb,
        V_ff,
        config.max_angular_speed_radps,
        config.max_linear_speed_mps,
        beta_cap,
        config.slow_reference,
    )
    if box is not None:
        V = _keep_inside(J, V, box, config)
    return V, beta


def _checked_inputs(M, n, features, features_desired, features_desired_dot):
    """The measured and reference features as (M, 2N) arrays, refusing NaN and inf."""
    x = np.asarray(features, dtype=float).reshape(M, 2 * n)
    if not np.isfinite(x).all():
        raise ValueError(f"controller: measured features contain NaN or inf: {x.tolist()}")
    x_d = np.asarray(features_desired, dtype=float).reshape(M, 2 * n)
    xd_dot = np.asarray(features_desired_dot, dtype=float).reshape(M, 2 * n)
    if not (np.isfinite(x_d).all() and np.isfinite(xd_dot).all()):
        raise ValueError("controller: reference features contain NaN or inf")
    return x, x_d, xd_dot


def _feedback_and_feedforward(config, J, error, xd_dot, rest, theta_hat, V_desired_scaled):
    """The feedback twists ``k J^+ e`` and the feedforward twists (M, 6), before the bounds
    (under noise: the averaging gain, the reference-twist feedforward of a law that estimates
    ``theta_hat = 1/d_i`` (the plane law; None for the others) and, tracking a plan, the
    noise-aware inverse; module docstring)."""
    M = len(error)
    ff = xd_dot
    noisy = config.noise_std > 0.0
    if noisy and theta_hat is not None and V_desired_scaled is not None and config.feedforward:
        V_ref = np.asarray(V_desired_scaled, dtype=float).reshape(M, 6)
        V_ff = np.concatenate([V_ref[:, :3], V_ref[:, 3:] / theta_hat[:, None]], axis=1)
        moving = np.any(xd_dot != 0.0, axis=1)  # J^+ (J V) = V
        ff = np.where(moving[:, None], np.einsum("mij,mj->mi", J, V_ff), xd_dot)
    k = averaging_gain(config, rest) if noisy else np.full(M, config.gain)
    if noisy and V_desired_scaled is not None:  # tracking a plan under noise: the
        # noise must not drive the weakly resolved directions (classical IBVS has no plan
        # whose tracking error the prior describes: its "correction" is the whole motion)
        # the prior is on the feedback twist (about gain * tracking_prior); the noise of
        # k_avg * e is k_avg * sigma, so at rest with the averaging gain k_avg the damping
        # falls with it (the noise-driven twist stays below the prior either way)
        V_ff = pinv_solve(J, ff[:, :, None], config.rcond, config.damping)[:, :, 0]
        D = np.array([config.tracking_prior_rad] * 3 + [config.tracking_prior_m] * 3)
        V_fb = (
            k[:, None]
            * pinv_solve(J, error[:, :, None], config.rcond, config.noise_std * k / config.gain, D)[
                :, :, 0
            ]
        )
        return V_fb, V_ff
    rhs = np.empty(error.shape + (2,))
    rhs[..., 0], rhs[..., 1] = error, ff
    X = pinv_solve(J, rhs, config.rcond, config.damping)
    return k[:, None] * X[:, :, 0], X[:, :, 1]
