"""Simulate a built closed loop with Drake's ``Simulator`` and turn its logs into a record.

The simulation stops at the plan's end plus a settling time, or earlier when (each record's
``info.end_reason`` says which; :mod:`vsdrake.sim.result` maps it onto a result's status)

- a target point goes behind the camera (``behind_camera``: status ``target_lost``);
- a point leaves the image and ``on_leave_image == "stop"`` (``left_image``: status
  ``target_lost``);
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

A controller exception (e.g. NaN measurements) ends the run (``end_reason`` ``error``); the logs
up to that point are kept in the record either way. So do, with a message saying what and
when:

- a floating-point overflow anywhere in the loop (numpy ``errstate(over="raise")`` while the
  simulator runs, e.g. a gain so large that ``k e`` overflows): without this, an infinite
  intermediate value would quietly become a zero twist;
- a non-finite value in a logged signal (:func:`first_non_finite`);
- a failed Drake condition, which pydrake raises as ``SystemExit`` (it passes ``except
  Exception``; e.g. a negative or NaN end time).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import EventStatus

from vsdrake.geometry.se3 import invert_pose
from vsdrake.sim import run_options
from vsdrake.sim.compaction import DEFAULT_COMPACTION, CompactionRule, carry_state, stitch
from vsdrake.sim.metrics import reference_paths_O
from vsdrake.sim.record import SIGNALS, RunInfo, SimulationRecord
from vsdrake.sim.result import TARGET_LOST_ENDS
from vsdrake.sim.segments import report_segments
from vsdrake.sim.stop_rule import RUNNING, end_message, end_reason

__all__ = ["simulate", "simulate_batch", "first_non_finite"]

log = logging.getLogger(__name__)


class _Monitor:
    """The simulator's monitor: stops once every task of the diagram has ended, or when the
    compaction rule asks for a smaller diagram (``compact`` is then True). It reads the
    termination's stored record at camera frames only (plants may step faster than the
    camera; the last task's end frame is recorded one step before the stop)."""

    def __init__(self, loop, rule: CompactionRule | None):
        self.loop, self.period, self.root, self.rule = loop, loop.config.period_s, None, rule
        self.term = loop.systems["termination"]
        self.compact = False

    def __call__(self, root_context) -> EventStatus:
        frame = root_context.get_time() / self.period
        if abs(frame - round(frame)) > 1e-6:
            return EventStatus.Succeeded()
        if self.root is not root_context:  # subsystem contexts live as long as the root's
            self.root = root_context
            self.ctx = self.term.GetMyContextFromRoot(root_context)
        code = self.term.record(self.ctx).code
        running = int(np.count_nonzero(code == RUNNING))
        if running == 0:
            return EventStatus.ReachedTermination(self.loop.diagram, "every task has ended")
        if self.rule is not None and self.rule.due(len(code), running):
            self.compact = True
            return EventStatus.ReachedTermination(self.loop.diagram, "compaction")
        return EventStatus.Succeeded()


@dataclass
class _Segment:
    """One diagram of a batch's run: the loop, the batch indices of its tasks (in its
    order), its simulator and monitor, and what made it fail (``""``: nothing)."""

    loop: object
    tasks: np.ndarray
    simulator: Simulator
    monitor: _Monitor
    failure: str = ""
    started: bool = False


def _segment(loop, tasks, options, params, rule) -> _Segment:
    monitor = _Monitor(loop, rule)
    return _Segment(loop, tasks, _make_simulator(loop, options, params, monitor), monitor)


