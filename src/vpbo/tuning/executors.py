"""Where evaluations run: in this process, a local process pool, or a Dask cluster.

:meth:`TuningStudy.run <vpbo.tuning.study.TuningStudy.run>` accepts any
:class:`concurrent.futures.Executor`; these are the ones ``vpbo tune`` uses.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from vpbo.errors import VpboError

__all__ = ["InlineExecutor", "ProcessPool", "dask_executor", "is_worker_death", "process_pool"]

WATCH_PERIOD = 0.5
"""How often a pool worker checks that the process that started the pool is alive [s]."""


class InlineExecutor(cf.Executor):
    """Runs each task in the calling thread at submission."""

    workers: int = 1
    """Tasks it runs at once [-]."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        """Call ``fn(*args, **kwargs)`` now; its result or exception is in the returned future."""
        fut: cf.Future[Any] = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as exc:
            fut.set_exception(exc)
        return fut


def _proc_stat(pid: int) -> tuple[str, str] | None:
    """State and start time of process ``pid`` (Linux ``/proc/<pid>/stat`` fields 3 and 22), or None."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            text = fh.read().decode("ascii", "replace")
    except OSError:
        return None
    fields = text[text.rfind(")") + 2:].split()
    return (fields[0], fields[19]) if len(fields) > 19 else None


def _start_time(pid: int) -> str | None:
    """The start time of process ``pid`` in clock ticks since boot (Linux), or None elsewhere."""
    stat = _proc_stat(pid)
    return None if stat is None else stat[1]


def _alive(pid: int, started: str | None) -> bool:
    """Whether ``pid`` is still the process that started the pool (not gone, a zombie, or a reused pid)."""
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, PermissionError):
        return False
    if started is None:
        return True
    stat = _proc_stat(pid)
    return stat is not None and stat[1] == started and stat[0] not in ("Z", "X")


def _watch_parent(pid: int, started: str | None) -> None:
    """Pool-worker initializer: exit at once when process ``pid`` dies (also by SIGKILL).

    A daemon thread polls every :data:`WATCH_PERIOD` seconds; ``os._exit``
    ends the worker even in the middle of an evaluation, so no worker, and
    then no forkserver or resource tracker, outlives a killed ``vpbo tune``.
    """
    def watch() -> None:
        while True:
            time.sleep(WATCH_PERIOD)
            if not _alive(pid, started):
                os._exit(1)

    threading.Thread(target=watch, name="vpbo-parent-watch", daemon=True).start()


def _context() -> Any:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


class ProcessPool(cf.Executor):
    """A local process pool that replaces itself when a worker died, and whose workers die with this process.

    Workers are started by forkserver (else spawn) and exit within
    :data:`WATCH_PERIOD` seconds of the process that made the pool. When a
    worker dies (killed, out of memory, a crash in C), the standard
    :class:`~concurrent.futures.ProcessPoolExecutor` fails every pending
    future with :class:`~concurrent.futures.process.BrokenProcessPool` and
    refuses new work; this pool starts a fresh one at the next
    :meth:`submit`, so the caller can retry.

    Parameters
    ----------
    workers
        Number of worker processes (at least 1).
    """

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise VpboError(f"a process pool needs at least 1 worker, got {workers}")
        self.workers = workers
        """Number of worker processes [-] (the evaluations a study keeps in flight by default)."""
        self._lock = threading.Lock()
        self._pool = self._new_pool()
        self.restarts = 0
        """Pools started after a worker died [-]."""

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        pid = os.getpid()
        return cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=_context(),
                                      initializer=_watch_parent, initargs=(pid, _start_time(pid)))

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        """Submit ``fn(*args, **kwargs)``, first replacing the pool if a worker died."""
        with self._lock:
            try:
                return self._pool.submit(fn, *args, **kwargs)
            except BrokenProcessPool:
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()
                self.restarts += 1
                return self._pool.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Shut the current pool down (see :meth:`concurrent.futures.Executor.shutdown`)."""
        with self._lock:
            self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)


def process_pool(workers: int) -> ProcessPool:
    """A :class:`ProcessPool` of ``workers`` processes started by forkserver (else spawn)."""
    return ProcessPool(workers)


def is_worker_death(exc: BaseException) -> bool:
    """Whether ``exc``, raised by an evaluation's future, means its worker process died.

    True for a broken local process pool and for Dask's ``KilledWorker`` (a
    task whose workers died too often); Dask reschedules the task of a
    single dead worker on its own.
    """
    if isinstance(exc, BrokenProcessPool):
        return True
    return type(exc).__name__ == "KilledWorker" and "distributed" in sys.modules


def dask_executor(address: str) -> tuple[Any, cf.Executor, int]:
    """Connect to a Dask distributed scheduler.

    Parameters
    ----------
    address
        The scheduler's address, e.g. ``tcp://10.0.0.1:8786``.

    Returns
    -------
    tuple
        ``(client, executor, threads)``: the ``distributed.Client`` (the
        caller closes it), its executor (``pure=False``), and the cluster's
        worker threads (at least 1).

    Raises
    ------
    VpboError
        ``distributed`` is not installed, or the scheduler cannot be reached.
    """
    try:
        from distributed import Client
    except ImportError:
        raise VpboError(
            "--scheduler needs Dask's distributed package: pip install 'vpbo[distributed]'"
        ) from None
    try:
        client = Client(address, timeout="20s")  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError) as exc:
        raise VpboError(f"cannot connect to the Dask scheduler at {address}: {exc}") from None
    threads = sum(client.nthreads().values())  # type: ignore[no-untyped-call]
    return client, client.get_executor(pure=False), max(1, threads)  # type: ignore[no-untyped-call]
