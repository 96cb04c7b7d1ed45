"""Live-mode benchmark: the live mill at 1 kHz telemetry with a Zenoh subscriber attached.

Rolls ``schedules/paper-table2.yaml`` (six loopers, ``ismc-hinf``) in real time for ``--seconds``, with a
subscriber in another process on ``millsim/<mill>/**`` (a client elsewhere on the network, not competing
for this process's GIL), and prints the pacing lag (wall minus simulated time per block: p50, p99, max),
the drop fraction on the real-time side (bus queue and telemetry hand-off) and the loss the subscriber
saw (gaps in ``seq``). The peers in the same run: lag against the block period, rates against the
configured rate.

    .venv/bin/python benchmarks/live.py --seconds 60            # the README figures
    .venv/bin/python benchmarks/live.py --seconds 10 --json     # for machines

``--console-clients 10`` adds the console: its hub on the outbox, uvicorn serving its WebSocket in this
process (as ``millsim serve`` does), and in another process nine browsers' sockets that read every frame and
one that connects and never reads. The run alternates phases of ``--phase-s`` with no console client and
with the ten, ``--rounds`` times, and reports the mill's lag p99 with the clients as a ratio to the p99
without them, over the same minutes (``--record`` writes ``docs/measurements/live-console.json``, and
``docs/measurements/live.json`` without clients).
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
from dataclasses import replace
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


def console_clients_main(url: str, readers: int, connect, disconnect, results) -> None:
    """Browsers of the console: ``readers`` sockets that read every frame and one that never reads, opened
    each time ``connect`` is set and closed when ``disconnect`` is; per phase, the frames each reader got."""
    import asyncio

    import websockets

    from tests.services.test_console_hub import open_stalled_socket

    async def read(uri, counts, i, stop):
        async with websockets.connect(uri, max_size=2**22) as ws:
            while not stop.is_set():
                try:
                    message = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                counts[i] += message.startswith('{"type":"telemetry"')

    async def phase():
        stop = asyncio.Event()
        counts = [0] * readers
        uri = url.replace("http://", "ws://") + "/console/telemetry"
        stalled = open_stalled_socket(url)
        tasks = [asyncio.create_task(read(uri, counts, i, stop)) for i in range(readers)]
        started, cpu_started = time.monotonic(), time.process_time()
        await asyncio.to_thread(disconnect.wait)
        stop.set()
        await asyncio.gather(*tasks)
        stalled.close()
        seconds = time.monotonic() - started
        return {
            "frames_per_reader": counts,
            "seconds": seconds,
            "client_process_cpu": (time.process_time() - cpu_started) / seconds,
        }

    while True:
        connect.wait()
        connect.clear()
        if disconnect.is_set():  # the benchmark is over
            return
        results.put(asyncio.run(phase()))


def serve_console(hub):
    """uvicorn in a thread of this process with the console's routes on ``hub``; (server, thread, url)."""
    from types import SimpleNamespace

    import uvicorn
    from fastapi import FastAPI

    from services.console.routes import install_console
    from services.server import WEBSOCKETS, bind_socket

    app = FastAPI()
    install_console(app)
    app.state.runtime = SimpleNamespace(console=hub)
    sock = bind_socket("127.0.0.1", 0)
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False, ws=WEBSOCKETS))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, name="uvicorn", daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.05)
    return server, thread, f"http://127.0.0.1:{sock.getsockname()[1]}"


