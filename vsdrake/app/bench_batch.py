"""The batched figures of ``vsdrake bench`` (issue 12): the cost per task-step of the Drake
closed loop carrying M tasks, against a plain numpy loop of the same method at the same M,
and the end-to-end wall time of a random suite run like ``vsdrake run``.

A *task-step* is one control step of one task: a run of S steps with M tasks costs
``wall / (M S)`` per task-step. Every figure is the median of ``repeats`` runs; the Drake and
numpy runs alternate, so that both see the same machine load, and the ratio is the median of
the per-repeat ratios.

The suite figure also counts what the batches cost in task-frames (:mod:`vsdrake.sim.segments`):
its jobs run the default task and batch functions inside a
:func:`~vsdrake.sim.segments.recording_segments` scope (:func:`counted_task`,
:func:`counted_batch`), which write each job's counts to a side directory, never into a result;
``waste_ratio`` is the task-frames stepped per task-frame needed (1.0: no waste).

The loops are measured through two hooks, :func:`batched_drake_loop_cost` and
:func:`batched_numpy_loop_cost` (``(method, M, t_end=...) -> seconds per task-step``): one
diagram (or numpy loop) carrying M copies of the paper task, built once per (method, M) and
simulated afresh for every repeat (the build is not timed). A hook that raises
:class:`NotImplementedError` is reported as ``unavailable`` (with the reason), never made up;
:func:`batched_loop_figures` takes other callables of the same signature.
"""

from __future__ import annotations

import functools
import json
import os
import statistics
import tempfile
import time
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path

__all__ = [
    "BATCH_SIZES",
    "BENCH_TASK",
    "LoopCost",
    "batched_drake_loop_cost",
    "batched_numpy_loop_cost",
    "batched_loop_figures",
    "suite_wall_time",
    "counted_task",
    "counted_batch",
    "read_segments",
    "waste_figures",
    "format_batched",
]

#: The batch sizes measured by default (``vsdrake bench --batch-sizes``).
BATCH_SIZES = (1, 10, 100, 200, 1000)
#: The built-in paper task every loop of the batched figures carries (M copies of it).
BENCH_TASK = "paper_sim1"
#: ``cost(method, M, *, t_end) -> seconds per task-step`` of one run.
LoopCost = Callable[..., float]


@functools.lru_cache(maxsize=4)
def _batch_loop(method: str, M: int, task: str):
    """The closed loop of ``M`` copies of one built-in paper task on the free-flying camera
    (planned once; the copies share the plan)."""
    from vsdrake.control.servo import ControllerConfig
    from vsdrake.diagrams.servo_loops import build_classical_ibvs, build_planned_ibvs
    from vsdrake.setup.planning import decompose_scenario, plan_scenario
    from vsdrake.tasks.builtin import builtin_suite
    from vsdrake.tasks.scenario import scenario_from_task

    suite = builtin_suite("paper")
    sc, config = scenario_from_task(suite, suite.task(task)), ControllerConfig()
    if method == "planned":
        plan, dec = plan_scenario(sc, config)
        return build_planned_ibvs([sc] * M, [plan] * M, [dec] * M, config)
    return build_classical_ibvs([sc] * M, [decompose_scenario(sc)] * M, config)


def _options(t_end: float):
    from vsdrake.sim.run_options import RunOptions

    return RunOptions(max_time_s=t_end, image_tolerance=1e-300)  # no early stop


def batched_drake_loop_cost(method: str, M: int, *, t_end: float, task: str = BENCH_TASK) -> float:
    """Seconds per task-step of one run of the Drake closed loop of ``method`` carrying ``M``
    copies of the paper task ``task`` for ``t_end`` simulated seconds (no early stop; the
    diagram of :func:`~vsdrake.diagrams.servo_loops.build_planned_ibvs` or ``build_classical_ibvs``
    on the free-flying camera, built once; the build is not timed)."""
    from vsdrake.sim.simulate import simulate_batch

    records = simulate_batch(_batch_loop(method, M, task), _options(t_end))
    return sum(r.info.wall_time_s for r in records) / sum(len(r.t) for r in records)


