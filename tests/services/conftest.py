"""Real servers for the service tests: uvicorn on an ephemeral 127.0.0.1 port in a thread, the runtime of
``millsim serve`` behind it, and Zenoh sessions on explicit tcp/127.0.0.1 endpoints with scouting off."""

import json
import socket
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
