"""Batches of ``vsdrake run``/``sweep``: which tasks share one simulation, and the jobs that
run them on an executor (:func:`vsdrake.app.batch.run_suite` schedules them).

Grouping
    :func:`plan_jobs` groups the tasks to run by their batch key
    (:func:`vsdrake.app.runner.batchable`: tasks of one batch share the number of target
    points and the controller settings; None, e.g. the arm, the rendered camera or
    ``--meshcat``: the task runs alone), keeps task order within a group, and cuts every group
    into ``ceil(n / M)`` contiguous batches of at most ``M`` tasks whose sizes differ by at
    most one. The jobs are ordered by their first task.
Default size
    :func:`default_batch_size`: ``min(MAX_DEFAULT_BATCH, ceil(batchable tasks / slots))``, one
    batch per worker slot for small suites, batches of at most 256 for large ones.
Jobs
    A job of one task is :func:`call_task` (``task_fn``, default
    :func:`~vsdrake.app.runner.run_task`); a job of several is :func:`call_batch`
    (``batch_fn``, default :func:`~vsdrake.app.runner.run_tasks`), which raises if the batch
    fails as a whole (the scheduler then retries its tasks one by one). Both are module-level
    functions of picklable arguments: any ``concurrent.futures.Executor`` (processes, Dask,
    inline) runs them. The batch size never changes a result, so it is not part of a result's
    fingerprint (:mod:`vsdrake.app.stream`).
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable, Sequence

from vsdrake.app.runner import RunConfig, run_task
from vsdrake.app.task_batch import batchable, run_tasks
from vsdrake.app.workers import logged_warnings
from vsdrake.sim.metrics import task_geometry
from vsdrake.tasks import Task, TaskSuite

__all__ = ["MAX_DEFAULT_BATCH", "TaskFn", "BatchFn", "default_batch_size", "plan_jobs",
           "resolve_batch_fn", "call_task", "call_batch", "run_each", "error_result",
           "batch_note"]

log = logging.getLogger(__name__)

#: ``task_fn(suite, task, config) -> result dict``; picklable (a module-level function).
TaskFn = Callable[[TaskSuite, Task, RunConfig], dict]
#: ``batch_fn(suite, tasks, config) -> [result dict per task, in order]``; picklable.
BatchFn = Callable[[TaskSuite, Sequence[Task], RunConfig], list]

#: Largest batch chosen by default (:func:`default_batch_size`).
MAX_DEFAULT_BATCH = 256


def default_batch_size(n_tasks: int, slots: int) -> int:
    """``min(MAX_DEFAULT_BATCH, ceil(n_tasks / slots))``, at least 1: the batch size used when
    none is given, for ``n_tasks`` batchable tasks on ``slots`` worker slots."""
    return max(1, min(MAX_DEFAULT_BATCH, math.ceil(n_tasks / max(1, slots))))


def _cut(indices: list[int], size: int) -> list[tuple[int, ...]]:
    """``indices`` in ``ceil(n / size)`` contiguous pieces of near-equal length (<= size)."""
    k = math.ceil(len(indices) / size)
    bounds = [round(j * len(indices) / k) for j in range(k + 1)]
    return [tuple(indices[a:b]) for a, b in zip(bounds, bounds[1:], strict=False)]


def plan_jobs(suite: TaskSuite, todo: Sequence[int], config: RunConfig, batch: int | None,
              slots: int) -> list[tuple[int, ...]]:
    """The jobs that run tasks ``todo`` (indices into ``suite.tasks``): tuples of task
    indices, one tuple per job (see the module docstring).

    Parameters
    ----------
    batch : largest batch (``--batch M``, >= 1); None: :func:`default_batch_size`.
    slots : worker slots (for the default size).
    """
    if batch is not None and (isinstance(batch, bool) or int(batch) != batch or batch < 1):
        raise ValueError(f"--batch must be an integer >= 1, got {batch}")
    groups: dict[object, list[int]] = {}
    jobs: list[tuple[int, ...]] = []
    for i in todo:
        key = _key(suite, suite.tasks[i], config)
        if key is None:
            jobs.append((i,))
        else:
            groups.setdefault(key, []).append(i)
    n_batchable = sum(len(g) for g in groups.values())
    size = default_batch_size(n_batchable, slots) if batch is None else int(batch)
    for indices in groups.values():
        jobs += _cut(indices, size)
    jobs.sort(key=lambda job: job[0])
    return jobs


def _key(suite: TaskSuite, task: Task, config: RunConfig):
    try:
        return batchable(suite, task, config)
    except Exception as err:  # noqa: BLE001 - the task runs alone; its run says what is wrong
        log.debug("task %s runs alone: %s", task.name, err)
        return None


def batch_note(config: RunConfig, batch: int | None) -> str | None:
    """Why ``--batch M`` (M > 1) has no effect with these settings, or None."""
    if batch is None or batch <= 1:
        return None
    why = [what for what, on in (("--plant arm", config.plant == "arm"),
                                 ("--camera rendered", config.camera == "rendered"),
                                 ("--meshcat", bool(config.meshcat))) if on]
    if not why:
        return None
    return f"--batch {batch}: every task runs alone with {' and '.join(why)}"


def error_result(suite: TaskSuite, task: Task, config: RunConfig, message: str,
                 executor_error: bool) -> dict:
    """The result of a task that produced none (``status: error``), with its geometry."""
    r = {
        "name": task.name,
        "method": config.method,
        "status": "error",
        "message": message,
        "converged": False,
        "wall_time_s": math.nan,
    }
    if executor_error:
        r["executor_error"] = True
    r.update(task_geometry(task.X_OC_initial, task.X_OC_desired, suite.points_O))
    return r


def call_task(task_fn: TaskFn, suite: TaskSuite, task: Task, config: RunConfig) -> dict:
    """Run one task in a worker; an exception of ``task_fn`` becomes an error result, so any
    exception that leaves a future is the executor's."""
    try:
        with logged_warnings(task.name):
            result = dict(task_fn(suite, task, config))
    except Exception as err:  # noqa: BLE001 - recorded; the other tasks still run
        log.warning("task %s raised: %s: %s", task.name, type(err).__name__, err)
        return error_result(suite, task, config, f"{type(err).__name__}: {err}", False)
    result.setdefault("name", task.name)
    return result


