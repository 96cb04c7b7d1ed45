"""Where a batch runs: the embedded local process pool, an existing Dask distributed cluster, or this process.

All take the same module-level functions (``services.regress.worker``, ``millsim.sweep.members.run_group``)
and hand back futures with ``result()``; ``wait_any`` blocks until at least one of them is done. None holds
any physics.
"""

import importlib
import os
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait

from millsim.errors import MillsimError
from services.procs import command_pool, exit_without_teardown, pool_start_method

DASK_CONNECT_TIMEOUT_S = 10


class LocalPool:
    """A process pool over the local cores (``command_pool``: forked from a command's one thread, spawned from a
    process with others). Each worker imports the modules ``preload`` names as it starts (``module:function``
    calls that function too; ``_start_worker``)."""

    def __init__(self, workers: int | None = None, preload: Sequence[str] = ()):
        if workers is not None and workers < 1:
            raise MillsimError(f"workers: {workers} must be at least 1")
        self.workers = workers or os.cpu_count() or 1
        self._pool = command_pool(self.workers, initializer=_start_worker, initargs=(tuple(preload),))

    def describe(self) -> str:
        started = {"fork": "forked", "spawn": "spawned"}[pool_start_method(self._pool)]
        return f"local process pool, {self.workers} {started} worker{'s' if self.workers != 1 else ''}"

    def submit(self, fn, arg):
        return self._pool.submit(fn, arg)

    def wait_any(self, futures) -> set:
        return wait(futures, return_when=FIRST_COMPLETED).done

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _start_worker(modules: tuple[str, ...]) -> None:
    """A pool worker's start: it will exit without teardown, and it imports ``modules`` now, while the parent is
    still loading what it will submit. A task's function is imported when the first task arrives, and the
    regression's worker module takes half a second to import: its first tasks waited that long on both cores."""
    exit_without_teardown()
    for name in modules:
        module, _, function = name.partition(":")  # "module:function": import it, then call that function
        loaded = importlib.import_module(module)
        if function:
            getattr(loaded, function)()


class DaskCluster:
    """A client of an existing Dask scheduler (``tcp://HOST:8786``); the workers must have millsim installed."""

    def __init__(self, address: str, timeout_s: float = DASK_CONNECT_TIMEOUT_S):
        from distributed import Client, wait  # dask takes a second to import; only --dask needs it

        if not address.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")):
            raise MillsimError(f"dask: '{address}' is not a scheduler address like tcp://HOST:8786")
        self.address = address
        self._wait = wait
        try:
            self._client = Client(address, timeout=timeout_s, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise MillsimError(f"dask: cannot reach the scheduler at {address}: {exc}") from None

    @property
    def workers(self) -> int:
        return len(self._client.scheduler_info(n_workers=-1)["workers"])

    def describe(self) -> str:
        return f"Dask cluster {self.address}, {self.workers} workers"

    def submit(self, fn, arg):
        return self._client.submit(fn, arg, pure=False)

    def wait_any(self, futures) -> set:
        with self._client.as_current():  # this client, not a process-wide default one
            return self._wait(list(futures), return_when="FIRST_COMPLETED").done

    def close(self) -> None:
        self._client.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def loopback_cluster(workers: int):
    """A Dask ``LocalCluster`` of ``workers`` single-threaded processes on 127.0.0.1, the shape of the deployed
    cluster, with no dashboard (its default port 8787 may be taken) and quiet logs: for tests and benchmarks."""
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=40,
    )


class InProcess:
    """Runs each task at once, in this process, as it is submitted (a run worker, the docs build, small tests)."""

    workers = 1

    def describe(self) -> str:
        return "this process"

    def submit(self, fn, arg) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(arg))
        except Exception as exc:  # noqa: BLE001 - delivered through the future, as a pool would
            future.set_exception(exc)
        return future

    def wait_any(self, futures) -> set:
        return set(futures)

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_executor(dask_address: str | None, workers: int | None, preload: Sequence[str] = ()):
    """``--dask`` picks a cluster; otherwise the embedded pool with ``--workers`` processes (default: all cores),
    which import ``preload`` as they start (a cluster's workers are running already)."""
    return DaskCluster(dask_address) if dask_address else LocalPool(workers, preload)