def _compacted(seg: _Segment, options, params, rule) -> _Segment | None:
    """The segment that goes on with ``seg``'s running tasks in a diagram of their own, or
    None if ``seg``'s loop cannot be rebuilt or its state carried over."""
    context = seg.simulator.get_context()
    term = seg.loop.systems["termination"]
    running = np.flatnonzero(term.record(term.GetMyContextFromRoot(context)).code == RUNNING)
    try:
        loop = seg.loop.subset(running)
        if loop is None:
            return None
        tasks = seg.tasks[running]
        nxt = _segment(loop, tasks, options, params.take(tasks), rule)
        carry_state(seg.loop, context, loop, nxt.simulator.get_mutable_context(), running)
    except (ValueError, RuntimeError) as err:  # the batch goes on in its own diagram
        log.debug("no compaction of a batch of %d: %s", seg.loop.num_tasks, err)
        return None
    log.debug("t=%.2f s: %d of %d tasks go on in a new diagram", context.get_time(),
              len(running), seg.loop.num_tasks)
    return nxt


def _run(loop, options, params, rule: CompactionRule | None) -> list[_Segment]:
    """Simulate ``loop`` to the end of its tasks, compacting as ``rule`` says; the diagrams
    it ran in, in order (the last one's tasks ended there or failed)."""
    if not options.fixed_step or loop.num_tasks == 1:
        rule = None  # an error-controlled step depends on the whole state: never compact
    seg = _segment(loop, np.arange(loop.num_tasks), options, params, rule)
    segments = [seg]
    while True:
        seg.failure = _advance(seg.simulator, float(params.t_end[seg.tasks].max()),
                               initialize=not seg.started)
        seg.started = True
        if seg.failure or not seg.monitor.compact:
            return segments
        seg.monitor.compact = False
        nxt = _compacted(seg, options, params, rule)
        if nxt is None:
            seg.monitor.rule = None  # go on in this diagram
            continue
        segments.append(nxt)
        seg = nxt


def _task_record(pieces, t_end: float, info: RunInfo) -> SimulationRecord:
    """A task's record: its block of every task-major log of the diagrams it ran in
    (``pieces``: ``(logs, t, M, row)`` per diagram), stitched, up to its end ``t_end``."""
    t = stitch([p[1] for p in pieces])
    k = int(np.searchsorted(t, t_end + 1e-9))  # samples at or before the end
    signals, extra = {}, {}
    for name in pieces[0][0]:
        block = stitch([logs[name].reshape(len(tk), M, -1)[:, row] if M > 1 else logs[name]
                        for logs, tk, M, row in pieces])
        (signals if name in SIGNALS else extra)[name] = block[:k].copy()
    return SimulationRecord(t=t[:k].copy(), info=info, extra=extra, **signals)


def _reference_paths(loop) -> list:
    """The plans' reference camera paths in the object frames (``plan_path_O``), all at once
    from the planner's stacks; None per task without a plan."""
    if loop.plans is None:
        return [None] * loop.num_tasks
    X = [invert_pose(sc.X_WO) @ sc.X_WC_initial for sc in loop.scenarios]
    return reference_paths_O(loop.systems["reference"].batch, X,
                             [sc.points_O for sc in loop.scenarios])


def _task_info(loop, m: int, options, end: tuple[str, str], wall: float, steps: int,
               path_O) -> RunInfo:
    sc, cfg = loop.scenarios[m], loop.config
    plan = None if loop.plans is None else loop.plans[m]
    return RunInfo(
        name=sc.name,
        method=loop.method,
        end_reason=end[0],
        message=end[1],
        K_true=np.array(sc.K_true, dtype=float),
        K=np.array(sc.measurements.K, dtype=float),
        image_bounds=np.array(sc.measurements.image_bounds, dtype=float),
        points_O=np.array(sc.points_O, dtype=float),
        X_WO=np.array(sc.X_WO, dtype=float),
        X_OC_desired=np.array(sc.X_OC_desired, dtype=float),
        X_WC_initial=np.array(sc.X_WC_initial, dtype=float),
        p_desired=np.array(sc.measurements.p_desired, dtype=float),
        period_s=cfg.period_s,
        depth_mode=cfg.depth_mode,
        distance_guess_m=cfg.distance_guess_m,
        plan_variant=plan.variant if plan is not None else None,
        plan_reason=plan.reason if plan is not None else None,
        plan_duration_s=plan.duration_s if plan is not None else 0.0,
        plan_warnings=tuple(plan.warnings) if plan is not None else (),
        n_i=np.array(loop.decompositions[m].solution.n, dtype=float),
        plan_path_O=path_O,
        converged_tolerances=options.converged_tolerances(),
        noise_std=sc.noise_std,
        still_noise_std=sc.still_noise_std,
        desired_image=sc.desired_image,
        wall_time_s=wall,
        batch_size=loop.num_tasks,
        control_steps=steps,
    )


