"""Child processes of the server and the regression: spawned, never forked, and deaf to the terminal's Ctrl-C.

A server runs threads (pacing, telemetry, Zenoh, uvicorn); forking it could copy a lock another thread
holds, so every pool here spawns fresh interpreters. Ctrl-C reaches the whole process group: the parent,
not the child, decides when a child stops.
"""

import concurrent.futures as cf
import multiprocessing
import signal
from collections.abc import Callable

SPAWN = multiprocessing.get_context("spawn")


def ignore_interrupts() -> None:
    """Ignore SIGINT in this (child) process; call it first thing in a pool's initializer."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def spawn_pool(
    workers: int, initializer: Callable[..., None] | None = None, initargs: tuple = ()
) -> cf.ProcessPoolExecutor:
    """A process pool of ``workers`` spawned interpreters, each running ``initializer(*initargs)`` first."""
    return cf.ProcessPoolExecutor(workers, mp_context=SPAWN, initializer=initializer, initargs=initargs)
