"""Where batch chunks run: one :class:`concurrent.futures.Executor` for every backend.

* in this process (``--jobs 1``): :class:`Inline`, which runs each task when it is submitted;
* a local :class:`~concurrent.futures.ProcessPoolExecutor` of ``--jobs`` spawned processes;
* a Dask distributed cluster, through ``Client.get_executor()``: an existing scheduler by address,
  or a ``LocalCluster`` of ``--jobs`` worker processes on 127.0.0.1 with no dashboard.

Dask is optional (``pip install 'stance-region[cluster]'``) and imported only when asked for.
"""

from __future__ import annotations

import importlib
import multiprocessing
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

__all__ = ["Backend", "BatchError", "Inline", "open_backend"]


class BatchError(Exception):
    """The batch cannot run or go on (bad ids, an output that is not ours, no executor)."""


@dataclass
class Backend:
    """An executor, the number of tasks it runs at once (its slots), and how to replace it when broken.

    ``ahead`` chunks per slot are kept out (running, queued, or done and waiting for an earlier one).
    """

    executor: Executor
    slots: Callable[[], int]
    renew: Callable[[], Executor] | None = None
    name: str = "in-process"
    ahead: int = 4


class Inline(Executor):
    """Runs each task at submit time, in this process: the batch's code path without pickling.

    Examples
    --------
    >>> Inline().submit(divmod, 7, 2).result()
    (3, 1)
    """

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        """Run ``fn(*args, **kwargs)`` now; its result or exception is in the returned future."""
        fut: Future[Any] = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as exc:
            fut.set_exception(exc)
        return fut


def _probe() -> None:
    """Import what a chunk needs, so that a worker fails here (or pays its imports here), not mid-batch."""
    for module in ("app.batch", "app.cli", "app.problems", "app.service", "solver.region"):
        importlib.import_module(module)


def _pool_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group: the driver acts on it
    _probe()


@contextmanager
def open_backend(jobs: int = 1, dask: str | None = None) -> Iterator[Backend]:
    """The backend of a batch: in-process (``jobs == 1``), a process pool of ``jobs``, or Dask.

    Parameters
    ----------
    jobs
        Worker processes of the local pool, or of the ``LocalCluster`` when ``dask == "local"``
        (not used with a scheduler address: the cluster has its own workers).
    dask
        ``None`` for no Dask, ``"local"``, or a scheduler address such as ``tcp://10.0.0.5:8786``.

    Raises
    ------
    BatchError
        Dask is not installed, the scheduler cannot be reached, or its workers cannot import this package.

    Examples
    --------
    >>> with open_backend(1) as backend:
    ...     backend.name, backend.slots()
    ('in-process', 1)
    """
    if dask is not None:
        with _dask_client(jobs, dask) as client:
            yield Backend(client.get_executor(pure=False), lambda: max(1, sum(client.nthreads().values())),
                          name=f"Dask at {client.scheduler.address}")
        return
    if jobs == 1:
        yield Backend(Inline(), lambda: 1, ahead=1)
        return
    pools: list[ProcessPoolExecutor] = []

    def new_pool() -> Executor:
        if pools:
            pools[-1].shutdown(wait=False)
        # spawn, not fork: the driver has threads (the progress bar's, Dask's) that a fork would copy mid-state
        pool = ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"), initializer=_pool_worker)
        pools.append(pool)
        for fut in [pool.submit(_probe) for _ in range(jobs)]:  # all processes up and imported before the first chunk
            fut.result()
        return pool

    try:
        yield Backend(new_pool(), lambda: jobs, new_pool, f"process pool ({jobs} jobs)")
    finally:
        for pool in pools:
            pool.shutdown(wait=True, cancel_futures=True)


@contextmanager
def _dask_client(jobs: int, address: str) -> Iterator[Any]:
    try:
        distributed: Any = importlib.import_module("distributed")
    except ImportError as exc:
        raise BatchError("--dask needs the cluster extra: pip install 'stance-region[cluster]'") from exc
    cluster = None
    try:
        if address == "local":
            cluster = distributed.LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                               host="127.0.0.1", dashboard_address=None)
            client = distributed.Client(cluster)
        else:
            client = distributed.Client(address, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        raise BatchError(f"cannot reach the Dask scheduler at {address}: {exc}") from exc
    try:
        try:  # a worker without this package would fail every chunk: find out before the first one
            client.wait_for_workers(1, timeout=60)
            client.run(_probe)
        except Exception as exc:
            raise BatchError(f"the Dask workers at {address} cannot run this package's tasks "
                             f"({type(exc).__name__}: {exc}); install stance-region on every worker") from exc
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
