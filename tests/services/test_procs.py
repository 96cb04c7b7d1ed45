"""The environment and the exit of pooled child processes (``services.procs``)."""

import os

import pytest

from services.procs import POOL_ENVIRONMENT, exit_without_teardown, pool_processes, spawn_pool


def _environment(names: tuple[str, ...]) -> dict:
    return {n: os.environ.get(n) for n in names}


def test_pool_processes_get_one_blas_thread_and_the_parent_keeps_its_environment(monkeypatch):
    names = tuple(POOL_ENVIRONMENT)
    for name in names:
        monkeypatch.delenv(name, raising=False)
    pool = spawn_pool(1)
    try:
        assert pool.submit(_environment, names).result(timeout=60) == POOL_ENVIRONMENT
    finally:
        pool.shutdown()
    assert _environment(names) == dict.fromkeys(names)


def test_an_operators_setting_wins(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    pool = spawn_pool(1)
    try:
        assert pool.submit(_environment, ("OPENBLAS_NUM_THREADS",)).result(timeout=60) == {"OPENBLAS_NUM_THREADS": "3"}
    finally:
        pool.shutdown()


@pytest.mark.timeout(60)
def test_a_worker_without_teardown_still_exits_cleanly():
    pool = spawn_pool(2, initializer=exit_without_teardown)
    processes = pool_processes(pool)
    assert pool.submit(sum, [1, 2]).result(timeout=60) == 3
    pool.shutdown(wait=True)
    assert [p.exitcode for p in processes] == [0, 0]