def _make_simulator(loop, options, params, monitor) -> Simulator:
    """Drake's simulator of ``loop``: the integrator, the stop rule, the monitor."""
    simulator = Simulator(loop.diagram)
    ResetIntegratorFromFlags(simulator, options.integrator, loop.config.period_s)
    integrator = simulator.get_mutable_integrator()
    if options.fixed_step:
        integrator.set_fixed_step_mode(True)
    else:
        integrator.set_target_accuracy(options.accuracy)
    term = loop.systems["termination"]
    term.configure(term.GetMyMutableContextFromRoot(simulator.get_mutable_context()), params)
    simulator.set_monitor(monitor)
    return simulator


def _advance(simulator: Simulator, t_end: float, initialize: bool = True) -> str:
    """Run the simulation to ``t_end`` [s] (initialised first, unless it goes on after a
    stop of its monitor); ``""`` or what made it fail."""
    try:
        with np.errstate(over="raise"):
            if initialize:
                simulator.Initialize()
            simulator.AdvanceTo(t_end)
    except FloatingPointError as err:
        t = simulator.get_context().get_time()
        return (f"non-finite value: floating-point overflow at t={t:.3f} s ({err}); a "
                "setting is too large for double precision (e.g. the gain)")
    except (Exception, SystemExit) as err:  # noqa: BLE001 - reported, logs are kept
        if isinstance(err, SystemExit) and not isinstance(err.code, str):
            raise  # a real exit request, not a failed Drake condition
        kind = "Drake failure" if isinstance(err, SystemExit) else type(err).__name__
        return f"{kind}: {err}"
    return ""


def _logs(loop, context) -> tuple[dict, np.ndarray]:
    """Every logger's data (rows = frames, cut to the shortest) and the frame times."""
    logs, t = {}, None
    for name, logger in loop.loggers.items():
        lg = logger.FindLog(context)
        logs[name] = lg.data().T
        t = lg.sample_times() if t is None else t
    n = min(len(v) for v in logs.values())
    return {k: v[:n] for k, v in logs.items()}, t[:n]


def _ended(term, context):
    """The termination's decisions at the last frame (the stored record if the inputs
    cannot be evaluated)."""
    term_context = term.GetMyContextFromRoot(context)
    try:
        return term.checked_state(term_context)
    except (Exception, SystemExit):  # noqa: BLE001 - the failure is reported per task
        return term.record(term_context)


