"""The environment and the exit of pooled child processes (``services.procs``)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from services.procs import POOL_ENVIRONMENT, exit_without_teardown, pool_processes, spawn_pool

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