def run_each(task_fn: TaskFn, suite: TaskSuite, tasks: Sequence[Task],
             config: RunConfig) -> list[dict]:
    """A ``batch_fn`` made of a ``task_fn``: the tasks one by one (:func:`call_task`)."""
    return [call_task(task_fn, suite, t, config) for t in tasks]


def resolve_batch_fn(task_fn: TaskFn, batch_fn: BatchFn | None) -> BatchFn:
    """``batch_fn``, or by default :func:`run_tasks` for :func:`run_task` and the tasks one by
    one (:func:`run_each`) for any other ``task_fn``."""
    if batch_fn is not None:
        return batch_fn
    return run_tasks if task_fn is run_task else functools.partial(run_each, task_fn)


def _label(tasks: Sequence[Task]) -> str:
    names = [t.name for t in tasks]
    return ", ".join(names) if len(names) <= 3 else f"{names[0]} ... {names[-1]}"


def call_batch(batch_fn: BatchFn, suite: TaskSuite, tasks: Sequence[Task],
               config: RunConfig) -> list[dict]:
    """Run one batch in a worker (``suite``: the batch's tasks only, so that little is sent):
    one result per task, in order (named after its task).

    Raises
    ------
    Exception
        Whatever ``batch_fn`` raised, or ``RuntimeError`` if it did not return one result
        dict per task in order: the batch failed as a whole, its tasks are retried alone.
    """
    label = f"batch of {len(tasks)} ({_label(tasks)})"
    with logged_warnings(label):
        results = list(batch_fn(suite, tasks, config))
    if len(results) != len(tasks) or not all(isinstance(r, dict) for r in results):
        raise RuntimeError(f"{label}: the batch function returned {len(results)} result(s), "
                           f"not one dict per task")
    out = []
    for task, result in zip(tasks, results, strict=True):
        result = dict(result)
        if result.setdefault("name", task.name) != task.name:
            raise RuntimeError(f"{label}: result {result['name']!r} where {task.name!r} was "
                               "expected (results must be in task order)")
        out.append(result)
    return out
