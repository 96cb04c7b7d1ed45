"""Real servers for the service tests: uvicorn on an ephemeral 127.0.0.1 port in a thread, the runtime of
``millsim serve`` behind it, and Zenoh sessions on explicit tcp/127.0.0.1 endpoints with scouting off."""

import json
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
import uvicorn
import zenoh

from services.api.app import create_app
from services.bus import keys
from services.bus.zenoh_bus import build_config
from services.regress.screenshot import CHROMIUM, FLAGS
from services.runtime import Runtime
from services.server import WEBSOCKETS, bind_socket
from services.settings import Settings

STARTUP_TIMEOUT_S = 180  # a fresh checkout compiles the numba kernels (~20 s) and synthesises six controllers


def free_endpoint() -> str:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


def poll_until(predicate, timeout_s=10.0, what="condition", poll_s=0.02):
    """The predicate's first truthy value, or AssertionError after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(poll_s)


@pytest.fixture
def zenoh_endpoint():
    """A free tcp/127.0.0.1 endpoint."""
    return free_endpoint()


@pytest.fixture
def wait_for():
    """``wait_for(predicate, timeout_s, what)``: poll until the predicate's value is truthy, and return it."""
    return poll_until


@dataclass
class Server:
    url: str
    settings: Settings
    runtime: Runtime
    zenoh_endpoint: str

    def client(self, **kwargs) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=30.0, **kwargs)

    @property
    def mill(self) -> str:
        return self.settings.mill


@contextmanager
def running_server(archive_dir: Path, **overrides):
    """``millsim serve`` in-process: the runtime started first (as the CLI does), then uvicorn in a thread."""
    endpoint = free_endpoint()
    options = {
        "port": 0,
        "zenoh_listen": [endpoint],
        "zenoh_connect": None,
        "zenoh_config": None,
        "zenoh_mode": None,
        "archive_dir": archive_dir,
        "api_token": None,
        "telemetry_rate_hz": 100.0,
        "workers": 2,
        "foxglove_listen": "127.0.0.1:0",  # the system picks the port: Runtime.foxglove.port
        "reports_dir": archive_dir / "reports",
    }
    settings = Settings(**{**options, **overrides})
    sock = bind_socket("127.0.0.1", 0)
    runtime = Runtime(settings)
    server = thread = None
    switch_interval = sys.getswitchinterval()
    try:
        runtime.start()
        runtime.wait_ready()  # no worker process is still importing when the tests measure latencies
        sys.setswitchinterval(0.001)  # as `millsim serve` does
        server = uvicorn.Server(
            uvicorn.Config(
                create_app(settings, runtime), log_level="warning", timeout_graceful_shutdown=5, ws=WEBSOCKETS
            )
        )
        thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, name="uvicorn", daemon=True)
        thread.start()
        poll_until(lambda: server.started, timeout_s=30, what="uvicorn to start")
        url = f"http://127.0.0.1:{sock.getsockname()[1]}"
        with httpx.Client(base_url=url) as client:
            poll_until(
                lambda: client.get("/mill/state").json()["rolling"],
                timeout_s=STARTUP_TIMEOUT_S,
                what="the live mill to roll",
                poll_s=0.1,
            )
        yield Server(url, settings, runtime, endpoint)
    finally:
        sys.setswitchinterval(switch_interval)
        if server is not None:
            server.should_exit = True
            thread.join(30)
        runtime.close()
        sock.close()


@pytest.fixture(scope="session")
def live_server(tmp_path_factory):
    """The default server: 100 Hz telemetry, two run workers, no token."""
    with running_server(tmp_path_factory.mktemp("runs"), max_queued_runs=32) as server:
        yield server


@pytest.fixture(scope="session")
def guarded_server(tmp_path_factory):
    """A server with MILLSIM_API_TOKEN set and a run queue of two behind one worker."""
    with running_server(
        tmp_path_factory.mktemp("guarded-runs"), mill="guarded", api_token="s3cret", max_queued_runs=2, workers=1
    ) as server:
        yield server