def batched_numpy_loop_cost(method: str, M: int, *, t_end: float, task: str = BENCH_TASK) -> float:
    """Seconds per task-step of one run of the plain numpy loop (:mod:`vsdrake.sim.baseline`)
    of ``method`` on the same ``M`` copies of ``task`` for ``t_end`` simulated seconds."""
    from vsdrake.sim.baseline import numpy_loop_for

    base = numpy_loop_for(_batch_loop(method, M, task), _options(t_end))
    return base.wall_time_s / base.task_steps


def batched_loop_figures(
    batch_sizes: Sequence[int] = BATCH_SIZES,
    methods: Sequence[str] = ("planned", "classical"),
    *,
    repeats: int = 7,
    t_end: float = 8.0,
    drake_cost: LoopCost = batched_drake_loop_cost,
    numpy_cost: LoopCost = batched_numpy_loop_cost,
) -> dict:
    """Microseconds per task-step of the Drake and numpy loops for every method and M.

    Returns
    -------
    dict
        ``{method: {str(M): {"drake_us_per_task_step", "numpy_us_per_task_step",
        "ratio_drake_over_numpy"}}}``; a loop that raised ``NotImplementedError`` has
        ``"drake_unavailable"``/``"numpy_unavailable"`` (the message) instead of its figure,
        and no ratio.
    """
    out: dict = {}
    for method in methods:
        rows = out.setdefault(method, {})
        for M in batch_sizes:
            times: dict[str, list[float]] = {"drake": [], "numpy": []}
            row: dict = {}
            for _ in range(repeats):  # interleaved
                for kind, cost in (("drake", drake_cost), ("numpy", numpy_cost)):
                    if f"{kind}_unavailable" in row:
                        continue
                    try:
                        times[kind].append(cost(method, M, t_end=t_end))
                    except NotImplementedError as err:
                        row[f"{kind}_unavailable"] = str(err)
            for kind in ("drake", "numpy"):
                if times[kind]:
                    row[f"{kind}_us_per_task_step"] = 1e6 * statistics.median(times[kind])
            if times["drake"] and len(times["drake"]) == len(times["numpy"]):
                row["ratio_drake_over_numpy"] = statistics.median(
                    d / b for d, b in zip(times["drake"], times["numpy"], strict=True)
                )
            rows[str(M)] = row
    return out


def _write_segments(directory: str, batches) -> None:
    """One job's :class:`~vsdrake.sim.segments.BatchSegments` as a JSON file of its own in
    ``directory`` (written whole, then renamed: a reader never sees half a file)."""
    if not batches:
        return
    name = f"{os.getpid()}-{uuid.uuid4().hex}"
    tmp = Path(directory) / f".{name}.tmp"
    tmp.write_text(json.dumps([b.to_json() for b in batches]))
    tmp.replace(Path(directory) / f"{name}.json")


def counted_task(segments_dir: str, suite, task, config):
    """:func:`~vsdrake.app.run.run_task`, its task-frames written to ``segments_dir`` (a
    task function of :func:`~vsdrake.app.executors.run_suite`; picklable with
    ``functools.partial``)."""
    from vsdrake.app.run import run_task
    from vsdrake.sim.segments import recording_segments

    with recording_segments() as batches:
        try:
            return run_task(suite, task, config)
        finally:
            _write_segments(segments_dir, batches)


def counted_batch(segments_dir: str, suite, tasks, config):
    """:func:`~vsdrake.app.run.run_tasks`, its task-frames written to ``segments_dir`` (a
    batch function of :func:`~vsdrake.app.executors.run_suite`)."""
    from vsdrake.app.run import run_tasks
    from vsdrake.sim.segments import recording_segments

    with recording_segments() as batches:
        try:
            return run_tasks(suite, tasks, config)
        finally:
            _write_segments(segments_dir, batches)


def read_segments(segments_dir: str | Path) -> list:
    """Every :class:`~vsdrake.sim.segments.BatchSegments` written to ``segments_dir`` by
    :func:`counted_task` and :func:`counted_batch`."""
    from vsdrake.sim.segments import BatchSegments

    return [
        BatchSegments.from_json(b)
        for f in sorted(Path(segments_dir).glob("*.json"))
        for b in json.loads(f.read_text())
    ]


