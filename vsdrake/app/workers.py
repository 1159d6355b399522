"""Local worker processes of ``vsdrake run``: they die with their parent, and log like it;
and the executors the batch runner submits its jobs to (a local process pool, the calling
process itself, a Dask cluster).

:func:`init_worker` is the ``ProcessPoolExecutor`` initializer. A worker

* exits when the process that started it dies, however it dies (``kill -9`` included): on
  Linux the kernel sends it ``SIGTERM`` (``prctl(PR_SET_PDEATHSIG)``), and on every system a
  daemon thread checks once per :data:`WATCHDOG_PERIOD_S` that its parent is still the
  process that started it, and exits otherwise;
* logs at the parent's level with the parent's format, so its warnings reach the user
  through ``logging`` (:func:`logged_warnings` adds the task's name to Python warnings).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor

__all__ = ["init_worker", "logged_warnings", "WATCHDOG_PERIOD_S", "LOG_FORMAT",
           "InlineExecutor", "process_pool", "terminate_workers", "dask_executor",
           "TASKS_PER_WORKER_PROCESS"]

log = logging.getLogger(__name__)

#: How often a worker checks that its parent is alive [s] (the fallback to PDEATHSIG).
WATCHDOG_PERIOD_S = 0.5
#: The format of ``vsdrake`` log lines, in the main process and in the workers.
LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"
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
    """Initializer of a local worker process (see the module docstring)."""
    _set_parent_death_signal()
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True,
                     name="vsdrake-parent-watchdog").start()
    logging.basicConfig(level=log_level, format=LOG_FORMAT)


@contextlib.contextmanager
def logged_warnings(task_name: str) -> Iterator[None]:
    """Python warnings raised inside the block are logged once each, naming the task."""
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
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except Exception as err:  # noqa: BLE001 - delivered through the future
            f.set_exception(err)
        return f


#: A worker process is replaced after about this many tasks (after one job if its batches are
#: larger): Drake keeps every Python system that declares event callbacks alive (about 1.3 MB
#: per closed loop), so this bounds the memory of long runs at the cost of one process start
#: (~0.5 s) per this many tasks.
TASKS_PER_WORKER_PROCESS = 100


def process_pool(workers: int, jobs_per_child: int = TASKS_PER_WORKER_PROCESS
                  ) -> ProcessPoolExecutor:
    """Spawned workers that die with this process (:func:`init_worker`),
    each replaced after ``jobs_per_child`` jobs."""
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        max_tasks_per_child=jobs_per_child,
        initializer=init_worker,
        initargs=(os.getpid(), logging.getLogger("vsdrake").getEffectiveLevel()),
    )


def terminate_workers(executor: Executor) -> None:
    """Stop the worker processes of a local pool now (on an interruption): their tasks'
    results would be lost anyway, and the interpreter would otherwise wait for them."""
    for proc in list((getattr(executor, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            proc.terminate()


@contextlib.contextmanager
def dask_executor(address: str) -> Iterator[tuple[Executor, int]]:
    try:
        from distributed import Client
    except ImportError as err:
        raise ImportError(
            "--scheduler needs dask.distributed: pip install 'vsdrake[dask]'"
        ) from err
    client = Client(address)
    try:
        slots = max(1, sum(client.nthreads().values()))
        log.info("Dask scheduler %s: %d worker thread(s)", address, slots)
        yield client.get_executor(pure=False), slots
    finally:
        client.close()