@pytest.fixture
def client(live_server):
    with live_server.client() as c:
        yield c


@pytest.fixture
def zenoh_session(live_server):
    """A peer session connected to the server's endpoint only."""
    session = zenoh.open(build_config("peer", listen=[], connect=[live_server.zenoh_endpoint]))
    yield session
    session.close()


class Collector:
    """Subscriber callback keeping (arrival time, decoded payload) per key."""

    def __init__(self):
        self.lock = threading.Lock()
        self.samples: dict[str, list[tuple[float, dict]]] = {}

    def __call__(self, sample):
        arrived = time.monotonic()
        payload = json.loads(sample.payload.to_bytes())
        with self.lock:
            self.samples.setdefault(str(sample.key_expr), []).append((arrived, payload))

    def of(self, key) -> list[tuple[float, dict]]:
        with self.lock:
            return list(self.samples.get(key, []))

    def keys(self) -> set[str]:
        with self.lock:
            return set(self.samples)

    def clear(self):
        with self.lock:
            self.samples.clear()

    def first(self, key, predicate, after=0.0):
        """Arrival time and payload of the first sample on ``key`` after ``after`` that matches."""
        for arrived, payload in self.of(key):
            if arrived >= after and predicate(payload):
                return arrived, payload
        return None


@pytest.fixture
def telemetry(live_server, zenoh_session):
    """A subscriber on ``millsim/<mill>/**`` that has already seen telemetry of every looper."""
    collector = Collector()
    subscriber = zenoh_session.declare_subscriber(keys.everything(live_server.mill), collector)
    looper_keys = {keys.looper_telemetry(n, live_server.mill) for n in range(1, 7)}
    poll_until(lambda: looper_keys <= collector.keys(), timeout_s=10, what="telemetry of six loopers")
    yield collector
    subscriber.undeclare()


@pytest.fixture(scope="module")
def browser():
    """Debian's headless Chromium driven by Playwright (``make test`` installs it; Playwright downloads nothing).

    One per module, not per session: Playwright's sync API keeps an event loop running in this thread while it
    is open, and an ``asyncio.run`` in a later test would find it."""
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).is_file():
        pytest.fail(f"no {CHROMIUM}: `make test` installs it (apt-get install -y chromium)")
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=list(FLAGS))
        yield chromium
        chromium.close()


LOOPBACK = ("http://127.0.0.1:", "ws://127.0.0.1:")


@dataclass
class BrowserPage:
    """A page of a fresh browser context; ``sent`` is every request that reached the browser's network stack
    (a request refused by the page's Content-Security-Policy never does), ``blocked`` what the policy refused."""

    page: object
    sent: list[str]
    blocked: list[str]

    def remote_requests(self) -> list[str]:
        """The requests that would have left this machine (each one was aborted instead)."""
        return [url for url in self.sent if not url.startswith(LOOPBACK)]


@contextmanager
def _browser_page(browser, server: Server):
    context = browser.new_context(base_url=server.url, viewport={"width": 1500, "height": 1100}, accept_downloads=True)
    sent: list[str] = []
    blocked: list[str] = []

    def only_loopback(route):
        sent.append(route.request.url)
        if route.request.url.startswith(LOOPBACK):
            route.continue_()
        else:
            route.abort()

    context.route("**/*", only_loopback)
    page = context.new_page()
    page.on("websocket", lambda socket: sent.append(socket.url))
    page.on("requestfailed", lambda request: request.failure == "csp" and blocked.append(request.url))
    try:
        yield BrowserPage(page, sent, blocked)
    finally:
        context.close()


@pytest.fixture
def browser_page(browser):
    """``with browser_page(server) as bp:`` a fresh page of a fresh context, recording its requests."""
    return lambda server: _browser_page(browser, server)


