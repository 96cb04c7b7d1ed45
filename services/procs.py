"""Child processes of the server and of the commands: deaf to the terminal's signals, and never alive after
their parent.

A server runs threads (pacing, telemetry, Zenoh, uvicorn); forking it could copy a lock another thread holds, so
the server's pools spawn fresh interpreters (``spawn_pool``). A command (``millsim regress``, ``millsim sweep``)
opens its pool while its process runs only its main thread, so that pool is forked (``command_pool``): its
workers start with the modules the command has imported instead of importing them again, most of a second each,
which on two cores was a fifth of the nightly regression's wall.

Ctrl-C reaches the whole process group, and systemd's SIGTERM a whole control group: the parent, not the child,
decides when a child stops. A child asks Linux to kill it when its parent dies (``PR_SET_PDEATHSIG``), so not
even ``kill -9`` of the server leaves one behind. Linux sends that signal when the *thread* that started the
child ends, not the process; so a server's pool processes are spawned by one thread that lives as long as the
server (``_SPAWNER``), never by a request thread that a thread pool retires after ten idle seconds, and a
command's are forked by its main thread.
"""

from __future__ import annotations

import atexit
import concurrent.futures as cf
import ctypes
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
import types
from collections.abc import Callable
from contextlib import contextmanager

from services.allocator import tune_malloc

_log = logging.getLogger(__name__)

SPAWN = multiprocessing.get_context("spawn")
FORK = multiprocessing.get_context("fork")
PR_SET_PDEATHSIG = 1  # linux/prctl.h
# A pool's processes are its parallelism. OpenBLAS starts a thread per core in each of them, which on a full
# pool only spin against the other processes (the regression's KPI products took ten times longer on 2 cores).
POOL_ENVIRONMENT = {"OPENBLAS_NUM_THREADS": "1"}
_SPAWNER = cf.ThreadPoolExecutor(1, thread_name_prefix="millsim-spawner")  # its thread never retires


def ignore_interrupts() -> None:
    """Ignore SIGINT and SIGTERM in this (child) process: its parent stops it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def die_with_parent(parent_pid: int) -> None:
    """Be killed (SIGKILL) when the parent dies; exit now if it already has. A no-op off Linux."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
            _log.warning("prctl(PR_SET_PDEATHSIG) failed: errno %d", ctypes.get_errno())
    if os.getppid() != parent_pid:  # the parent died before the request above took effect
        os._exit(1)


def exit_without_teardown() -> None:
    """Make this (child) process skip the interpreter's teardown when it exits: a pool's worker has nothing to
    clean up after its last task, and freeing the numerical stack's modules and objects one by one took
    0.3 s of the regression's wall after its last run. The exit code is 0 either way."""
    atexit.register(_exit_now)  # registered last, so it runs first


def _exit_now() -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def _child_init(parent_pid: int, initializer: Callable[..., None] | None, initargs: tuple) -> None:
    tune_malloc()  # a run worker lives as long as the server, through as much churn
    die_with_parent(parent_pid)
    ignore_interrupts()
    if initializer is not None:
        initializer(*initargs)


def _forked_child_init(parent_pid: int, initializer: Callable[..., None] | None, initargs: tuple) -> None:
    """As ``_child_init``, with ``POOL_ENVIRONMENT`` (a value already set wins, as for a spawned child). This
    child's BLAS was loaded by its parent, before the variable could be read (or before someone set it: Dask's
    LocalCluster leaves it at 1 in its parent), so its threads are set now."""
    for name, value in POOL_ENVIRONMENT.items():
        os.environ.setdefault(name, value)
    threads = os.environ["OPENBLAS_NUM_THREADS"]
    if threads.isdigit():  # OpenBLAS ignores anything else, and so does this
        from threadpoolctl import threadpool_limits  # only a forked child needs it

        threadpool_limits(int(threads), user_api="blas")
    _child_init(parent_pid, initializer, initargs)


def _started(pid: int) -> int:
    return pid


