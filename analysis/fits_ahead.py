"""The slow model fits of one analysis, started in worker processes before the analysis needs them.

Why: at 2,500 participants the stratified Cox model (statsmodels PHReg loops its 2,500 strata in
Python, ~7 s CPU) and the MixedLM fits (~1.5 s per measure on the capped 500 participants) were
half of `study analyze`'s CPU, one after another on one core. Each fit depends only on the table
and the design, so `stats.analyze(..., n_jobs=2)` starts them in forked workers first and goes on
with the other tests; `get` then returns the worker's result. The function that runs is the
same one on the same data, so every value is the one fitted inline (the report's bytes do not
change: tests/test_fits_ahead.py). With n_jobs 1, where forking is unsafe (another thread alive,
not Linux), or for a fit not started ahead, `get` fits it here.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any, Callable, Hashable


def _fork_ok() -> bool:
    """A fork copies only the calling thread: safe on Linux when no other thread holds a lock."""
    return sys.platform.startswith("linux") and threading.active_count() == 1


def _worker_init() -> None:
    """Ctrl-C is the command's to handle; a worker must not outlive a command killed outright."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
        if os.getppid() == 1:
            os._exit(0)
    except (OSError, AttributeError):
        pass


class FitsAhead:
    """`start(key, fn, *args)` runs fn(*args) in a worker (when there are workers); `get(key, fn,
    *args)` returns that result, or fn(*args) computed here. Use as a context manager: the workers
    end with it (at once, on an error or a stop)."""

    def __init__(self, n_jobs: int = 1):
        self.workers = max(0, int(n_jobs)) if n_jobs and n_jobs > 1 and _fork_ok() else 0
        self._pool: ProcessPoolExecutor | None = None
        self._futures: dict[Hashable, Future] = {}

    def start(self, key: Hashable, fn: Callable, *args: Any) -> None:
        if not self.workers:
            return
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("fork"),
                                             initializer=_worker_init)
        self._futures[key] = self._pool.submit(fn, *args)

    def get(self, key: Hashable, fn: Callable, *args: Any) -> Any:
        f = self._futures.pop(key, None)
        return f.result() if f is not None else fn(*args)

    def __enter__(self) -> "FitsAhead":
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if self._pool is None:
            return
        if kind is not None:  # an error or a stop here: the fits still running are not wanted
            for f in self._futures.values():
                f.cancel()
            for proc in list((getattr(self._pool, "_processes", None) or {}).values()):
                try:
                    if proc.is_alive():
                        os.kill(proc.pid, signal.SIGTERM)
                except (OSError, ValueError):
                    pass
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = None
