"""``millsim serve`` as an operator runs it, in a subprocess on ephemeral loopback ports: SIGTERM (docker stop,
Kubernetes, systemd) stops it as cleanly as Ctrl-C, and after ``kill -9`` no child survives and the next start
repairs every archive, so the standard mcap reader opens them all."""

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import httpx
import psutil
import pytest
from mcap.reader import make_reader

from services.archive.reader import archive_info
from services.runtime import SHUTDOWN_BUDGET_S
from services.server import banner_ports
from tests.services.conftest import free_endpoint, poll_until

pytestmark = [pytest.mark.service, pytest.mark.timeout(300)]

# a run that keeps its worker busy for several seconds: two controller sets x 30 seeds x 60 s of the whole mill
IN_FLIGHT = {
    "scenario": {
        "name": "in-flight",
        "schedule": "paper-table2.yaml",
        "duration_s": 60.0,
        "controllers": ["hinf", "ismc-hinf"],
        "seeds": list(range(30)),
        "disturbances": [
            {"channel": "w_xi_cm_s", "loopers": "all", "start_s": 1.0, "signal": {"kind": "constant", "value": -0.4}}
        ],
    },
    "archive_rate_hz": 1.0,
}


class Served:
    def __init__(self, process: subprocess.Popen, url: str):
        self.process, self.url = process, url

    def children(self) -> list[psutil.Process]:
        return psutil.Process(self.process.pid).children(recursive=True)

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=30.0)


@contextmanager
def serve(archive_dir: Path, log: Path):
    """``millsim serve`` on a free port, until it rolls; killed (SIGKILL) on the way out if still running."""
    env = {**os.environ, "MILLSIM_WORKERS": "1", "PYTHONUNBUFFERED": "1"}
    argv = [sys.executable, "-m", "services.cli", "serve", "--port", "0", "--archive-dir", str(archive_dir)]
    argv += ["--zenoh-listen", free_endpoint()]
    start = log.stat().st_size if log.exists() else 0
    with open(log, "ab") as out:
        process = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=env)
    try:
        port = poll_until(
            lambda: _port_in(log, start, process), timeout_s=120, what="millsim serve to listen", poll_s=0.2
        )
        served = Served(process, f"http://127.0.0.1:{port}")
        with served.client() as client:
            poll_until(lambda: client.get("/mill/state").json()["rolling"], timeout_s=60, what="the mill to roll")
        yield served
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(10)


def _port_in(log: Path, start: int, process: subprocess.Popen) -> int | None:
    """The port this start logged (the log is shared with earlier starts, from byte ``start`` on)."""
    text = log.read_bytes()[start:].decode(errors="replace")
    assert process.poll() is None, text[-3000:]
    found = banner_ports(text)
    return found[-1] if found else None


def _gone(pids: list[int]) -> bool:
    for pid in pids:
        try:
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                return False
        except psutil.NoSuchProcess:
            pass
    return True


def _standard_reader_opens(path: Path) -> bool:
    try:
        with open(path, "rb") as stream:
            for _ in make_reader(stream).iter_messages():
                pass
    except Exception:  # noqa: BLE001 - any failure of the standard reader is what is tested
        return False
    return True


def _stop(served: Served, sig: signal.Signals) -> float:
    started = time.monotonic()
    served.process.send_signal(sig)
    assert served.process.wait(2 * SHUTDOWN_BUDGET_S) == 0
    return time.monotonic() - started


def test_sigterm_stops_cleanly_with_a_run_in_flight_and_the_run_finishes_after_a_restart(tmp_path):
    archives, log = tmp_path / "runs", tmp_path / "serve.log"
    with serve(archives, log) as served:
        with served.client() as client:
            run = client.post("/runs", json=IN_FLIGHT)
            assert run.status_code == 202, run.text
            run_id = run.json()["id"]
            poll_until(lambda: client.get(f"/runs/{run_id}").json()["status"] == "running", timeout_s=60)
            time.sleep(1.0)  # the live coil has chunks on disk
        children = [p.pid for p in served.children()]
        assert len(children) >= 3  # the design process, the run worker and the resource tracker
        took_s = _stop(served, signal.SIGTERM)
    assert took_s < SHUTDOWN_BUDGET_S, took_s
    assert "SIGTERM received; stopped cleanly" in log.read_text()
    poll_until(lambda: _gone(children), timeout_s=5, what="the children to end with the server")
    live = sorted((archives / "live").glob("*.mcap"))
    assert live and all(archive_info(p).complete for p in live) and all(map(_standard_reader_opens, live))

    with serve(archives, log) as served, served.client() as client:
        record = poll_until(
            lambda: (lambda r: r if r["status"] in ("done", "failed") else None)(client.get(f"/runs/{run_id}").json()),
            timeout_s=120,
            what="the accepted run to finish after the restart",
        )
        assert record["status"] == "done", record
        children = [p.pid for p in served.children()]
        _stop(served, signal.SIGINT)
    assert _gone(children) or poll_until(lambda: _gone(children), timeout_s=5)
    assert all(_standard_reader_opens(p) for p in archives.rglob("*.mcap"))


def test_after_kill_9_no_child_survives_and_the_next_start_repairs_every_archive(tmp_path):
    archives, log = tmp_path / "runs", tmp_path / "serve.log"
    with serve(archives, log) as served:
        with served.client() as client:
            assert client.post("/runs", json=IN_FLIGHT).status_code == 202
        time.sleep(2.5)  # a few flushed chunks in the live coil's archive
        children = [p.pid for p in served.children()]
        served.process.kill()
        served.process.wait(10)
    poll_until(lambda: _gone(children), timeout_s=5, what="every child to die with the server")
    cut = [p for p in archives.rglob("*.mcap") if not _standard_reader_opens(p)]
    assert cut, "the killed server's live archive should be unfinished (else this test tests nothing)"

    with serve(archives, log) as served:
        for path in cut:  # repaired before the new server started writing
            assert _standard_reader_opens(path), path
            info = archive_info(path)
            assert info.complete and "millsim.repair" in info.metadata and info.message_count > 0
        _stop(served, signal.SIGTERM)
    assert all(_standard_reader_opens(p) for p in archives.rglob("*.mcap"))