def console_phases(args, mill, hub, url: str) -> dict:
    """Alternate phases without and with the console's clients; the lag of each phase's blocks."""
    import numpy as np

    ctx = multiprocessing.get_context("spawn")
    connect, disconnect, results = ctx.Event(), ctx.Event(), ctx.Queue()
    clients = ctx.Process(
        target=console_clients_main, args=(url, args.console_clients - 1, connect, disconnect, results)
    )
    clients.start()
    phases = []
    try:
        for _ in range(args.rounds):
            for with_clients in (False, True):
                disconnect.clear()
                if with_clients:
                    connect.set()
                first, cpu_started = mill.lag.count, time.process_time()
                time.sleep(args.phase_s)
                lags_ms = mill.lag.values_s()[first - mill.lag.count :] * 1e3
                phase = {
                    "clients": args.console_clients if with_clients else 0,
                    "lags_ms": lags_ms,
                    "mill_process_cpu": (time.process_time() - cpu_started) / args.phase_s,  # cores' worth
                }
                if with_clients:
                    phase["stalled_dropped"] = max((c.dropped for c in hub.clients()), default=0)
                    disconnect.set()
                    phase.update(results.get(timeout=60))
                phases.append(phase)
    finally:
        disconnect.set()
        connect.set()
        clients.join(30)
    none = np.concatenate([p["lags_ms"] for p in phases if not p["clients"]])
    with_clients = np.concatenate([p["lags_ms"] for p in phases if p["clients"]])
    p99_none, p99_with = float(np.percentile(none, 99)), float(np.percentile(with_clients, 99))
    return {
        "clients": args.console_clients,
        "stalled_clients": 1,
        "phase_s": args.phase_s,
        "rounds": args.rounds,
        "frame_rate_hz": hub.rate_hz,
        "lag_ms_none": {"p50": float(np.percentile(none, 50)), "p99": p99_none, "max": float(none.max())},
        "lag_ms_clients": {
            "p50": float(np.percentile(with_clients, 50)),
            "p99": p99_with,
            "max": float(with_clients.max()),
        },
        "lag_p99_ratio": p99_with / p99_none,
        # each phase with the clients against the phase without them just before it: the same spell of the machine
        "paired_p99_ratios": [
            round(float(np.percentile(b["lags_ms"], 99) / np.percentile(a["lags_ms"], 99)), 3)
            for a, b in zip(phases[::2], phases[1::2])
        ],
        "phase_lag_p99_ms": [{"clients": p["clients"], "p99": float(np.percentile(p["lags_ms"], 99))} for p in phases],
        "mill_process_cpu": {
            "none": float(np.mean([p["mill_process_cpu"] for p in phases if not p["clients"]])),
            "clients": float(np.mean([p["mill_process_cpu"] for p in phases if p["clients"]])),
        },
        "client_process_cpu": float(np.mean([p["client_process_cpu"] for p in phases if p["clients"]])),
        "reader_frames_per_s": [round(min(p["frames_per_reader"]) / p["seconds"], 1) for p in phases if p["clients"]],
        "stalled_dropped_frames": [p["stalled_dropped"] for p in phases if p["clients"]],
    }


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
    from services.console.hub import ConsoleHub
    from services.live.coils import CoilPlan, design_coil
    from services.live.config import LiveConfig
    from services.live.mill import LiveMill
    from services.live.pacing import tune_for_real_time
    from services.schedule_store import ScheduleStore
    from services.shipped import SCHEDULES_DIR

    load_at_start = os.getloadavg()[0]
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
    hub = ConsoleHub(record_every * config.period_s) if args.console_clients else None
    if hub is not None:
        config = replace(config, lag_window=int(2 * args.rounds * args.phase_s * 1000 / args.block_ms) + 2000)
        web_server, web_thread, url = serve_console(hub)
    mill = LiveMill(config, bus, designer, taps=[hub.offer] if hub else [])
    console = None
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
            if hub is None:
                time.sleep(args.seconds)
            else:
                console = console_phases(args, mill, hub, url)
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
        if hub is not None:
            web_server.should_exit = True
            web_thread.join(10)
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
        "seconds": wall_s,
        "load_average_1min": {"start": load_at_start, "end": os.getloadavg()[0]},  # other processes on the machine
        "console": console,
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
    parser.add_argument(
        "--console-clients", type=int, default=0, help="browsers on the console, one of them stalled (e.g. 10)"
    )
    parser.add_argument("--phase-s", type=float, default=20.0, help="seconds of each phase with --console-clients")
    parser.add_argument(
        "--rounds", type=int, default=3, help="phases without and with the clients, with --console-clients"
    )
    parser.add_argument(
        "--record", action="store_true", help="write docs/measurements/live.json (live-console.json with clients)"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.console_clients == 1:
        parser.error("--console-clients: at least 2 (one stalled, the others reading)")
    report = run(args)
    if args.record:
        from services.docs.measurements import write_measurement

        name = "live" if report["console"] is None else "live-console"
        figures = {k: v for k, v in report.items() if k not in ("lag_spikes",)}
        print(write_measurement(REPO, name, figures), file=sys.stderr)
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
    console = report["console"]
    if console:
        print(
            f"  console      {console['clients']} clients (1 stalled), {console['rounds']} rounds of "
            f"{console['phase_s']:g} s without and with them: lag p99 {console['lag_ms_none']['p99']:.2f} ms -> "
            f"{console['lag_ms_clients']['p99']:.2f} ms, ratio {console['lag_p99_ratio']:.3f} (bar 1.2)"
        )
        print(
            f"               readers got {console['reader_frames_per_s']} frames/s (the slowest of each phase), "
            f"the stalled one dropped {console['stalled_dropped_frames']}"
        )
        print(f"               paired p99 ratios, round by round: {console['paired_p99_ratios']}")
        cpu = console["mill_process_cpu"]
        print(
            f"               CPU of the mill's process {cpu['none']:.3f} -> {cpu['clients']:.3f} cores, of the "
            f"clients' process {console['client_process_cpu']:.3f} cores"
        )


if __name__ == "__main__":
    main()
