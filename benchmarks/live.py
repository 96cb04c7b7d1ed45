"""Live-mode benchmark: the live mill at 1 kHz telemetry with a Zenoh subscriber attached.

Rolls ``schedules/paper-table2.yaml`` (six loopers, ``ismc-hinf``) in real time for ``--seconds``, with a
subscriber in another process on ``millsim/<mill>/**`` (a client elsewhere on the network, not competing
for this process's GIL), and prints the pacing lag (wall minus simulated time per block: p50, p99, max),
the drop fraction on the real-time side (bus queue and telemetry hand-off) and the loss the subscriber
saw (gaps in ``seq``). The peers in the same run: lag against the block period, rates against the
configured rate.

    .venv/bin/python benchmarks/live.py --seconds 60            # the README figures
    .venv/bin/python benchmarks/live.py --seconds 10 --json     # for machines
"""

import argparse
import concurrent.futures as cf
import json
import multiprocessing
import os
import platform
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
LAG_LIMIT_MS = 10.0  # the bar
sys.path.insert(0, str(REPO))


def free_endpoint() -> str:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


def subscriber_main(endpoint: str, mill: str, ready, stop, results) -> None:
    """Count every telemetry sample per key and the gaps in its seq, until ``stop`` is set."""
    import zenoh

    from services.bus import keys
    from services.bus.zenoh_bus import build_config

    counts, first, last = {}, {}, {}

    def on_sample(sample):
        key = str(sample.key_expr)
        if not key.endswith("/telemetry"):
            return
        seq = json.loads(sample.payload.to_bytes())["seq"]
        counts[key] = counts.get(key, 0) + 1
        first.setdefault(key, seq)
        last[key] = seq

    session = zenoh.open(build_config("peer", listen=[], connect=[endpoint]))
    subscriber = session.declare_subscriber(keys.everything(mill), on_sample)
    ready.set()
    stop.wait()
    time.sleep(0.5)  # samples in flight
    subscriber.undeclare()
    session.close()
    results.put({key: {"received": counts[key], "expected": last[key] - first[key] + 1} for key in counts})


def bare_pacer_main(seconds: float, block_ms: float, results) -> None:
    """The peer: a process that only sleeps to the same 5 ms deadlines and records its lag. Whatever it
    sees (hypervisor steal, the host's scheduling) is the floor under the live mill's figures."""
    period, lags = block_ms * 1e-3, []
    origin = time.perf_counter()
    for i in range(1, int(seconds / period) + 1):
        due = origin + i * period
        delay = due - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        lags.append((time.perf_counter() - due) * 1e3)
    results.put(lags)


class StealSampler:
    """The hypervisor's steal time (/proc/stat) every ``interval_s``, so lag spikes can be set against
    the moments this virtual machine's CPUs were not running at all."""

    def __init__(self, interval_s: float = 0.05):
        self.interval_s, self.samples = interval_s, []  # (perf_counter, steal seconds so far)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="steal-sampler", daemon=True)
        self._tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100

    def read(self) -> float | None:
        """Steal seconds since boot, summed over CPUs (None where /proc/stat has no such column)."""
        try:
            fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
        except OSError:
            return None
        return int(fields[8]) / self._tick if len(fields) > 8 else None

    def _run(self) -> None:
        while not self._stop.wait(self.interval_s):
            steal = self.read()
            if steal is not None:
                self.samples.append((time.perf_counter(), steal))

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    def windows_ms(self, width_s: float = 0.1) -> list[float]:
        """Steal in every window of ``width_s`` seconds, milliseconds: the baseline for the spikes."""
        step = max(1, round(width_s / self.interval_s))
        values = [s for _, s in self.samples]
        return [(values[i + step] - values[i]) * 1e3 for i in range(0, len(values) - step, step)]

    def steal_s(self, t0: float, t1: float) -> float | None:
        """Steal seconds (summed over CPUs) between the samples around ``t0`` and ``t1``."""
        inside = [s for t, s in self.samples if t0 - self.interval_s <= t <= t1 + self.interval_s]
        return inside[-1] - inside[0] if len(inside) > 1 else None


