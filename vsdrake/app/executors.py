"""Run a task suite in parallel through a ``concurrent.futures.Executor``, streaming results.

:func:`run_suite` is what ``vsdrake run`` executes. The tasks are cut into batches
(:func:`plan_jobs`, ``batch=M``: tasks that may share one simulation, at most M per batch;
the arm, the rendered camera and ``--meshcat`` run one task at a time); each batch is one
job, a call of a batch function (by default :func:`vsdrake.app.run.run_tasks`) on a copy of
the suite holding the batch's tasks, and a batch of one is a call of the task function (by
default :func:`vsdrake.app.run.run_task`). The jobs are submitted to

* a local :class:`~concurrent.futures.ProcessPoolExecutor` of ``workers`` processes
  (``spawn`` start method: no fork of a process holding Drake or threads), the default
  (:func:`process_pool`);
* a Dask cluster (``scheduler="tcp://host:8786"``, or the path of a scheduler file):
  ``distributed.Client(address).get_executor()``, a ``concurrent.futures``-compatible
  executor (``pip install 'vsdrake[dask]'``; the workers must be able to import vsdrake);
* any executor the caller passes (``executor=``; the caller owns and shuts it down);
* or, with ``workers=0``, the calling process itself (:class:`InlineExecutor`: debugging,
  profiling).

At most as many jobs as the executor has worker slots are *in flight* (submitted, not yet
finished) at any time, so in-flight means running, and an interruption loses at most those
jobs' tasks. The results of a batch arrive together: they are streamed one line each, then
``on_result`` is called for each with ``n_done`` counting the whole batch (so the stream
always holds ``n_done`` new lines when it is called).

Batches
    :func:`~vsdrake.app.batching.plan_jobs` groups the tasks to run by their batch key
    (:func:`vsdrake.app.run.batch_key`: tasks of one batch share the number of target
    points and the controller settings; None: the task runs alone), sorts every group by
    expected simulated time and cuts it into contiguous batches (``--batch M``: at most M
    tasks, near-equal sizes; by default batches of about the same expected cost); the jobs
    are submitted longest expected cost first (:mod:`vsdrake.app.batching`). The batches
    never change a result, so they are not part of a result's fingerprint
    (:mod:`vsdrake.app.stream`).

Results
    A result depends only on ``(task, config)``: the numbers are the same whatever the
    executor, the number of workers and the batch size, and the final JSON ``OUT``
    (``{"results": [...]}``) is always in task order. Every finished result is appended to
    the JSON Lines stream :func:`~vsdrake.app.stream.stream_path` (``OUT.jsonl`` for
    ``OUT.json``) as soon as it is known (flushed and fsync'ed), so an interrupted run or a
    killed worker loses only the tasks in flight.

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

Worker processes
    A local worker (:func:`init_worker`, the pool's initializer) exits when the process that
    started it dies, however it dies (``kill -9`` included): on Linux the kernel sends it
    ``SIGTERM`` (``prctl(PR_SET_PDEATHSIG)``), and on every system a daemon thread checks
    once per :data:`WATCHDOG_PERIOD_S` that its parent is still the process that started it,
    and exits otherwise. It logs at the parent's level with the parent's format
    (:data:`LOG_FORMAT`), so its warnings reach the user through ``logging``
    (:func:`logged_warnings` adds the task's name to Python warnings).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import (
    FIRST_COMPLETED,
    CancelledError,
    Executor,
    Future,
    ProcessPoolExecutor,
    wait,
)
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path

from vsdrake.app.batching import (
    MAX_DEFAULT_BATCH,
    batch_note,
    check_batch,
    default_batch_size,
    plan_jobs,
)
from vsdrake.app.outputs import RunOutputs, check_task_files
from vsdrake.app.run import error_result, run_task, run_tasks
from vsdrake.app.stream import (
    ResultStream,
    ResumePlan,
    StreamHasResults,
    lock_path,
    run_settings,
    stream_path,
    write_final,
)
from vsdrake.app.timeouts import JobClock
from vsdrake.setup.config import RunConfig
from vsdrake.sim.result import TaskResult
from vsdrake.tasks import Task, TaskSuite

__all__ = [
    "run_suite", "StreamHasResults", "TaskFn", "BatchFn", "ResultCallback", "StartCallback",
    "MAX_DEFAULT_BATCH", "default_batch_size", "plan_jobs", "batch_note", "job_functions",
    "call_task", "call_batch", "run_each", "init_worker", "logged_warnings", "LOG_FORMAT",
    "WATCHDOG_PERIOD_S", "InlineExecutor", "WorkerPool", "process_pool", "terminate_workers",
    "dask_executor", "TASKS_PER_WORKER_PROCESS",
]

log = logging.getLogger(__name__)

#: ``task_fn(suite, task, config) -> result`` (a dict or a :class:`TaskResult`); picklable.
TaskFn = Callable[[TaskSuite, Task, RunConfig], dict | TaskResult]
#: ``batch_fn(suite, tasks, config) -> [result per task, in order]``; picklable.
BatchFn = Callable[[TaskSuite, Sequence[Task], RunConfig], list]
#: ``on_result(n_done, n_total, result)``, called in the calling process for each new result
#: (``n_total``: the tasks run this time, ``n_done``: those of them finished).
ResultCallback = Callable[[int, int, dict], None]
#: ``on_start(n_tasks, resume_plan)``, called once the stream is locked, before any task runs.
StartCallback = Callable[[int, ResumePlan], None]

# --- worker processes -----------------------------------------------------------------------

#: How often a worker checks that its parent is alive [s] (the fallback to PDEATHSIG).
WATCHDOG_PERIOD_S = 0.5
#: The format of ``vsdrake`` log lines, in the main process and in the workers.
LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"
#: A worker process is replaced after about this many tasks (after one job if its batches are
#: larger): Drake keeps every Python system that declares event callbacks alive (about 1.3 MB
#: per closed loop), so this bounds the memory of long runs at the cost of one process start
#: (~0.5 s) per this many tasks.
TASKS_PER_WORKER_PROCESS = 100
_PR_SET_PDEATHSIG = 1


def _set_parent_death_signal() -> bool:
    """Ask the Linux kernel to send SIGTERM to this process when its parent dies."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int) -> None:
    while True:
        if os.getppid() != parent_pid:  # re-parented: the parent is gone
            os._exit(1)
        time.sleep(WATCHDOG_PERIOD_S)


