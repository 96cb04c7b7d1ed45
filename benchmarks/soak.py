"""Soak benchmark: ``millsim serve`` for ``--minutes`` under churn, watched from outside.

The server runs as an operator runs it (a subprocess on loopback ports, a run worker, the live archive on,
cut into 5-minute segments and pruned beyond 200 MB so the run exercises both), while this script keeps it
busy: a coil change every minute (the shipped schedules in turn), a burst of 40 setpoints every 10 s (half
REST, half Zenoh), a batch run every 30 s, a Zenoh subscriber that comes for 2 s and goes every 5 s, and
hostile input every 5 s (issue 12's reproductions, by REST and Zenoh). Every 10 s it samples the mill's
own lag (``GET /mill/state``: p50, p99 and max over the last minute), the samples dropped, the server's
RSS and open files (psutil, the server process and its children), and the archive folder's bytes. At the
end the server gets SIGTERM and must exit 0.

The peers in the same run: for RSS and open files, the run's own start (``trend``: a least-squares slope
after the first two minutes, per hour); for lag, a bare process that only sleeps to the same 5 ms deadlines
for the whole run (``peer_lag_*``): what it sees is the machine's floor, not the mill's.

    .venv/bin/python benchmarks/soak.py --minutes 2 --json      # a quick look
    .venv/bin/python benchmarks/soak.py --minutes 30 --record   # the README figures (docs/measurements/soak.json)
"""

import argparse
import json
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import psutil

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from services.server import banner_ports  # noqa: E402 - after the path, so a checkout runs without an install

