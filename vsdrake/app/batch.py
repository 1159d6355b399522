"""Run a task suite in parallel through a ``concurrent.futures.Executor``, streaming results.

:func:`run_suite` is what ``vsdrake run`` executes. The tasks are cut into batches
(:func:`vsdrake.app.batching.plan_jobs`, ``batch=M``: tasks that may share one simulation,
at most M per batch; the arm, the rendered camera and ``--meshcat`` run one task at a time);
each batch is one job, a call of a batch function (by default
:func:`vsdrake.app.task_batch.run_tasks`) on a copy of the suite holding the batch's tasks, and
a batch of one is a call of the task function (by default
:func:`vsdrake.app.runner.run_task`). The jobs are submitted to

* a local :class:`~concurrent.futures.ProcessPoolExecutor` of ``workers`` processes
  (``spawn`` start method: no fork of a process holding Drake or threads), the default;
* a Dask cluster (``scheduler="tcp://host:8786"``): ``distributed.Client(address)
  .get_executor()``, a ``concurrent.futures``-compatible executor (``pip install
  'vsdrake[dask]'``; the workers must be able to import vsdrake);
* any executor the caller passes (``executor=``; the caller owns and shuts it down);
* or, with ``workers=0``, the calling process itself (debugging, profiling).

At most as many jobs as the executor has worker slots are *in flight* (submitted, not yet
finished) at any time, so in-flight means running, and an interruption loses at most those
jobs' tasks. The results of a batch arrive together: they are streamed one line each, then
``on_result`` is called for each with ``n_done`` counting the whole batch (so the stream
always holds ``n_done`` new lines when it is called).

Results
    A result depends only on ``(task, config)``: the numbers are the same whatever the
    executor, the number of workers and the batch size, and the final JSON ``OUT``
    (``{"results": [...]}``) is always in task order. Every finished result is appended to
    the JSON Lines stream :func:`stream_path` (``OUT.jsonl`` for ``OUT.json``) as soon as it
    is known (flushed and fsync'ed), so an interrupted run or a killed worker loses only the
    tasks in flight.

Failures
    A task function that raises gives ``status: error`` with ``"TypeName: message"``; the
    other tasks still run. A failure of the executor itself (the task produced no result)
    gives ``status: error`` and ``executor_error: true``. A local worker process that dies
    (killed, segfault, out of memory) breaks the whole process pool
    (``BrokenProcessPool``): the tasks that were in flight (those of a batch too) are
    **resubmitted once** on a fresh pool, each running *alone* so that a task that kills its
    worker again is the only one blamed; a task whose worker dies twice is recorded as an
    executor error. A batch that fails otherwise (its batch function raised, the executor
    failed it) is retried task by task, each task its own job. Dask reschedules tasks of a
    lost worker itself; its ``KilledWorker`` (after ``distributed.scheduler.allowed-failures``
    losses) fails a batch (retried task by task) or is recorded as a task's executor error.

Resume and one writer
    The stream is locked (``flock``) while a run writes it; a second run on the same OUT is
    refused (:class:`~vsdrake.app.stream.StreamBusy`). Every line carries the task's
    fingerprint and the run settings. With ``resume=True`` the stream is read back (a
    truncated last line is skipped) and a result is kept only if its fingerprint matches (same
    task content, same settings) and it is not an executor error; task errors are kept
    (delete their lines to rerun them). New results are appended; lines already written are
    never rewritten. Without ``resume`` a stream holding results is refused unless
    ``overwrite=True`` (an interrupted run's results are never erased silently).
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections import deque
from collections.abc import Callable
from concurrent.futures import (
    FIRST_COMPLETED,
    CancelledError,
    Executor,
    wait,
)
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path

from vsdrake.app.batching import (
    BatchFn,
    TaskFn,
    call_batch,
    call_task,
    error_result,
    plan_jobs,
    resolve_batch_fn,
)
from vsdrake.app.runner import RunConfig, run_task
from vsdrake.app.stream import (
    ResultStream,
    ResumePlan,
    fingerprint,
    plan_resume,
    read_stream,
    run_settings,
    stream_path,
)
from vsdrake.app.workers import TASKS_PER_WORKER_PROCESS
from vsdrake.app.workers import InlineExecutor as _InlineExecutor
from vsdrake.app.workers import dask_executor as _dask_executor
from vsdrake.app.workers import process_pool as _process_pool
from vsdrake.app.workers import terminate_workers as _terminate_workers
from vsdrake.jsonio import write_json
from vsdrake.tasks import TaskSuite

__all__ = [
    "run_suite", "stream_path", "read_stream", "StreamHasResults", "TaskFn", "BatchFn",
    "ResultCallback", "StartCallback",
]

log = logging.getLogger(__name__)

#: ``on_result(n_done, n_total, result)``, called in the calling process for each new result
#: (``n_total``: the tasks run this time, ``n_done``: those of them finished).
ResultCallback = Callable[[int, int, dict], None]
#: ``on_start(n_tasks, resume_plan)``, called once the stream is locked, before any task runs.
StartCallback = Callable[[int, ResumePlan], None]


class StreamHasResults(ValueError):
    """The stream holds results of an earlier run, and neither resume nor overwrite was asked."""


class _Sink:
    """The results known so far: appends each new one to the locked stream, with the task's
    fingerprint and the run settings (see :mod:`vsdrake.app.stream`)."""

    def __init__(self, stream: ResultStream, known: dict[str, dict], fingerprints: dict,
                 settings: dict, total: int, on_result: ResultCallback | None):
        self.stream, self.known, self.fingerprints = stream, known, fingerprints
        self.settings, self.total, self.on_result, self.done = settings, total, on_result, 0

    def add(self, *results: dict) -> None:
        """Stream ``results`` (those of one job), then report each (``n_done``: all of them)."""
        names = []
        for result in results:
            result = dict(result, fingerprint=self.fingerprints[result["name"]],
                          settings=self.settings)
            self.known[result["name"]] = self.stream.add(result)  # exactly what a resume reads
            names.append(result["name"])
            log.debug("%s: %s", result["name"], result.get("status"))
        self.done += len(names)
        if self.on_result is not None:
            for name in names:
                self.on_result(self.done, self.total, self.known[name])


def _schedule(
    suite: TaskSuite,
    jobs: list[tuple[int, ...]],
    config: RunConfig,
    fns: tuple[TaskFn, BatchFn],
    sink: _Sink,
    new_executor: Callable[[], Executor] | None,
    executor: Executor,
    slots: int,
) -> None:
    """Run ``jobs`` (tuples of task indices: one task, or a batch) on ``executor``, at most
    ``slots`` in flight, recording every task's outcome in ``sink``; replaces a broken process
    pool (if ``new_executor``). A failed batch is retried as one job per task."""
    task_fn, batch_fn = fns
    pending, in_flight = deque(jobs), {}
    deaths: dict[int, int] = {}  # task index -> worker deaths while it was in flight
    idle_breaks = 0  # consecutive pool breaks with no task in flight
    tasks = suite.tasks

    def died(job) -> bool:  # a job of a task whose worker died runs alone (never a batch)
        return any(deaths.get(i) for i in job)

    def submit(job: tuple[int, ...]) -> None:
        part = replace(suite, tasks=tuple(tasks[i] for i in job))
        if len(job) == 1:
            f = executor.submit(call_task, task_fn, part, tasks[job[0]], config)
        else:
            f = executor.submit(call_batch, batch_fn, part, part.tasks, config)
        in_flight[f] = job

    def harvest(futures) -> list[tuple[int, ...]]:
        broken = []
        for f in sorted(futures, key=lambda f: in_flight[f][0]):
            job = in_flight.pop(f)
            err = CancelledError("the future was cancelled") if f.cancelled() else f.exception()
            if err is None:
                sink.add(*([f.result()] if len(job) == 1 else f.result()))
            elif isinstance(err, BrokenProcessPool):
                broken.append(job)
            elif isinstance(err, Exception) and len(job) > 1:
                log.warning("a batch of %d task(s) (%s ...) failed: %s: %s; retrying its "
                            "tasks one by one", len(job), tasks[job[0]].name,
                            type(err).__name__, err)
                pending.extendleft((i,) for i in reversed(job))
            elif isinstance(err, Exception):
                msg = f"executor failed: {type(err).__name__}: {err}"
                log.warning("task %s: %s", tasks[job[0]].name, msg)
                sink.add(error_result(suite, tasks[job[0]], config, msg, True))
            else:  # KeyboardInterrupt or SystemExit inside a worker
                raise err
        return broken

    try:
        while pending or in_flight:
            alone = any(died(job) for job in in_flight.values())
            submit_failed = False
            while pending and len(in_flight) < slots and not alone:
                if died(pending[0]) and in_flight:
                    break  # a task whose worker died runs alone
                job = pending.popleft()
                alone = died(job)
                try:
                    submit(job)
                except BrokenProcessPool:
                    pending.appendleft(job)
                    submit_failed = True
                    break
            done = wait(in_flight, return_when=FIRST_COMPLETED)[0] if in_flight else set()
            broken = harvest(done)
            if not broken and not submit_failed:
                continue
            broken += harvest(wait(in_flight)[0])  # all of them fail once the pool breaks
            idle_breaks = 0 if broken else idle_breaks + 1
            retry = 0
            for i in sorted((i for job in broken for i in job), reverse=True):
                deaths[i] = deaths.get(i, 0) + 1
                if deaths[i] >= 2 or new_executor is None:
                    msg = (
                        "executor failed: a worker process died while this task was "
                        f"running ({deaths[i]} time(s); BrokenProcessPool): killed, "
                        "crashed or out of memory"
                    )
                    log.warning("task %s: %s", tasks[i].name, msg)
                    sink.add(error_result(suite, tasks[i], config, msg, True))
                else:
                    pending.appendleft((i,))
                    retry += 1
            if new_executor is None or idle_breaks >= 3:
                for job in pending:
                    for i in job:
                        msg = "executor failed: the process pool broke (BrokenProcessPool)"
                        sink.add(error_result(suite, tasks[i], config, msg, True))
                return
            log.warning(
                "a worker process died; resubmitting %d task(s) on a fresh pool, each alone", retry
            )
            executor.shutdown(wait=False, cancel_futures=True)
            executor = new_executor()
    except BaseException:  # KeyboardInterrupt, SIGTERM: stop the workers, keep the stream
        if new_executor is not None:
            _terminate_workers(executor)
        raise
    finally:
        if new_executor is not None:
            executor.shutdown(wait=not in_flight, cancel_futures=True)


def run_suite(
    suite: TaskSuite,
    config: RunConfig,
    out: str | os.PathLike,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    executor: Executor | None = None,
    max_in_flight: int | None = None,
    task_fn: TaskFn = run_task,
    on_result: ResultCallback | None = None,
    on_start: StartCallback | None = None,
    batch: int | None = None,
    batch_fn: BatchFn | None = None,
) -> list[dict]:
    """Run every task of ``suite``; write ``OUT.jsonl`` as results come and ``OUT`` at the end.

    Parameters
    ----------
    suite : the tasks.
    config : run settings shared by all tasks (part of every result's fingerprint).
    out : final JSON file ``{"results": [...]}`` (task order); the stream is
        :func:`stream_path` ``(out)``, locked while this runs.
    workers : local worker processes (``0``: run in the calling process); ignored when
        ``scheduler`` or ``executor`` is given.
    scheduler : Dask scheduler address (``"tcp://host:8786"``), or None.
    resume : keep the results already in the stream whose fingerprint matches (same task
        content, same settings); run the others (:func:`vsdrake.app.stream.plan_resume`).
    overwrite : without ``resume``, empty a stream that holds results (otherwise refused).
    executor : a ``concurrent.futures.Executor`` to use instead (not shut down here; a
        broken one is not replaced).
    max_in_flight : jobs (tasks or batches) submitted at once (default: the executor's
        worker slots).
    task_fn : picklable ``task_fn(suite, task, config) -> dict`` (default :func:`run_task`),
        for the jobs of one task.
    on_result : called as ``on_result(n_done, n_total, result)`` for each new result (the
        results of a batch come together: ``n_done`` counts all of them).
    on_start : called as ``on_start(len(suite), resume_plan)`` before the first task runs.
    batch : largest batch (>= 1; 1: every task alone); None: ``min(256, ceil(tasks to run /
        slots))`` (:func:`vsdrake.app.batching.plan_jobs`). Not part of the fingerprints:
        a result does not depend on it.
    batch_fn : picklable ``batch_fn(suite, tasks, config) -> [dict, ...]`` for the jobs of
        several tasks (default: :func:`~vsdrake.app.runner.run_tasks` with the default
        ``task_fn``, else ``task_fn`` on each task in turn).

    Returns
    -------
    list of dict
        One result per task, in task order, equal to the final JSON's ``results``.

    Raises
    ------
    ValueError
        ``workers < 0``; ``batch < 1``; ``--out`` ending in ``.jsonl``;
        :class:`StreamHasResults`.
    vsdrake.app.stream.StreamBusy
        Another process is writing the same stream.
    """
    if workers < 0:
        raise ValueError(f"workers must be >= 0, got {workers}")
    if max_in_flight is not None and max_in_flight < 1:
        raise ValueError(f"max_in_flight must be >= 1, got {max_in_flight}")
    if batch is not None and (isinstance(batch, bool) or int(batch) != batch or batch < 1):
        raise ValueError(f"--batch must be an integer >= 1, got {batch}")
    fns = (task_fn, resolve_batch_fn(task_fn, batch_fn))
    out = Path(out)
    with ResultStream(stream_path(out)) as stream:
        found = stream.read()
        if resume:
            plan = plan_resume(suite, config, found)
        else:
            if found and not overwrite:
                raise StreamHasResults(
                    f"{stream.path} holds {len(found)} result(s) of an earlier run: use "
                    "--resume to keep them and run the rest, --overwrite to start afresh, or "
                    "another --out"
                )
            stream.truncate()
            plan = ResumePlan(rerun=dict.fromkeys(suite.names, "no result"))
        stream.start_line()
        if resume:
            log.info("%s", plan.summary())
        if on_start is not None:
            on_start(len(suite), plan)
        todo = [i for i, t in enumerate(suite.tasks) if t.name in plan.rerun]
        prints = {t.name: fingerprint(suite, t, config) for t in suite.tasks}
        sink = _Sink(stream, dict(plan.reused), prints, run_settings(config), len(todo),
                     on_result)
        if todo:
            with contextlib.ExitStack() as stack:
                new, ex, slots = None, None, workers
                if executor is not None:
                    ex = executor
                    slots = getattr(executor, "_max_workers", None) or os.cpu_count() or 1
                elif scheduler is not None:
                    ex, slots = stack.enter_context(_dask_executor(scheduler))
                elif workers == 0:
                    ex, slots = _InlineExecutor(), 1
                slots = max_in_flight or slots
                jobs = plan_jobs(suite, todo, config, batch, slots)
                largest = max(map(len, jobs))
                log.info("%d task(s) in %d job(s), batches of up to %d", len(todo), len(jobs),
                         largest)
                if ex is None:  # local processes, each replaced after ~100 tasks (a batch is
                    # one diagram, freed when it ends: at least 4 batches per process, so
                    # a run's few large batches do not each pay a new process's start-up)
                    per_child = max(4, TASKS_PER_WORKER_PROCESS // largest)
                    new = lambda: _process_pool(workers, per_child)  # noqa: E731
                    ex = new()
                _schedule(suite, jobs, config, fns, sink, new, ex, slots)
        results = [sink.known[name] for name in suite.names]
        write_json(out, {"results": results})
    return results
