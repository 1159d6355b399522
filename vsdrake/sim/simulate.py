"""Simulate a built closed loop with Drake's ``Simulator`` and turn its logs into a record.

The simulation stops at the plan's end plus a settling time, or earlier when

- a target point goes behind the camera (status ``target_lost``);
- a point leaves the image and ``on_leave_image == "stop"`` (status ``target_lost``);
- the image error has settled after the plan ended (the run is over; the status is then
  judged from the true final pose by the metrics, with the tolerances of
  :class:`RunOptions`):

  * exact images: the error has stayed below ``image_tolerance`` for ``hold_time_s``;
  * image noise of std ``sigma`` (normalised units: the camera's, or the controller's
    assumed noise if larger): the error has stayed below the noise-consistent level
    ``image_tolerance + settle_sigma * sigma`` for ``settle_window_s`` (the controller
    averages the noise meanwhile), or its mean over the last ``settle_window_s`` is no
    longer below ``plateau_ratio`` times its mean over the window before while within
    ``plateau_levels`` times that level (it has stopped decreasing near the goal image,
    e.g. a calibration error or a local minimum).

A controller exception (e.g. NaN measurements) ends the run with status ``error``; the logs
up to that point are kept in the record either way.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import EventStatus

from vsdrake.math.se3 import invert_pose
from vsdrake.sim.metrics import reference_path_O
from vsdrake.sim.record import SIGNALS, SimulationRecord

__all__ = ["RunOptions", "SettleRule", "simulate", "record_from_logs", "simulate_with_replay"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunOptions:
    """How long and how a closed loop is simulated.

    Attributes
    ----------
    settle_time_s : simulated time allowed after the plan's end [s] (under noise plus
        ``settle_window_s``).
    regulation_time_s : simulated time allowed to a loop without a plan (classical IBVS) [s].
    max_time_s : hard limit of the simulated time [s] (None: plan duration + settle time).
    image_tolerance : early stop when every point is within this normalised image distance
        (``|K^{-1}`` error``|``, i.e. radians of view angle) of its reference after the plan...
    hold_time_s : ... for this long [s].
    on_leave_image : ``"stop"`` (a point outside the image bounds loses the target) or
        ``"continue"`` (an idealised unbounded sensor; ``left_image`` is still reported).
    integrator : Drake integrator name (``ResetIntegratorFromFlags``).
    fixed_step : run the integrator in fixed-step mode with one step per camera period (the
        twist is held constant over a period, so a third-order step is accurate to ~1e-9 m);
        otherwise error-controlled with ``accuracy``.
    accuracy : integrator target accuracy (error-controlled mode).
    settle_sigma : under noise, the error is settled below ``image_tolerance`` plus this many
        noise standard deviations (max over the points and coordinates) ...
    settle_window_s : ... for this long [s]; also the window of the plateau rule.
    plateau_ratio : under noise, stop when the window's mean error is no longer below this
        fraction of the previous window's mean ...
    plateau_levels : ... and below this many times the noise-consistent level (a run still
        far from its goal image goes on to the time limit).
    converged_position_m : ``converged`` needs the final camera position within
        ``max(converged_position_m, converged_relative * distance)`` of the goal, with
        ``distance`` from the desired camera to the target centroid [m] ...
    converged_relative : ... (a fraction of the distance) ...
    converged_rotation_deg : ... and the rotation within this angle [deg].
    """

    settle_time_s: float = 8.0
    regulation_time_s: float = 30.0
    max_time_s: float | None = None
    image_tolerance: float = 1e-6
    hold_time_s: float = 0.2
    on_leave_image: str = "stop"
    integrator: str = "runge_kutta3"
    fixed_step: bool = True
    accuracy: float = 1e-8
    settle_sigma: float = 4.0
    settle_window_s: float = 8.0
    plateau_ratio: float = 0.9
    plateau_levels: float = 10.0
    converged_position_m: float = 1e-3
    converged_relative: float = 5e-3
    converged_rotation_deg: float = 0.5

    def __post_init__(self):
        if self.on_leave_image not in ("stop", "continue"):
            raise ValueError(
                f"on_leave_image must be 'stop' or 'continue', got {self.on_leave_image!r}"
            )
        if not self.settle_time_s >= 0.0 or not self.image_tolerance > 0.0:
            raise ValueError("settle_time_s must be >= 0 and image_tolerance > 0")
        for key in ("settle_sigma", "settle_window_s", "converged_rotation_deg",
                    "plateau_levels"):
            if not (np.isfinite(getattr(self, key)) and getattr(self, key) > 0.0):
                raise ValueError(f"{key} must be > 0, got {getattr(self, key)}")
        if not 0.0 < self.plateau_ratio <= 1.0:
            raise ValueError(f"plateau_ratio must be in (0, 1], got {self.plateau_ratio}")
        if not (self.converged_position_m >= 0.0 and self.converged_relative >= 0.0):
            raise ValueError("converged_position_m and converged_relative must be >= 0")
        if self.converged_position_m == 0.0 and self.converged_relative == 0.0:
            raise ValueError("converged_position_m and converged_relative are both 0")

    def converged_tolerances(self) -> dict:
        """The tolerances of status ``converged`` (recorded in every result)."""
        return {
            "position_m": self.converged_position_m,
            "relative": self.converged_relative,
            "rotation_deg": self.converged_rotation_deg,
        }


class _Monitor:
    """Checks the loop after every step; remembers why it stopped."""

    def __init__(self, loop, options: RunOptions):
        s = loop.systems
        self.loop, self.options = loop, options
        self.camera, self.controller = s["camera"], s["controller"]
        self.phase_port = s["reference"].GetOutputPort("plan_phase") if "reference" in s else None
        K = loop.scenario.measurements.K
        self.scale = 1.0 / min(K[0, 0], K[1, 1])
        self.period = loop.config.period_s
        self.root = None
        self.depth_port = self.camera.GetOutputPort("depth")
        self.visible_port = self.camera.GetOutputPort("visible")
        self.error_port = self.controller.GetOutputPort("feature_error")
        self.reason, self.status, self.quiet_since = "", "", None
        sigma = max(loop.scenario.noise_std, getattr(loop.config, "noise_std", 0.0))
        self.rule = SettleRule(options, sigma * self.scale, self.period)  # normalised units

    def __call__(self, root_context) -> EventStatus:
        d = self.loop.diagram
        t = root_context.get_time()
        frame = t / self.period
        if abs(frame - round(frame)) > 1e-6:  # check at camera frames only (plants may step
            return EventStatus.Succeeded()  # faster than the camera)
        if self.root is not root_context:  # subsystem contexts live as long as the root's
            self.root = root_context
            self.cam_ctx = self.camera.GetMyContextFromRoot(root_context)
            self.ctrl_ctx = self.controller.GetMyContextFromRoot(root_context)
            ref = self.loop.systems.get("reference")
            self.ref_ctx = None if ref is None else ref.GetMyContextFromRoot(root_context)
        cam_ctx = self.cam_ctx
        depth = self.depth_port.Eval(cam_ctx)
        if np.any(depth <= 0.0):
            self.status, self.reason = (
                "target_lost",
                f"a point went behind the camera at t={t:.3f} s",
            )
            return EventStatus.ReachedTermination(d, self.reason)
        if self.options.on_leave_image == "stop":
            visible = self.visible_port.Eval(cam_ctx)
            if np.any(visible < 0.5):
                self.status = "target_lost"
                self.reason = (
                    f"point(s) {np.flatnonzero(visible < 0.5).tolist()} left the "
                    f"image at t={t:.3f} s"
                )
                return EventStatus.ReachedTermination(d, self.reason)
        phase = 1.0
        if self.phase_port is not None:
            phase = self.phase_port.Eval(self.ref_ctx)[0]
        if phase >= 1.0 and t > 0.0:
            e = float(np.max(np.abs(self.error_port.Eval(self.ctrl_ctx)))) * self.scale
            if self._settled(t, e):
                return EventStatus.ReachedTermination(d, self.reason)
        return EventStatus.Succeeded()

    def _settled(self, t: float, e: float) -> bool:
        reason = self.rule.update(t, e)
        if reason:
            self.reason = reason
        return bool(reason)


class SettleRule:
    """The stop rule of the module docstring, fed one image error per camera frame.

    Parameters
    ----------
    options : the :class:`RunOptions` (tolerance, hold time, settle window, plateau).
    sigma : image noise std in normalised units (0: exact images).
    period_s : camera frame period [s].
    """

    def __init__(self, options: RunOptions, sigma: float, period_s: float):
        self.options, self.sigma = options, float(sigma)
        self.window = max(1, int(round(options.settle_window_s / period_s)))
        self.level = options.image_tolerance + options.settle_sigma * self.sigma
        self.hold = options.hold_time_s if self.sigma == 0.0 else options.settle_window_s
        self.quiet_since: float | None = None
        self.errors: list[float] = []  # per frame (noise only)

    def update(self, t: float, e: float) -> str:
        """Feed the error ``e`` [rad] (max over the points) at time ``t`` [s] after the plan's
        end; returns why the run is over, or ``""``."""
        o, level = self.options, self.level
        if e < level:
            self.quiet_since = t if self.quiet_since is None else self.quiet_since
            if t - self.quiet_since >= self.hold - 1e-9:
                return f"image error below {level:.3g} rad since t={self.quiet_since:.3f} s"
        else:
            self.quiet_since = None
        if self.sigma == 0.0:
            return ""
        self.errors.append(e)
        w = self.window
        if len(self.errors) >= 2 * w:
            last = float(np.mean(self.errors[-w:]))
            before = float(np.mean(self.errors[-2 * w : -w]))
            if last >= o.plateau_ratio * before and last < o.plateau_levels * level:
                return (
                    f"image error no longer decreasing at t={t:.3f} s (mean {last:.3g} rad "
                    f"over the last {o.settle_window_s:g} s, {before:.3g} before)"
                )
        return ""


def record_from_logs(loop, context, info: dict) -> SimulationRecord:
    """Turn a loop's logs (``loop.loggers``, read from ``context``) into a record: the logged
    signals by name (extra plant signals in ``record.extra``), cut to a common length."""
    logs = {}
    t = None
    for name, logger in loop.loggers.items():
        lg = logger.FindLog(context)
        logs[name] = lg.data().T.copy()
        t = lg.sample_times().copy() if t is None else t
    n = min(len(v) for v in logs.values())
    signals = {k: v[:n] for k, v in logs.items() if k in SIGNALS}
    extra = {k: v[:n] for k, v in logs.items() if k not in SIGNALS}
    return SimulationRecord(t=t[:n], info=info, extra=extra, **signals)


def simulate(loop, options: RunOptions | None = None) -> SimulationRecord:
    """Run a :class:`~diagrams.servo_loops.ServoLoop` and return its record.

    The record's ``info`` has the task geometry, the plan summary, ``status`` (``""`` for a
    normal end, ``target_lost`` or ``error``), ``message`` and timing.
    """
    options = options or RunOptions()
    sc, cfg = loop.scenario, loop.config
    duration = loop.plan.duration_s if loop.plan is not None else 0.0
    if options.max_time_s is not None:
        t_end = options.max_time_s
    elif loop.plan is None:
        t_end = options.regulation_time_s
    else:
        t_end = duration + options.settle_time_s
    if options.max_time_s is None and max(sc.noise_std, getattr(cfg, "noise_std", 0.0)) > 0.0:
        t_end += options.settle_window_s  # under noise: time to average at the goal
    simulator = Simulator(loop.diagram)
    ResetIntegratorFromFlags(simulator, options.integrator, cfg.period_s)
    integrator = simulator.get_mutable_integrator()
    if options.fixed_step:
        integrator.set_fixed_step_mode(True)
    else:
        integrator.set_target_accuracy(options.accuracy)
    monitor = _Monitor(loop, options)
    simulator.set_monitor(monitor)
    status, message = "", ""
    wall0 = time.perf_counter()
    try:
        simulator.Initialize()
        simulator.AdvanceTo(t_end)
        status, message = monitor.status, monitor.reason
    except Exception as err:  # noqa: BLE001 - any failure is reported, logs are kept
        status, message = "error", f"{type(err).__name__}: {err}"
        log.warning("%s: simulation stopped: %s", sc.name, message)
    wall = time.perf_counter() - wall0
    context = simulator.get_context()
    X_OC_i = invert_pose(sc.X_WO) @ sc.X_WC_initial
    info = {
        "name": sc.name,
        "method": loop.method,
        "status": status,
        "message": message or monitor.reason,
        "K_true": sc.K_true.tolist(),
        "K": sc.measurements.K.tolist(),
        "image_bounds": sc.image_bounds.tolist(),
        "points_O": sc.points_O.tolist(),
        "X_WO": sc.X_WO.tolist(),
        "X_OC_desired": sc.X_OC_desired.tolist(),
        "X_WC_initial": sc.X_WC_initial.tolist(),
        "p_desired": sc.measurements.p_desired.tolist(),
        "period_s": cfg.period_s,
        "depth_mode": cfg.depth_mode,
        "distance_guess_m": cfg.distance_guess_m,
        "plan_variant": loop.plan.variant if loop.plan is not None else None,
        "plan_reason": loop.plan.reason if loop.plan is not None else None,
        "plan_duration_s": duration,
        "plan_warnings": list(loop.plan.warnings) if loop.plan is not None else [],
        "n_i": loop.decomposition.solution.n.tolist(),
        "plan_path_O": (
            reference_path_O(loop.plan, X_OC_i, sc.points_O).tolist()
            if loop.plan is not None
            else None
        ),
        "converged_tolerances": options.converged_tolerances(),
        "noise_std": sc.noise_std,
        "still_noise_std": getattr(sc, "still_noise_std", sc.noise_std),
        "desired_image": getattr(sc, "desired_image", "measured"),
        "wall_time_s": wall,
        "control_steps": int(round(context.get_time() / cfg.period_s)) + 1,
    }
    return record_from_logs(loop, context, info)


def simulate_with_replay(build, options, html_path: str | Path, factory=None):
    """Build, simulate and replay one closed loop; the usual sequence in one call.

    Parameters
    ----------
    build : ``build(camera_plant_factory) -> ServoLoop`` (e.g. a ``functools.partial`` of
        :func:`diagrams.servo_loops.build_planned_ibvs`).
    options : :class:`vsdrake.sim.simulate.RunOptions`.
    html_path : where the self-contained HTML replay is written.
    factory : the camera plant factory to wrap (default: the free-flying camera).

    Returns
    -------
    (record, html_path)
    """
    from diagrams.replay import ServoReplay

    replay = ServoReplay()
    loop = build(replay.wrap(factory))
    replay.draw_scenario(loop.scenario)
    replay.start_recording()
    record = simulate(loop, options)
    replay.finish(record)
    return record, replay.save_html(html_path)