SCHEDULES = ("medium", "thin", "thick", "paper-table2")
SAMPLE_S = 10.0
WARM_UP_S = 120.0
RUN = {
    "scenario": "matched-bias",
    "archive_rate_hz": 10.0,
}
PEER = """
import json, sys, time
import numpy as np
period, lags = 0.005, []
due = time.perf_counter()
until = due + float(sys.argv[1])
while due < until:
    due += period
    delay = due - time.perf_counter()
    if delay > 0:
        time.sleep(delay)
    lags.append(time.perf_counter() - due)
lags = np.array(lags) * 1e3
print(json.dumps({"peer_lag_p50_ms": float(np.percentile(lags, 50)), "peer_lag_p99_ms": float(np.percentile(lags, 99)),
                  "peer_lag_max_ms": float(lags.max())}))
"""
HOSTILE_REST = (
    ("POST", "/schedules", b'{"name": ' + b"9" * 5000 + b"}", "application/json"),
    ("POST", "/schedules", b"[" * 100_000 + b"]" * 100_000, "application/yaml"),
    ("POST", "/runs", b'{"scenario": "matched-bias", "archive_rate_hz": 5e-324}', "application/json"),
    ("POST", "/runs", b'{"scenario": "matched-bias", "seeds": [-1]}', "application/json"),
    ("PUT", "/mill/loopers/4/setpoint", b'{"theta_deg": "21.0"}', "application/json"),
    ("PUT", "/mill/schedule", b'{"schedule_id": "paper-table2"}', "application/json"),
)
HOSTILE_ZENOH = (
    ("4", b'{"theta_deg": 1e999}'),
    ("4", b'{"theta_deg": ' + b"9" * 400 + b"}"),
    ("4", b"[" * 100_000 + b"]" * 100_000),
    ("x", b'{"theta_deg": 21.0}'),
)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class Soak:
    """The server, its churn and its samples."""

    def __init__(self, minutes: float, archive_dir: Path, mill: str):
        self.minutes, self.archive_dir, self.mill = minutes, archive_dir, mill
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.stop = threading.Event()
        self.counts = dict.fromkeys(("coil_changes", "setpoints", "runs", "subscribers", "hostile", "errors_5xx"), 0)
        self.lock = threading.Lock()
        self.samples: list[dict] = []

    def count(self, what: str, n: int = 1) -> None:
        with self.lock:
            self.counts[what] += n

    # --- the server --------------------------------------------------------------------------------------------

    def start_server(self) -> None:
        env = {
            **os.environ,
            "MILLSIM_WORKERS": "1",
            "MILLSIM_LIVE_ARCHIVE_SEGMENT_S": "300",
            "MILLSIM_LIVE_ARCHIVE_KEEP_MB": "200",
            "PYTHONUNBUFFERED": "1",
        }
        argv = [sys.executable, "-m", "services.cli", "serve", "--port", "0", "--mill", self.mill]
        argv += ["--archive-dir", str(self.archive_dir), "--zenoh-listen", self.endpoint]
        self.log = self.archive_dir.parent / "serve.log"
        with open(self.log, "wb") as out:
            self.server = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=REPO)
        deadline = time.monotonic() + 180
        while not (found := banner_ports(self.log.read_text())):
            if self.server.poll() is not None or time.monotonic() > deadline:
                raise SystemExit(f"millsim serve did not start:\n{self.log.read_text()[-2000:]}")
            time.sleep(0.2)
        self.url = f"http://127.0.0.1:{found[0]}"
        with httpx.Client(base_url=self.url, timeout=30) as client:
            while not client.get("/mill/state").json()["rolling"]:
                time.sleep(0.2)
        self.process = psutil.Process(self.server.pid)

    def stop_server(self) -> dict:
        started = time.monotonic()
        self.server.send_signal(signal.SIGTERM)
        code = self.server.wait(120)
        return {"exit_code": code, "stop_s": round(time.monotonic() - started, 2)}

    # --- churn -------------------------------------------------------------------------------------------------

    def every(self, period_s: float, action) -> threading.Thread:
        def loop():
            with httpx.Client(base_url=self.url, timeout=30) as client:
                while not self.stop.wait(period_s):
                    try:
                        action(client)
                    except (httpx.HTTPError, OSError) as exc:
                        print(f"soak: {action.__name__}: {exc}", file=sys.stderr)

        thread = threading.Thread(target=loop, name=action.__name__, daemon=True)
        thread.start()
        return thread

    def answered(self, response: httpx.Response) -> httpx.Response:
        if response.status_code >= 500 and response.status_code != 503:  # 503: the run queue is full, as documented
            self.count("errors_5xx")
            print(f"soak: {response.status_code} {response.request.url}: {response.text[:200]}", file=sys.stderr)
        return response

    def coil_change(self, client) -> None:
        name = SCHEDULES[self.counts["coil_changes"] % len(SCHEDULES)]
        self.answered(client.put("/mill/schedule", json={"schedule_name": name, "controller": "ismc-hinf"}))
        self.count("coil_changes")

    def setpoint_burst(self, client) -> None:
        loopers = client.get("/mill/state").json()["loopers"]
        for _ in range(20):
            lp = random.choice(loopers)
            body = {"theta_deg": round(random.uniform(18.0, 22.0), 3)}
            self.answered(client.put(f"/mill/loopers/{lp['looper']}/setpoint", json=body))
            payload = json.dumps({"sigma_mpa": round(lp["sigma_ref_mpa"] * random.uniform(0.97, 1.03), 4)})
            self.session.put(f"millsim/{self.mill}/looper/{lp['looper']}/setpoint", payload)
        self.count("setpoints", 40)

    def batch_run(self, client) -> None:
        response = self.answered(client.post("/runs", json=RUN))
        self.count("runs")
        for run in client.get("/runs").json():  # finished runs are deleted, as an operator who keeps the disk would
            if run["status"] in ("done", "failed", "cancelled") and run["id"] != response.json().get("id"):
                client.delete(f"/runs/{run['id']}")

    def subscriber(self, client) -> None:
        import zenoh

        from services.bus.zenoh_bus import build_config

        session = zenoh.open(build_config("peer", listen=[], connect=[self.endpoint]))
        received = [0]
        sub = session.declare_subscriber(f"millsim/{self.mill}/**", lambda s: received.__setitem__(0, received[0] + 1))
        time.sleep(2.0)
        sub.undeclare()
        session.close()
        self.count("subscribers")

    def hostile(self, client) -> None:
        method, path, content, content_type = random.choice(HOSTILE_REST)
        response = self.answered(client.request(method, path, content=content, headers={"content-type": content_type}))
        if not 400 <= response.status_code < 500:
            print(f"soak: hostile {path} answered {response.status_code}", file=sys.stderr)
        chunk, payload = random.choice(HOSTILE_ZENOH)
        self.session.put(f"millsim/{self.mill}/looper/{chunk}/setpoint", payload)
        self.count("hostile", 2)

    # --- samples -----------------------------------------------------------------------------------------------

    def sample(self, client, t0: float) -> None:
        state = client.get("/mill/state").json()
        family = [self.process, *self.process.children(recursive=True)]
        rss = sum(_safe(lambda p=p: p.memory_info().rss) for p in family)
        self.samples.append(
            {
                "t_s": round(time.monotonic() - t0, 1),
                "status": state["status"],
                "coil": state["coil"],
                "faults": state["faults"],
                "last_error": state["last_error"],  # why the plant last faulted, if it did
                "lag_ms": state["lag_ms"],
                "samples_dropped": state["telemetry"]["samples_dropped"] + state["telemetry"]["dropped"],
                "drop_fraction": state["telemetry"]["drop_fraction"],
                "server_rss_mb": round(self.process.memory_info().rss / 2**20, 1),
                "family_rss_mb": round(rss / 2**20, 1),
                "open_files": self.process.num_fds(),
                "threads": self.process.num_threads(),
                "archive_mb": round(_du(self.archive_dir) / 2**20, 2),
            }
        )

    def run(self) -> dict:
        import zenoh

        from services.bus.zenoh_bus import build_config

        self.start_server()
        self.session = zenoh.open(build_config("peer", listen=[], connect=[self.endpoint]))
        threads = [
            self.every(60.0, self.coil_change),
            self.every(10.0, self.setpoint_burst),
            self.every(30.0, self.batch_run),
            self.every(5.0, self.subscriber),
            self.every(5.0, self.hostile),
        ]
        t0 = time.monotonic()
        peer = subprocess.Popen(
            [sys.executable, "-c", PEER, str(60.0 * self.minutes)], stdout=subprocess.PIPE, text=True
        )
        with httpx.Client(base_url=self.url, timeout=30) as client:
            while time.monotonic() - t0 < 60.0 * self.minutes:
                self.sample(client, t0)
                time.sleep(SAMPLE_S)
            self.sample(client, t0)
        self.stop.set()
        for thread in threads:
            thread.join(30)
        self.session.close()
        stopped = self.stop_server()
        peer_lag = json.loads(peer.communicate(timeout=60)[0])
        return {
            **peer_lag,
            "minutes": self.minutes,
            "churn": self.counts,
            **stopped,
            **summary(self.samples),
            "samples": self.samples,
        }