def spawn_pool(
    workers: int, initializer: Callable[..., None] | None = None, initargs: tuple = ()
) -> cf.ProcessPoolExecutor:
    """A process pool of ``workers`` spawned interpreters, all started now (by ``_SPAWNER``), each dying with
    this process and running ``initializer(*initargs)`` first."""
    return _SPAWNER.submit(_new_pool, workers, initializer, initargs).result()


def command_pool(
    workers: int, initializer: Callable[..., None] | None = None, initargs: tuple = ()
) -> cf.ProcessPoolExecutor:
    """A process pool of ``workers`` for a command: forked from this process, all started now, when it may be
    (``forks_safely``), else spawned as ``spawn_pool``'s."""
    if not forks_safely():
        return spawn_pool(workers, initializer, initargs)
    sys.stdout.flush()  # or a child that writes would write the parent's buffered text out again
    sys.stderr.flush()
    pool = cf.ProcessPoolExecutor(
        workers, mp_context=FORK, initializer=_forked_child_init, initargs=(os.getpid(), initializer, initargs)
    )
    # a forking executor starts all its processes at the first submit, before its own threads start
    for _ in range(workers):
        pool.submit(_started, 0)
    return pool


def forks_safely() -> bool:
    """Whether a pool may be forked from this process: on Linux, from its main thread, with no other Python
    thread running and no Zenoh session possible (the runtime of one runs threads Python does not see). The
    threads OpenBLAS keeps are quiesced by its own fork handlers; this process's child dies with this thread."""
    return (
        sys.platform.startswith("linux")
        and threading.current_thread() is threading.main_thread()
        and threading.active_count() == 1
        and "zenoh" not in sys.modules
    )


def _new_pool(workers: int, initializer, initargs) -> cf.ProcessPoolExecutor:
    pool = cf.ProcessPoolExecutor(
        workers, mp_context=SPAWN, initializer=_child_init, initargs=(os.getpid(), initializer, initargs)
    )
    # a submit starts one process while none is idle: these start them all, from this thread
    with _inherited_environment(POOL_ENVIRONMENT), _main_module_hidden():
        for _ in range(workers):
            pool.submit(_started, 0)
    return pool


@contextmanager
def _inherited_environment(values: dict[str, str]):
    """``values`` in this process's environment while children are spawned (a spawned interpreter inherits it, and
    BLAS reads it before any initializer could run), then as before; a variable already set keeps its value."""
    added = {k: v for k, v in values.items() if k not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


@contextmanager
def _main_module_hidden():
    """A bare ``__main__`` while children are spawned, so they do not run the parent's main script again. A spawned
    child re-runs it (as ``__mp_main__``) before its first task, for functions defined there; the pools here run
    only functions of named modules, and a regression worker re-ran ``millsim`` (``services.cli``: 0.1 s of imports
    it never uses) or a benchmark's whole script (0.3 s) before its first task. Only the spawner thread spawns, and
    for milliseconds; a task that pickles a function of ``__main__`` meanwhile would not find it."""
    main = sys.modules["__main__"]
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        yield
    finally:
        sys.modules["__main__"] = main


def pool_start_method(pool: cf.ProcessPoolExecutor) -> str:
    """How a pool's processes are started: "fork" or "spawn" (the executor keeps its context in a private field)."""
    return pool._mp_context.get_start_method()  # type: ignore[attr-defined]


def pool_processes(pool: cf.ProcessPoolExecutor) -> list:
    """A pool's worker processes (``multiprocessing.Process``; the executor keeps them in a private table)."""
    return list((getattr(pool, "_processes", None) or {}).values())


def stop_pool(pool: cf.ProcessPoolExecutor, timeout_s: float = 0.0) -> None:
    """Stop a pool without waiting for its work: queued work is cancelled, workers still busy after
    ``timeout_s`` are killed."""
    processes = pool_processes(pool)
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + timeout_s
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join(5.0)
    pool.shutdown(wait=True)  # the executor's manager thread notices its dead workers and ends