def simulate_batch(loop, options: run_options.RunOptions | None = None,
                   compaction: CompactionRule | None = DEFAULT_COMPACTION
                   ) -> list[SimulationRecord]:
    """Run a :class:`~vsdrake.diagrams.servo_loops.ServoLoop` of M tasks; one record per task.

    Each task runs until it ends (:mod:`vsdrake.sim.stop_rule`: target lost, settled, or
    its own time limit :func:`~vsdrake.sim.run_options.task_time_limit`), frozen from then on,
    and the simulation stops once all have. When the ``compaction`` rule says so (most tasks
    have ended), the running tasks go on from that frame in a diagram of their own
    (:mod:`vsdrake.sim.compaction`; never with an error-controlled integrator): a task's
    record is the same, bitwise, whatever the batch and its compactions. A task's record
    (logs and ``info``) ends at its own end; ``wall_time_s`` is its share of the batch's wall
    time. An exception stops the whole batch: every task still running gets the end reason
    ``error`` with the message (the batch runner then reruns those tasks one by one). Inside
    a :func:`~vsdrake.sim.segments.recording_segments` scope, the diagrams it ran in are
    recorded there (task-frames, never in a record).

    Parameters
    ----------
    loop : ServoLoop
        The built loop.
    options : RunOptions or None
        How it is simulated (:class:`~vsdrake.sim.run_options.RunOptions`; None: defaults).
    compaction : CompactionRule or None
        When the running tasks move into a smaller diagram (None: never).

    Returns
    -------
    list of SimulationRecord
        One per task, in the loop's order.
    """
    options = options or run_options.RunOptions()
    params = run_options.loop_stop_rule(loop, options)
    wall0 = time.perf_counter()
    segments = _run(loop, options, params, compaction)
    wall = (time.perf_counter() - wall0) / loop.num_tasks
    ended, pieces, all_finite = None, [[] for _ in range(loop.num_tasks)], True
    for k, seg in enumerate(segments):
        term, context = seg.loop.systems["termination"], seg.simulator.get_context()
        state = (_ended(term, context) if k == len(segments) - 1
                 else term.record(term.GetMyContextFromRoot(context)))
        ended = state if ended is None else ended.put(seg.tasks, state)
        logs, t = _logs(seg.loop, context)
        all_finite = all_finite and all(np.isfinite(v).all() for name, v in logs.items()
                                        if name in SIGNALS)
        for row, m in enumerate(seg.tasks):
            pieces[m].append((logs, t, len(seg.tasks), row))
    failure, t_last = segments[-1].failure, segments[-1].simulator.get_context().get_time()
    paths = _reference_paths(loop)
    records = []
    for m in range(loop.num_tasks):
        running = ended.code[m] == RUNNING
        t_m = t_last if running else float(ended.end_time[m])
        if running and failure:
            end = ("error", failure)
            log.warning("%s: simulation stopped: %s", loop.scenarios[m].name, failure)
        else:
            end = (end_reason(ended.code[m]), end_message(params, ended, m))
        steps = int(round(t_m / loop.config.period_s)) + 1
        info = _task_info(loop, m, options, end, wall, steps, paths[m])
        record = _task_record(pieces[m], t_m, info)
        bad = None if all_finite else first_non_finite(record)
        if bad is not None and end[0] not in ("error", *TARGET_LOST_ENDS):  # a normal end
            # with NaN or inf in its logs
            info = replace(info, end_reason="error", message=f"non-finite value: {bad}")
            record = replace(record, info=info)
            log.warning("%s: %s", loop.scenarios[m].name, info.message)
        records.append(record)
    report_segments(segments, records, loop.config.period_s)  # only inside a scope
    return records


def simulate(loop, options: run_options.RunOptions | None = None) -> SimulationRecord:
    """Run a :class:`~vsdrake.diagrams.servo_loops.ServoLoop` of one task and return its record
    (:func:`simulate_batch` with M = 1).

    Parameters
    ----------
    loop : ServoLoop
        A loop of one task.
    options : RunOptions or None
        How it is simulated (None: defaults).

    Returns
    -------
    SimulationRecord
        Its ``info`` (:class:`~vsdrake.sim.record.RunInfo`) has the task geometry, the plan
        summary, ``end_reason``, ``message`` and timing.
    """
    if loop.num_tasks != 1:
        raise ValueError(f"the loop carries {loop.num_tasks} tasks: use simulate_batch")
    return simulate_batch(loop, options)[0]


def first_non_finite(record: SimulationRecord) -> str | None:
    """``"V_WC_C at t=1.240 s"`` for the first logged signal sample that is NaN or infinite
    (None if all are finite)."""
    for name in SIGNALS:
        values = getattr(record, name, None)
        if values is None or not np.issubdtype(np.asarray(values).dtype, np.floating):
            continue
        rows = np.flatnonzero(~np.all(np.isfinite(np.reshape(values, (len(values), -1))), 1))
        if rows.size:
            return f"{name} at t={record.t[rows[0]]:.3f} s"
    return None