def _safe(read) -> int:
    try:
        return read()
    except psutil.Error:
        return 0


def _du(directory: Path) -> int:
    return sum(p.stat().st_size for p in directory.rglob("*") if p.is_file())


def trend_per_h(samples: list[dict], key: str) -> float:
    """Least-squares slope of ``key`` after the warm-up, per hour."""
    late = [(s["t_s"], s[key]) for s in samples if s["t_s"] >= WARM_UP_S]
    if len(late) < 3:
        return 0.0
    t, y = np.array(late, dtype=float).T
    return float(np.polyfit(t / 3600.0, y, 1)[0])


def summary(samples: list[dict]) -> dict:
    lags = [s["lag_ms"] for s in samples if s["lag_ms"]["blocks"]]
    late = [s for s in samples if s["t_s"] >= WARM_UP_S] or samples
    out = {
        "lag_p50_ms": float(np.median([lag["p50"] for lag in lags])),
        "lag_p99_ms_median": float(np.median([lag["p99"] for lag in lags])),
        "lag_p99_ms_worst": float(max(lag["p99"] for lag in lags)),
        "lag_max_ms": float(max(lag["max"] for lag in lags)),
        "samples_dropped": samples[-1]["samples_dropped"],
        "drop_fraction": samples[-1]["drop_fraction"],
        "coils": samples[-1]["coil"],
        "faults": samples[-1]["faults"],
        "archive_mb_end": samples[-1]["archive_mb"],
    }
    for key in ("server_rss_mb", "family_rss_mb", "open_files", "threads"):
        out[key] = {
            "after_warm_up": late[0][key],
            "end": samples[-1][key],
            "max": max(s[key] for s in samples),
            "trend_per_h": round(trend_per_h(samples, key), 2),
        }
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--mill", default="soak")
    parser.add_argument("--json", action="store_true", help="print the whole result as JSON")
    parser.add_argument("--record", action="store_true", help="write docs/measurements/soak.json")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="millsim-soak-") as tmp:
        result = Soak(args.minutes, Path(tmp) / "runs", args.mill).run()
    if args.record:
        from services.docs.measurements import write_measurement

        print(write_measurement(REPO, "soak", result))
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(json.dumps({k: v for k, v in result.items() if k != "samples"}, indent=1))


if __name__ == "__main__":
    main()