def waste_figures(batches) -> dict:
    """The task-frame counts of a run's batches: ``waste_ratio`` (task-frames stepped per
    task-frame needed, :func:`~vsdrake.sim.segments.waste_ratio`; 1.0: no waste),
    ``task_frames_stepped``, ``task_frames_needed``, ``simulated_batches`` (diagrams built
    from a batch, a task run alone included), ``compactions`` (smaller diagrams they went
    on in) and ``waste_ratio_without_compaction`` (had each batch run in one diagram to its
    last task's end: a count, not a run; a task's frames do not depend on compaction)."""
    from vsdrake.sim.segments import task_frames, waste_ratio

    stepped, needed = task_frames(batches)
    whole = sum(len(b.names) * max(b.needed_frames) for b in batches)
    return {
        "waste_ratio": waste_ratio(batches),
        "waste_ratio_without_compaction": whole / needed if needed else float("nan"),
        "task_frames_stepped": stepped,
        "task_frames_needed": needed,
        "simulated_batches": len(batches),
        "compactions": sum(len(b.segment_frames) - 1 for b in batches),
    }


def suite_wall_time(
    n_tasks: int, workers: int, method: str = "planned", *, seed: int = 0, batch: int | None = None
) -> dict:
    """Wall time of one run of ``n_tasks`` random tasks (``vsdrake tasks random --n N --seed
    SEED``, then ``vsdrake run --workers W [--batch M]``: :func:`~vsdrake.app.executors.run_suite`,
    results streamed to a temporary directory), the task generation not timed; with the
    same run's :func:`waste_figures` (its jobs: :func:`counted_task`, :func:`counted_batch`)."""
    from vsdrake.app.executors import run_suite
    from vsdrake.setup.config import RunConfig
    from vsdrake.tasks.suites import random_suite

    suite = random_suite(n_tasks, seed)
    with tempfile.TemporaryDirectory() as tmp:
        segments = Path(tmp) / "segments"
        segments.mkdir()
        t0 = time.perf_counter()
        results = run_suite(
            suite,
            RunConfig(method=method),
            Path(tmp) / "r.json",
            workers=workers,
            batch=batch,
            task_fn=functools.partial(counted_task, str(segments)),
            batch_fn=functools.partial(counted_batch, str(segments)),
        )
        wall = time.perf_counter() - t0
        waste = waste_figures(read_segments(segments))
    return {
        "tasks": n_tasks,
        "workers": workers,
        "method": method,
        "seed": seed,
        "batch": "default" if batch is None else batch,
        "wall_time_s": wall,
        "converged": sum(r.get("status") == "converged" for r in results),
        "errors": sum(r.get("status") == "error" for r in results),
        **waste,
    }


def format_batched(loops: dict | None, suite: dict | None) -> list[str]:
    """The lines of the batched figures in :func:`vsdrake.app.bench.format_bench`: one table
    row per method and M (``-`` where a loop is unavailable), then the suite's wall time."""

    def us(x):
        return "        -" if x is None else f"{x:9.1f}"

    lines = []
    if loops:
        lines.append("batched loops [us per task-step]   M      drake      numpy   drake/numpy")
        notes = set()
        for method, rows in loops.items():
            for M, r in rows.items():
                ratio = r.get("ratio_drake_over_numpy")
                lines.append(
                    f"  {method:31s} {M:>5s} {us(r.get('drake_us_per_task_step'))}  "
                    f"{us(r.get('numpy_us_per_task_step'))}   "
                    + ("-" if ratio is None else f"{ratio:.2f}")
                )
                notes |= {r[k] for k in ("drake_unavailable", "numpy_unavailable") if k in r}
        lines += [f"  (-: {n})" for n in sorted(notes)]
    if suite:
        lines.append(
            f"suite end to end: {suite['tasks']} random tasks ({suite['method']}) in "
            f"{suite['wall_time_s']:.1f} s wall with {suite['workers']} worker(s), "
            f"batch {suite['batch']}: {suite['converged']} converged, "
            f"{suite['errors']} error(s)"
        )
        if "waste_ratio" in suite:
            lines.append(
                f"  waste ratio {suite['waste_ratio']:.3f} (task-frames stepped per "
                f"task-frame needed, 1.0: none; {suite['task_frames_stepped']} / "
                f"{suite['task_frames_needed']}, {suite['simulated_batches']} "
                f"batch(es), {suite['compactions']} compaction(s); without compaction "
                f"{suite['waste_ratio_without_compaction']:.3f})"
            )
    return lines
