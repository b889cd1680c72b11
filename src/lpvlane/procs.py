"""Worker processes that die with their parent and never write after it died.

:func:`worker_pool` is a ``spawn`` :class:`~concurrent.futures.ProcessPoolExecutor` whose
workers run :func:`die_with_parent` first:

* on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` (through ctypes): the kernel kills the worker
  the moment its parent exits, also after ``kill -9`` of the parent;
* everywhere, a daemon thread polls the parent pid every 0.2 s and ends the worker with
  ``os._exit`` once the parent is gone (the fallback where prctl does not exist);
* an :func:`lpvlane.atomic.set_write_guard` check makes any atomic write of the worker fail
  instead of putting a file in place once the parent is gone.

Workers of lpvlane return their results to the parent, which does all the writing.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor

from lpvlane.atomic import set_write_guard

_PR_SET_PDEATHSIG = 1


def _parent_alive(parent_pid: int) -> bool:
    return os.getppid() == parent_pid


def _watch_parent(parent_pid: int, period_s: float) -> None:
    while True:
        if not _parent_alive(parent_pid):
            os._exit(1)
        time.sleep(period_s)


def die_with_parent(parent_pid: int, period_s: float = 0.2) -> None:
    """Pool initializer: bind this process's life (and its writes) to ``parent_pid``."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no libc prctl
            pass
    if not _parent_alive(parent_pid):  # the parent died before prctl took effect
        os._exit(1)
    set_write_guard(lambda: _parent_alive(parent_pid))
    threading.Thread(target=_watch_parent, args=(parent_pid, period_s), daemon=True,
                     name="lpvlane-parent-watch").start()


def worker_pool(max_workers: int) -> ProcessPoolExecutor:
    """A ``spawn`` process pool whose workers die with this process (see module docstring)."""
    import multiprocessing as mp

    return ProcessPoolExecutor(max_workers, mp.get_context("spawn"),
                               initializer=die_with_parent, initargs=(os.getpid(),))
