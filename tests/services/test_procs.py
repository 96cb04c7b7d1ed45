"""The environment and the exit of pooled child processes (``services.procs``)."""

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from services.procs import (
    POOL_ENVIRONMENT,
    command_pool,
    exit_without_teardown,
    pool_processes,
    pool_start_method,
    spawn_pool,
)

ROOT = Path(__file__).resolve().parents[2]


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


PARENT_SCRIPT = """
import os
if __name__ == "__mp_main__":  # a spawned child running this script again
    open(os.environ["MARKER"], "w").close()
if __name__ == "__main__":
    from services.procs import spawn_pool
    pool = spawn_pool(1)
    print(pool.submit(os.getpid).result(timeout=60))
    pool.shutdown()
"""


@pytest.mark.timeout(60)
def test_a_worker_does_not_run_the_parents_main_script_again(tmp_path):
    script, marker = tmp_path / "parent.py", tmp_path / "ran-again"
    script.write_text(PARENT_SCRIPT)
    env = {**os.environ, "MARKER": str(marker), "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, str(script)], check=False, env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().isdigit()  # the task ran
    assert not marker.exists()


COMMAND_SCRIPT = """
import json, os, sys
import numpy  # BLAS loaded here, in the parent
from threadpoolctl import threadpool_info, threadpool_limits
from services.procs import command_pool, pool_start_method

def blas_threads():
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]

def blas_variable():
    return os.environ.get("OPENBLAS_NUM_THREADS")

if __name__ == "__main__":
    threadpool_limits(2, user_api="blas")  # whatever the environment this test runs in set
    if sys.argv[1:] == ["set-after-load"]:  # as Dask's LocalCluster does in its parent
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
    pool = command_pool(1)
    child = pool.submit(blas_threads).result(timeout=60)
    variable = pool.submit(blas_variable).result(timeout=60)
    ppid = pool.submit(os.getppid).result(timeout=60)
    print(json.dumps([pool_start_method(pool), blas_threads(), child, variable, ppid == os.getpid()]))
    pool.shutdown()
"""


@pytest.mark.timeout(60)
@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="BLAS keeps one thread on one core")
@pytest.mark.parametrize("how", [[], ["set-after-load"]], ids=["variable-unset", "variable-set-after-blas-loaded"])
def test_a_commands_pool_is_forked_and_its_workers_get_one_blas_thread(tmp_path, how):
    script = tmp_path / "command.py"
    script.write_text(COMMAND_SCRIPT)
    env = {k: v for k, v in os.environ.items() if k not in POOL_ENVIRONMENT} | {"PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, str(script), *how], check=False, env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    method, parent_threads, child_threads, variable, child_of_parent = json.loads(done.stdout)
    assert method == "fork" and child_of_parent
    assert parent_threads == [2] and child_threads == [1] and variable == POOL_ENVIRONMENT["OPENBLAS_NUM_THREADS"]


@pytest.mark.timeout(60)
def test_a_commands_pool_beside_another_thread_is_spawned():
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        pool = command_pool(1)
        try:
            assert pool_start_method(pool) == "spawn"
            assert pool.submit(sum, [1, 2]).result(timeout=60) == 3
        finally:
            pool.shutdown()
    finally:
        stop.set()
        other.join()
