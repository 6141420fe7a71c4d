"""Where evaluations run: in this process, a local process pool, or a Dask cluster.

:meth:`TuningStudy.run <vpbo.tuning.study.TuningStudy.run>` accepts any
:class:`concurrent.futures.Executor`; these are the ones ``vpbo tune`` uses.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
from collections.abc import Callable
from typing import Any

from vpbo.errors import VpboError

__all__ = ["InlineExecutor", "dask_executor", "process_pool"]


class InlineExecutor(cf.Executor):
    """Runs each task in the calling thread at submission."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        """Call ``fn(*args, **kwargs)`` now; its result or exception is in the returned future."""
        fut: cf.Future[Any] = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as exc:
            fut.set_exception(exc)
        return fut


def process_pool(workers: int) -> cf.ProcessPoolExecutor:
    """A process pool of ``workers`` processes started by forkserver (else spawn)."""
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    return cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx)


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
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise VpboError(f"cannot connect to the Dask scheduler at {address}: {exc}") from None
    threads = sum(client.nthreads().values())
    return client, client.get_executor(pure=False), max(1, threads)
