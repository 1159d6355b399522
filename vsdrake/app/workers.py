"""Local worker processes of ``vsdrake run``: they die with their parent, and log like it.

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
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Iterator

__all__ = ["init_worker", "logged_warnings", "WATCHDOG_PERIOD_S", "LOG_FORMAT"]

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