@pytest.fixture
def console(browser_page, live_server):
    """The console of the default server, loaded, with its first frames drawn."""
    with browser_page(live_server) as bp:
        bp.page.goto("/")
        bp.page.wait_for_function("() => Number(document.getElementById('frames').dataset.count) > 10", timeout=30_000)
        yield bp


@pytest.fixture(scope="session")
def hostile_server(tmp_path_factory):
    """A server for hostile input and fuzzing, apart from the default one: its own mill, one run worker, runs of
    at most 2 s and sweeps of at most 20 s of simulated time, and coil changes cancelled after 1 s of synthesis."""
    with running_server(
        tmp_path_factory.mktemp("hostile-runs"),
        mill="hostile",
        workers=1,
        max_queued_runs=4,
        max_run_sim_s=2.0,
        max_sweep_sim_s=20.0,
        coil_design_timeout_s=1.0,
    ) as server:
        yield server


PEER_SCRIPT = """
import sys, time
period, until = 0.005, time.perf_counter() + float(sys.argv[1])
print("ready", flush=True)
due, worst = time.perf_counter(), 0.0
while due < until:
    due += period
    delay = due - time.perf_counter()
    if delay > 0:
        time.sleep(delay)
    worst = max(worst, time.perf_counter() - due)
print(worst, flush=True)
"""

LAG_LIMIT_S = 0.020  # issue 12: the mill's lag max over the second after hostile input
PEER_MARGIN_S = 0.010


class LagWindow:
    """The mill's own lag over the next ``seconds`` (``LiveMill.lag``), beside a bare process that sleeps to the
    same 5 ms deadlines meanwhile: a late block the bare peer saw too is the machine's, not the input's."""

    def __init__(self, server: Server, seconds: float = 1.0):
        self.mill = server.runtime.mill
        self.seconds = seconds

    def __enter__(self):
        self.peer = subprocess.Popen(
            [sys.executable, "-c", PEER_SCRIPT, str(self.seconds)], stdout=subprocess.PIPE, text=True
        )
        assert self.peer.stdout.readline().strip() == "ready"
        self.count = self.mill.lag.count
        return self

    def __exit__(self, *exc):
        peer_worst_s = float(self.peer.stdout.readline())
        self.peer.wait(5)
        self.peer.stdout.close()
        lags = self.mill.lag.since(self.count)
        self.mill_worst_s = float(lags.max()) if lags.size else 0.0
        self.peer_worst_s = peer_worst_s
        self.blocks = int(lags.size)

    def kept_pace(self, idle: "LagWindow") -> bool:
        """Under 20 ms, or no worse (by 10 ms) than the bare peer over the same second, or than the mill itself
        over the idle second before (the test process hosts three servers, whose threads share one GIL)."""
        floor = max(self.peer_worst_s, idle.mill_worst_s) + PEER_MARGIN_S
        return self.mill_worst_s < max(LAG_LIMIT_S, floor)

    def __str__(self) -> str:
        return f"lag max {1e3 * self.mill_worst_s:.1f} ms, the bare peer's {1e3 * self.peer_worst_s:.1f} ms"


def assert_mill_keeps_pace(server: Server, act, attempts: int = 5) -> list:
    """Run ``act()`` at the start of a ``LagWindow`` until the mill kept pace over it, at most ``attempts``
    times (on a loaded 2-core runner a window may be the machine's, while an input that stalls the mill
    stalls it each time); each try is compared with an idle window just before it. Returns what ``act``
    returned."""
    tries, results = [], []
    for _ in range(attempts):
        with LagWindow(server) as idle:
            pass
        with LagWindow(server) as window:
            results.append(act())
        tries.append(f"{window} (idle before: {1e3 * idle.mill_worst_s:.1f} ms)")
        if window.kept_pace(idle):
            return results
    raise AssertionError(f"the mill fell behind after each of {attempts} tries: {'; '.join(tries)}")