def lag_spikes(lags_ms, started: float, block_ms: float, limit_ms: float, steal: StealSampler) -> list[dict]:
    """The blocks whose lag passed ``limit_ms`` (a stall shows as a run of blocks catching up: the first
    one of each run), with the steal time of the 100 ms before it ended."""
    spikes, previous_over = [], False
    for i, lag in enumerate(lags_ms):
        over = lag > limit_ms
        if over and not previous_over:
            t_end = started + (i + 1) * block_ms * 1e-3 + lag * 1e-3
            stolen = steal.steal_s(t_end - 0.1, t_end)
            spikes.append(
                {
                    "t_s": round(t_end - started, 3),
                    "lag_ms": round(float(lag), 1),
                    "steal_ms_in_last_100ms": None if stolen is None else round(stolen * 1e3, 1),
                }
            )
        previous_over = over
    return spikes


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def run(args) -> dict:
    import numpy as np

    from services.bus.zenoh_bus import ZenohBus
    from services.live.coils import CoilPlan, design_coil
    from services.live.config import LiveConfig
    from services.live.mill import LiveMill
    from services.live.pacing import tune_for_real_time
    from services.schedule_store import ScheduleStore
    from services.shipped import SCHEDULES_DIR

    endpoint = free_endpoint()
    record_every = round(1000.0 / args.rate_hz)
    stored = ScheduleStore(None).add_file(SCHEDULES_DIR / "paper-table2.yaml")
    design = design_coil(CoilPlan(stored.schedule, stored.id, stored.document, "ismc-hinf"))
    ctx = multiprocessing.get_context("spawn")
    ready, stop, results = ctx.Event(), ctx.Event(), ctx.Queue()
    subscriber = ctx.Process(target=subscriber_main, args=(endpoint, args.mill, ready, stop, results))
    pacer_results = ctx.Queue()
    bare_pacer = ctx.Process(target=bare_pacer_main, args=(args.seconds, args.block_ms, pacer_results))
    archive_dir = Path(tempfile.mkdtemp(prefix="millsim-bench-")) if args.archive else None
    bus = ZenohBus.open(args.mill, listen=[endpoint])
    designer = cf.ThreadPoolExecutor(1)
    config = LiveConfig(
        mill=args.mill,
        block_periods=args.block_ms,
        record_every=record_every,
        archive_dir=archive_dir,
        archive_every=max(1, round(args.rate_hz / 100.0)),
        lag_window=int(args.seconds * 1000 / args.block_ms) + 2000,
    )
    mill = LiveMill(config, bus, designer)
    try:
        subscriber.start()
        if not ready.wait(60):
            raise SystemExit("benchmark: the subscriber process did not start")
        tune_for_real_time()  # as `millsim serve` does before its mill starts
        mill.start()
        mill.install_coil(design)
        time.sleep(1.0)  # the first coil is swapped in and the subscription has matched
        before, lag_before = bus.stats(), mill.lag.count
        with StealSampler() as steal:
            steal_before = steal.read()
            bare_pacer.start()
            started = time.perf_counter()
            time.sleep(args.seconds)
            wall_s = time.perf_counter() - started
            steal_after = steal.read()
        state = mill.state()
        after = bus.stats()
    finally:
        mill.close()
        stop.set()
        seen = results.get(timeout=30) if subscriber.is_alive() or not results.empty() else {}
        subscriber.join(10)
        bare_lags_ms = np.asarray(pacer_results.get(timeout=30) if bare_pacer.pid is not None else [0.0])
        bus.close()
        designer.shutdown()
    lags_ms = mill.lag.values_s()[lag_before - mill.lag.count :] * 1e3 if mill.lag.count > lag_before else np.zeros(1)
    published = after["published"] - before["published"]
    channels = design.params.n_loopers + design.params.n_stands
    dropped = after["dropped"] - before["dropped"] + state["telemetry"]["samples_dropped"]
    looper_keys = [k for k in seen if "/looper/" in k]
    received = sum(seen[k]["received"] for k in looper_keys)
    expected = sum(seen[k]["expected"] for k in looper_keys)
    block_ms = args.block_ms * 1.0
    spikes = lag_spikes(lags_ms, started, block_ms, LAG_LIMIT_MS, steal)
    stolen_s = steal_after - steal_before if steal_before is not None and steal_after is not None else None
    return {
        "seconds": args.seconds,
        "telemetry_rate_hz": args.rate_hz,
        "block_ms": block_ms,
        "loopers": len(looper_keys),
        "nproc": os.cpu_count(),
        "cpu": cpu_model(),
        "python": platform.python_version(),
        "lag_ms": {
            "p50": float(np.percentile(lags_ms, 50)),
            "p99": float(np.percentile(lags_ms, 99)),
            "max": float(lags_ms.max()),
        },
        "lag_p99_per_block": float(np.percentile(lags_ms, 99)) / block_ms,
        "blocks_over_10ms": int((lags_ms > LAG_LIMIT_MS).sum()),
        "blocks": int(lags_ms.size),
        "bare_pacer_lag_ms": {
            "p50": float(np.percentile(bare_lags_ms, 50)),
            "p99": float(np.percentile(bare_lags_ms, 99)),
            "max": float(bare_lags_ms.max()),
            "blocks_over_10ms": int((bare_lags_ms > LAG_LIMIT_MS).sum()),
        },
        "lag_spikes": spikes[:20],
        "steal_ms_per_100ms": dict(
            zip(("p50", "p90", "max"), np.percentile(steal.windows_ms(), [50, 90, 100]).round(1).tolist())
        )
        if steal.windows_ms()
        else None,
        "steal_fraction": None if stolen_s is None else stolen_s / (wall_s * os.cpu_count()),
        "overruns": state["overruns"],
        "published": published,
        "dropped": dropped,
        "drop_fraction": dropped / (published + dropped) if published + dropped else 0.0,
        "subscriber_loss_fraction": 1.0 - received / expected if expected else None,
        "looper_rate_per_configured": published / channels / wall_s / args.rate_hz,
        "subscriber_looper_samples": received,
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument(
        "--rate-hz", type=float, default=1000.0, help="telemetry rate (1 kHz divided by a whole number)"
    )
    parser.add_argument("--block-ms", type=int, default=5, help="control periods (1 ms) per real-time block")
    parser.add_argument("--mill", default="bench")
    parser.add_argument(
        "--no-archive",
        dest="archive",
        action="store_false",
        help="leave out the live MCAP archive (at 100 Hz by default, as `millsim serve` writes it)",
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    report = run(args)
    if args.json:
        print(json.dumps(report))
        return
    lag = report["lag_ms"]
    print(
        f"live mill, {report['loopers']} loopers at {report['telemetry_rate_hz']:g} Hz for {report['seconds']:g} s, "
        f"{report['block_ms']:g} ms blocks; {report['nproc']} x {report['cpu']}"
    )
    print(
        f"  lag ms       p50 {lag['p50']:.2f}   p99 {lag['p99']:.2f}   max {lag['max']:.2f}   "
        f"(p99 = {report['lag_p99_per_block']:.2f} blocks; overruns {report['overruns']})"
    )
    steal = "n/a" if report["steal_fraction"] is None else f"{report['steal_fraction']:.1%}"
    print(
        f"  over {LAG_LIMIT_MS:g} ms   {report['blocks_over_10ms']} of {report['blocks']} blocks; hypervisor steal "
        f"{steal} of the CPUs' time, per 100 ms {report['steal_ms_per_100ms']} ms"
    )
    bare = report["bare_pacer_lag_ms"]
    print(
        f"  peer         a bare process sleeping to the same deadlines: p50 {bare['p50']:.2f}   "
        f"p99 {bare['p99']:.2f}   max {bare['max']:.2f} ms, {bare['blocks_over_10ms']} blocks over {LAG_LIMIT_MS:g} ms"
    )
    for spike in report["lag_spikes"]:
        print(
            f"    spike at {spike['t_s']:.2f} s: {spike['lag_ms']:.1f} ms, steal in the 100 ms before it "
            f"{spike['steal_ms_in_last_100ms']} ms"
        )
    print(
        f"  published    {report['published']} samples, {report['looper_rate_per_configured']:.3f} x the configured "
        "rate"
    )
    print(f"  dropped      {report['dropped']} (drop fraction {report['drop_fraction']:.4f})")
    loss = report["subscriber_loss_fraction"]
    print(
        f"  subscriber   {report['subscriber_looper_samples']} looper samples, loss fraction "
        f"{'n/a' if loss is None else f'{loss:.4f}'}"
    )


if __name__ == "__main__":
    main()