def init_worker(parent_pid: int, log_level: int) -> None:
    """Initializer of a local worker process (see the module docstring).

    Parameters
    ----------
    parent_pid : int
        The process that started the pool.
    log_level : int
        Its ``vsdrake`` logging level.
    """
    _set_parent_death_signal()
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)  # a closed terminal: the parent stops us
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True,
                     name="vsdrake-parent-watchdog").start()
    logging.basicConfig(level=log_level, format=LOG_FORMAT)


@contextlib.contextmanager
def logged_warnings(task_name: str) -> Iterator[None]:
    """Python warnings raised inside the block are logged once each, naming the task.

    Parameters
    ----------
    task_name : str
        Named in the log lines.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            seen = set()
            for w in caught:
                text = f"{w.category.__name__}: {w.message}"
                if text not in seen:
                    seen.add(text)
                    log.warning("task %s: %s", task_name, text)


class InlineExecutor(Executor):
    """Runs each call in ``submit`` itself (``workers=0``): one code path for every mode."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        """Call ``fn(*args, **kwargs)`` now; its result or exception in a done future."""
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except Exception as err:  # noqa: BLE001 - delivered through the future
            f.set_exception(err)
        return f


class WorkerPool(ProcessPoolExecutor):
    """A ``ProcessPoolExecutor`` whose manager thread watches every worker it has spawned.

    ``ProcessPoolExecutor.submit`` (CPython 3.9-3.13) wakes the pool's manager thread
    *before* it spawns the worker for the new job. The manager thread can then re-enter its
    wait on the workers' sentinels without the new worker's, and a death of that worker
    (SIGKILL, out of memory) goes unseen until some other worker returns a result: a pool
    whose other worker holds a long task hangs as long. Here every submit wakes the manager
    thread once more after the worker is registered.
    """

    def submit(self, fn, /, *args, **kwargs) -> Future:
        """``ProcessPoolExecutor.submit``, then wake the manager thread (see the class)."""
        future = super().submit(fn, *args, **kwargs)
        with self._shutdown_lock:  # the manager closes its wake-up pipe under this lock
            wakeup = getattr(self, "_executor_manager_thread_wakeup", None)
            if wakeup is not None and not self._broken:
                wakeup.wakeup()
        return future


def process_pool(workers: int, jobs_per_child: int = TASKS_PER_WORKER_PROCESS
                 ) -> ProcessPoolExecutor:
    """Spawned workers that die with this process (:func:`init_worker`).

    Parameters
    ----------
    workers : int
        Worker processes.
    jobs_per_child : int
        Jobs after which a worker is replaced.

    Returns
    -------
    ProcessPoolExecutor
    """
    return WorkerPool(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        max_tasks_per_child=jobs_per_child,
        initializer=init_worker,
        initargs=(os.getpid(), logging.getLogger("vsdrake").getEffectiveLevel()),
    )


def terminate_workers(executor: Executor) -> None:
    """Stop the worker processes of a local pool now (on an interruption): their tasks'
    results would be lost anyway, and the interpreter would otherwise wait for them.

    Parameters
    ----------
    executor : Executor
        A :func:`process_pool` (anything else: nothing to stop).
    """
    for proc in list((getattr(executor, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            proc.terminate()


@contextlib.contextmanager
def dask_executor(address: str) -> Iterator[tuple[Executor, int]]:
    """A Dask cluster's ``concurrent.futures`` executor and its worker threads (slots).

    Parameters
    ----------
    address : str
        The scheduler's address, e.g. ``"tcp://host:8786"``, or the path of an existing
        scheduler file (``dask scheduler --scheduler-file PATH``: JSON with the address).

    Yields
    ------
    tuple of (Executor, int)

    Raises
    ------
    ImportError
        dask.distributed is not installed.
    """
    try:
        from distributed import Client
    except ImportError as err:
        raise ImportError(
            "--scheduler needs dask.distributed: pip install 'vsdrake[dask]'"
        ) from err
    if Path(address).is_file():
        client = Client(scheduler_file=address)
    else:
        client = Client(address)
    try:
        slots = max(1, sum(client.nthreads().values()))
        log.info("Dask scheduler %s: %d worker thread(s)", address, slots)
        yield client.get_executor(pure=False), slots
    finally:
        client.close()


# --- jobs -----------------------------------------------------------------------------------


def _entry(result) -> dict:
    """A result as a results-file entry (a :class:`TaskResult` or a task function's dict)."""
    return result.to_json() if isinstance(result, TaskResult) else dict(result)


def _executor_error(suite: TaskSuite, task: Task, config: RunConfig, message: str) -> dict:
    log.warning("task %s: %s", task.name, message)
    return error_result(suite, task, config, message, executor_error=True).to_json()


def call_task(task_fn: TaskFn, suite: TaskSuite, task: Task, config: RunConfig) -> dict:
    """Run one task in a worker; an exception of ``task_fn`` becomes an error result, so any
    exception that leaves a future is the executor's.

    Parameters
    ----------
    task_fn : TaskFn
        The task function.
    suite : TaskSuite
        The suite (holding the job's task only).
    task : Task
        The task.
    config : RunConfig
        The run's settings.

    Returns
    -------
    dict
        The task's results-file entry.
    """
    try:
        with logged_warnings(task.name):
            result = _entry(task_fn(suite, task, config))
    except Exception as err:  # noqa: BLE001 - recorded; the other tasks still run
        log.warning("task %s raised: %s: %s", task.name, type(err).__name__, err)
        return error_result(suite, task, config, f"{type(err).__name__}: {err}").to_json()
    result.setdefault("name", task.name)
    return result


def run_each(task_fn: TaskFn, suite: TaskSuite, tasks: Sequence[Task],
             config: RunConfig) -> list[dict]:
    """A ``batch_fn`` made of a ``task_fn``: the tasks one by one (:func:`call_task`).

    Parameters
    ----------
    task_fn : TaskFn
        The task function.
    suite : TaskSuite
        The suite.
    tasks : sequence of Task
        The batch's tasks.
    config : RunConfig
        The run's settings.

    Returns
    -------
    list of dict
    """
    return [call_task(task_fn, suite, t, config) for t in tasks]


def job_functions(task_fn: TaskFn | None, batch_fn: BatchFn | None,
                  outputs: RunOutputs | None = None) -> tuple[TaskFn, BatchFn]:
    """The task and batch functions of the jobs.

    Parameters
    ----------
    task_fn : TaskFn or None
        None (or :func:`~vsdrake.app.run.run_task`): :func:`~vsdrake.app.run.run_task`
        writing ``outputs``.
    batch_fn : BatchFn or None
        None: :func:`~vsdrake.app.run.run_tasks` writing ``outputs`` with the default task
        function, else ``task_fn`` on each task in turn (:func:`run_each`).
    outputs : RunOutputs or None
        Where the default functions write their outputs.

    Returns
    -------
    tuple of (TaskFn, BatchFn)
    """
    if task_fn is None or task_fn is run_task:
        task_fn = functools.partial(run_task, outputs=outputs)
        default_batch = functools.partial(run_tasks, outputs=outputs)
    else:
        default_batch = functools.partial(run_each, task_fn)
    return task_fn, batch_fn if batch_fn is not None else default_batch


def _label(tasks: Sequence[Task]) -> str:
    names = [t.name for t in tasks]
    return ", ".join(names) if len(names) <= 3 else f"{names[0]} ... {names[-1]}"


def call_batch(batch_fn: BatchFn, suite: TaskSuite, tasks: Sequence[Task],
               config: RunConfig) -> list[dict]:
    """Run one batch in a worker (``suite``: the batch's tasks only, so that little is sent).

    Parameters
    ----------
    batch_fn : BatchFn
        The batch function.
    suite : TaskSuite
        The suite (holding the batch's tasks).
    tasks : sequence of Task
        The batch's tasks.
    config : RunConfig
        The run's settings.

    Returns
    -------
    list of dict
        One results-file entry per task, in order (named after its task).

    Raises
    ------
    Exception
        Whatever ``batch_fn`` raised, or ``RuntimeError`` if it did not return one result
        per task in order: the batch failed as a whole, its tasks are retried alone.
    """
    label = f"batch of {len(tasks)} ({_label(tasks)})"
    with logged_warnings(label):
        results = list(batch_fn(suite, tasks, config))
    if len(results) != len(tasks) or not all(isinstance(r, dict | TaskResult) for r in results):
        raise RuntimeError(f"{label}: the batch function returned {len(results)} result(s), "
                           f"not one per task")
    out = []
    for task, result in zip(tasks, results, strict=True):
        result = _entry(result)
        if result.setdefault("name", task.name) != task.name:
            raise RuntimeError(f"{label}: result {result['name']!r} where {task.name!r} was "
                               "expected (results must be in task order)")
        out.append(result)
    return out


# --- running a suite ------------------------------------------------------------------------


class _Sink:
    """The results known so far: appends each new one to the locked stream, with the task's
    fingerprint and the run settings (see :mod:`vsdrake.app.stream`)."""

    def __init__(self, stream: ResultStream, known: dict[str, dict], fingerprints: dict,
                 settings: dict, total: int, on_result: ResultCallback | None):
        self.stream, self.known, self.fingerprints = stream, known, fingerprints
        self.settings, self.total, self.on_result, self.done = settings, total, on_result, 0

    def add(self, *results: dict) -> None:
        """Stream ``results`` (those of one job), then report each (``n_done``: all of them)."""
        entries = [dict(result, fingerprint=self.fingerprints[result["name"]],
                        settings=self.settings) for result in results]
        names = [entry["name"] for entry in entries]
        for entry in self.stream.add_all(entries):  # exactly what a resume reads
            self.known[entry["name"]] = entry
            log.debug("%s: %s", entry["name"], entry.get("status"))
        self.done += len(names)
        if self.on_result is not None:
            for name in names:
                self.on_result(self.done, self.total, self.known[name])


class _Scheduler:
    """Runs jobs (tuples of task indices: one task, or a batch) on an executor, at most
    ``slots`` in flight, recording every task's outcome in the sink; replaces a broken process
    pool (if ``new_executor``). A failed batch is retried as one job per task."""

    def __init__(self, suite: TaskSuite, config: RunConfig, fns: tuple[TaskFn, BatchFn],
                 sink: _Sink, new_executor: Callable[[], Executor] | None, executor: Executor,
                 slots: int, task_timeout: float | None = None):
        self.suite, self.config, self.fns, self.sink = suite, config, fns, sink
        self.new_executor, self.executor, self.slots = new_executor, executor, slots
        # deadlines only on the pools we start (and can replace): vsdrake.app.timeouts
        self.clock = JobClock(suite, config, task_timeout if new_executor else 0)
        self.tasks = suite.tasks
        self.pending: deque = deque()
        self.in_flight: dict = {}
        self.deaths: dict[int, int] = {}  # task index -> worker deaths while it was in flight
        self.idle_breaks = 0  # consecutive pool breaks with no task in flight

    def _died(self, job) -> bool:  # a job of a task whose worker died runs alone
        return any(self.deaths.get(i) for i in job)

    def _submit(self, job: tuple[int, ...]) -> None:
        part = replace(self.suite, tasks=tuple(self.tasks[i] for i in job))
        task_fn, batch_fn = self.fns
        if len(job) == 1:
            f = self.executor.submit(call_task, task_fn, part, self.tasks[job[0]], self.config)
        else:
            f = self.executor.submit(call_batch, batch_fn, part, part.tasks, self.config)
        self.in_flight[f] = job
        self.clock.start(f, job)

    def _fill(self) -> bool:
        """Submit pending jobs while slots are free; True if the pool broke on a submit."""
        alone = any(self._died(job) for job in self.in_flight.values())
        while self.pending and len(self.in_flight) < self.slots and not alone:
            if self._died(self.pending[0]) and self.in_flight:
                break  # a task whose worker died runs alone
            job = self.pending.popleft()
            alone = self._died(job)
            try:
                self._submit(job)
            except BrokenProcessPool:
                self.pending.appendleft(job)
                return True
        return False

    def _harvest(self, futures) -> list[tuple[int, ...]]:
        """Record the finished ``futures``; the jobs a broken pool lost."""
        broken = []
        for f in sorted(futures, key=lambda f: self.in_flight[f][0]):
            job = self.in_flight.pop(f)
            self.clock.finish(f)
            err = CancelledError("the future was cancelled") if f.cancelled() else f.exception()
            first = self.tasks[job[0]]
            if err is None:
                self.sink.add(*([f.result()] if len(job) == 1 else f.result()))
            elif isinstance(err, BrokenProcessPool):
                broken.append(job)
            elif isinstance(err, Exception) and len(job) > 1:
                log.warning("a batch of %d task(s) (%s ...) failed: %s: %s; retrying its "
                            "tasks one by one", len(job), first.name, type(err).__name__, err)
                self.pending.extendleft((i,) for i in reversed(job))
            elif isinstance(err, Exception):
                self.sink.add(_executor_error(self.suite, first, self.config,
                                              f"executor failed: {type(err).__name__}: {err}"))
            else:  # KeyboardInterrupt or SystemExit inside a worker
                raise err
        return broken

    def _recover(self, broken: list[tuple[int, ...]]) -> bool:
        """After a pool broke: resubmit the lost tasks once, each alone, on a fresh pool (a
        task lost twice is an executor error); False: no pool to go on with."""
        self.idle_breaks = 0 if broken else self.idle_breaks + 1
        retry = 0
        for i in sorted((i for job in broken for i in job), reverse=True):
            self.deaths[i] = self.deaths.get(i, 0) + 1
            if self.deaths[i] >= 2 or self.new_executor is None:
                self.sink.add(_executor_error(
                    self.suite, self.tasks[i], self.config,
                    "executor failed: a worker process died while this task was running "
                    f"({self.deaths[i]} time(s); BrokenProcessPool): killed, crashed or out "
                    "of memory"))
            else:
                self.pending.appendleft((i,))
                retry += 1
        if self.new_executor is None or self.idle_breaks >= 3:
            for job in self.pending:
                for i in job:
                    self.sink.add(_executor_error(
                        self.suite, self.tasks[i], self.config,
                        "executor failed: the process pool broke (BrokenProcessPool)"))
            return False
        log.warning("a worker process died; resubmitting %d task(s) on a fresh pool, each "
                    "alone", retry)
        self.executor.shutdown(wait=False, cancel_futures=True)
        self.executor = self.new_executor()
        self.clock.new_pool()
        return True

    def run(self, jobs: list[tuple[int, ...]]) -> None:
        """Run ``jobs`` to the end (an interruption stops the local workers)."""
        self.pending.extend(jobs)
        try:
            while self.pending or self.in_flight:
                submit_failed = self._fill()
                done = wait(self.in_flight, self.clock.wait_s(), FIRST_COMPLETED)[0] if (
                    self.in_flight) else set()
                if not done and self.clock.stop_overdue(
                        self.executor, lambda job: _label([self.tasks[i] for i in job])):
                    continue  # a hung worker: the pool breaks, its jobs run again
                broken = self._harvest(done)
                if not broken and not submit_failed:
                    continue
                broken += self._harvest(wait(self.in_flight)[0])  # all fail once it breaks
                if not self._recover(broken):
                    return
        except BaseException:  # KeyboardInterrupt, SIGTERM: stop the workers, keep the stream
            if self.new_executor is not None:
                terminate_workers(self.executor)
            raise
        finally:
            if self.new_executor is not None:
                self.executor.shutdown(wait=not self.in_flight, cancel_futures=True)


def _check_options(workers: int, max_in_flight: int | None, batch: int | None) -> None:
    if workers < 0:
        raise ValueError(f"workers must be >= 0, got {workers}")
    if max_in_flight is not None and max_in_flight < 1:
        raise ValueError(f"max_in_flight must be >= 1, got {max_in_flight}")
    check_batch(batch)


def _connect(stack: contextlib.ExitStack, scheduler: str) -> tuple[Executor, int]:
    """The Dask executor and its slots, connected before any file is touched."""
    try:
        return stack.enter_context(dask_executor(scheduler))
    except OSError as err:  # unreachable: nothing ran, exit code 2
        raise OSError(err.errno, f"--scheduler {scheduler}: cannot connect: {err}") from None


def _checked_outputs(
    suite: TaskSuite, config: RunConfig, outputs: RunOutputs | None, out: str | os.PathLike
) -> tuple[RunOutputs, Path]:
    """``(outputs, out)`` (None: no outputs; ``out`` a Path), refusing before any file is
    touched outputs the run cannot make and per-task files that clash with the run's."""
    outputs = outputs or RunOutputs()
    outputs.check_for(config)
    out = Path(out)
    check_task_files(
        suite.names,
        config,
        outputs,
        {"--out": out, "stream": stream_path(out), "lock": lock_path(stream_path(out))},
    )
    return outputs, out


def _begin_stream(
    stack: contextlib.ExitStack,
    suite: TaskSuite,
    config: RunConfig,
    out: Path,
    outputs: RunOutputs,
    *,
    resume: bool,
    overwrite: bool,
    on_start: StartCallback | None,
    on_result: ResultCallback | None,
):
    """Lock the stream beside ``out`` (in ``stack``) and begin it: ``out`` removed, the run's
    header streamed, the results a resume keeps known; ``on_start`` called.

    Returns
    -------
    start
        The stream's start (its resume plan and the tasks' fingerprints).
    todo : list of int
        The indices of the tasks to run.
    sink : _Sink
        Where their results go.
    """
    stream = stack.enter_context(ResultStream(stream_path(out), replace_link=overwrite))
    start = stream.begin(
        suite, config, out, resume=resume, overwrite=overwrite, outputs=outputs
    )  # OUT removed, the run's header streamed
    plan = start.plan
    if on_start is not None:
        on_start(len(suite), plan)
    todo = [i for i, t in enumerate(suite.tasks) if t.name in plan.rerun]
    sink = _Sink(
        stream, dict(plan.reused), start.fingerprints, run_settings(config), len(todo), on_result
    )
    return start, todo, sink


def _run_jobs(suite, todo, config, fns, sink, *, outputs, executor, scheduler, workers,
              max_in_flight, batch, task_timeout=None) -> None:
    """Cut ``todo`` into jobs and run them on the chosen executor."""
    with contextlib.ExitStack() as stack:
        new, ex, slots = None, None, workers
        if executor is not None:
            ex = executor
            slots = getattr(executor, "_max_workers", None) or os.cpu_count() or 1
        elif scheduler is not None:
            ex, slots = stack.enter_context(dask_executor(scheduler))
        elif workers == 0:
            ex, slots = InlineExecutor(), 1
        slots = max_in_flight or slots
        jobs = plan_jobs(suite, todo, config, batch, slots, outputs)
        largest = max(map(len, jobs))
        log.info("%d task(s) in %d job(s), batches of up to %d", len(todo), len(jobs), largest)
        if ex is None:  # local processes, each replaced after ~100 tasks (a batch is one
            # diagram, freed when it ends: at least 4 batches per process, so a run's few
            # large batches do not each pay a new process's start-up)
            per_child = max(4, TASKS_PER_WORKER_PROCESS // largest)
            new = functools.partial(process_pool, workers, per_child)
            ex = new()
        _Scheduler(suite, config, fns, sink, new, ex, slots, task_timeout).run(jobs)


def run_suite(suite: TaskSuite, config: RunConfig, out: str | os.PathLike, *,
              outputs: RunOutputs | None = None, workers: int = 1, scheduler: str | None = None,
              resume: bool = False, overwrite: bool = False, executor: Executor | None = None,
              max_in_flight: int | None = None, task_fn: TaskFn | None = None,
              on_result: ResultCallback | None = None, on_start: StartCallback | None = None,
              batch: int | None = None, batch_fn: BatchFn | None = None,
              task_timeout: float | None = None) -> list[dict]:
    """Run every task of ``suite``; write ``OUT.jsonl`` as results come and ``OUT`` at the end.

    Parameters
    ----------
    suite : TaskSuite
        The tasks.
    config : RunConfig
        The run's settings shared by all tasks (part of every result's fingerprint).
    out : str or os.PathLike
        The final JSON file ``{"results": [...]}`` (task order); the stream beside it,
        :func:`~vsdrake.app.stream.stream_path`, is locked while this runs.
    outputs : RunOutputs or None
        Where the default task and batch functions write their outputs (None: nowhere).
    workers : int
        Local worker processes (``0``: the calling process); unused with ``scheduler`` or
        ``executor``.
    scheduler : str or None
        A Dask scheduler's address (``"tcp://host:8786"``).
    resume : bool
        Keep the streamed results whose fingerprint matches; run the others
        (:func:`vsdrake.app.stream.plan_resume`).
    overwrite : bool
        Without ``resume``, empty a stream that holds results (otherwise refused).
    executor : Executor or None
        An executor to use instead (not shut down here; a broken one is not replaced).
    max_in_flight : int or None
        Jobs submitted at once (default: the executor's worker slots).
    task_fn, batch_fn : TaskFn or None, BatchFn or None
        Picklable functions of the jobs of one task and of several (:func:`job_functions`).
    on_result : ResultCallback or None
        ``on_result(n_done, n_total, result)`` per new result (a batch's come together).
    on_start : StartCallback or None
        ``on_start(len(suite), resume_plan)`` before the first task runs.
    batch : int or None
        Largest batch (>= 1); None: :func:`default_batch_size`. Results do not depend on it.
    task_timeout : float or None
        Seconds per task a job may run on a local worker before the worker is taken as hung
        (:mod:`vsdrake.app.timeouts`); None: automatic; 0: no timeout.

    Returns
    -------
    list of dict
        One result per task, in task order, equal to the final JSON's ``results``.

    Raises
    ------
    ValueError
        ``workers < 0``, ``batch < 1``, ``--out`` ending in ``.jsonl``, outputs the run
        cannot make, :class:`StreamHasResults`, :class:`~vsdrake.app.stream.StreamRefused`.
    vsdrake.app.stream.StreamBusy
        Another process is writing the same stream.
    OSError
        The Dask scheduler cannot be reached (nothing was touched).
    vsdrake.app.paths.OutputWriteError
        The stream or ``out`` could not be written (disk full).
    """
    _check_options(workers, max_in_flight, batch)
    outputs, out = _checked_outputs(suite, config, outputs, out)
    fns = job_functions(task_fn, batch_fn, outputs)
    with contextlib.ExitStack() as stack:
        if scheduler and executor is None:  # connect first: a failure touches no file
            executor, slots = _connect(stack, scheduler)
            max_in_flight = max_in_flight or slots
        start, todo, sink = _begin_stream(stack, suite, config, out, outputs, resume=resume,
                                          overwrite=overwrite, on_start=on_start,
                                          on_result=on_result)
        if todo:
            _run_jobs(suite, todo, config, fns, sink, outputs=outputs, executor=executor,
                      scheduler=scheduler, workers=workers, max_in_flight=max_in_flight,
                      batch=batch, task_timeout=task_timeout)
        results = [sink.known[name] for name in suite.names]
        write_final(out, start, results)
    return results
