"""``millsim serve``: settings, then the runtime, then uvicorn on a socket bound before anything starts;
the runtime closes when uvicorn stops, on SIGINT (Ctrl-C) and on SIGTERM (docker stop, Kubernetes,
systemd) alike.

uvicorn handles both signals while it serves, then raises the one it caught again once it has shut down.
SIGINT's default handler makes that a ``KeyboardInterrupt``, and the runtime's ``close`` runs; SIGTERM's
would end the process on the spot, leaving the live archive unfinished and the children orphaned. So
``serve`` installs a handler that turns SIGTERM into ``Stopped`` too, before anything starts (a signal during
the first coil's design stops the start the same way).
"""

from __future__ import annotations

import contextlib
import logging
import re
import signal
import socket
import sys

import uvicorn

from services.allocator import tune_malloc
from services.api.app import create_app
from services.runtime import Runtime
from services.settings import SettingsError, settings_from_args

_log = logging.getLogger(__name__)
WEBSOCKETS = "websockets-sansio"  # uvicorn's current WebSocket protocol: its legacy one is deprecated, and slower


def bind_socket(host: str, port: int) -> socket.socket:
    """The listening socket, bound before anything starts so a taken port is one line, not a traceback."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise SettingsError(f"setting port={port}: cannot listen on {host}:{port}: {exc.strerror}") from None
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


class Stopped(Exception):
    """SIGTERM or SIGINT arrived: stop serving, close the runtime, exit 0."""


def _raise_stopped(signum: int, _frame) -> None:
    raise Stopped(signal.Signals(signum).name)


@contextlib.contextmanager
def stopped_by_signals():
    """SIGTERM and SIGINT raise ``Stopped`` in the main thread while this block runs (the handlers before it
    come back after)."""
    previous = {sig: signal.signal(sig, _raise_stopped) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _is_loopback(host: str) -> bool:
    return host in ("localhost", "::1") or host.startswith("127.")


def serve(args) -> None:
    """Run ``millsim serve`` until interrupted: the runtime, then uvicorn on the pre-bound socket."""
    tune_malloc()  # before any thread has an arena of its own
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    settings = settings_from_args(args)
    if not _is_loopback(settings.host) and settings.token() is None:
        _log.warning(
            "listening on %s without MILLSIM_API_TOKEN: anyone who reaches it can steer the mill", settings.host
        )
    sock = bind_socket(settings.host, settings.port)
    runtime = Runtime(settings)
    try:
        with stopped_by_signals():
            _run(settings, runtime, sock)
    except Stopped as stop:
        _log.info("millsim: %s received; stopped cleanly", stop)


def _run(settings, runtime: Runtime, sock: socket.socket) -> None:
    try:
        runtime.start()
        # no access log: the console polls /mill/state every second
        config = uvicorn.Config(
            create_app(settings, runtime), log_level="info", lifespan="on", access_log=False, ws=WEBSOCKETS
        )
        _AnnouncingServer(config, banner(settings, runtime, sock.getsockname()[1])).run(sockets=[sock])
    finally:
        with _deaf_to(signal.SIGTERM):  # a second SIGTERM must not cut the archives' close short
            runtime.close()
        sock.close()


class _AnnouncingServer(uvicorn.Server):
    """uvicorn's server, which prints where to go once it listens: the last lines of a start."""

    def __init__(self, config: uvicorn.Config, text: str):
        super().__init__(config)
        self._text = text

    async def startup(self, sockets=None) -> None:
        await super().startup(sockets)
        if self.started:
            print(self._text, file=sys.stderr, flush=True)


_CONSOLE_LINE = re.compile(r"^  console    http://\S+?:(\d+)/$", re.MULTILINE)


def banner_ports(text: str) -> list[int]:
    """The ports of every start's banner in a log of ``millsim serve`` (for tools that start it on port 0).

    >>> banner_ports("millsim is rolling mill 'hsm'. Open:\\n  console    http://127.0.0.1:41234/\\n")
    [41234]
    """
    return [int(port) for port in _CONSOLE_LINE.findall(text)]


def banner(settings, runtime: Runtime, port: int) -> str:
    """What is running and the URLs to open."""
    host = f"[{settings.host}]" if ":" in settings.host else settings.host
    url = f"http://{host}:{port}"
    zenoh = settings.zenoh_resolved_listen or settings.zenoh_connect or ["(from the zenoh config)"]
    lines = [
        f"millsim is rolling mill '{settings.mill}'. Open:",
        f"  console    {url}/",
        f"  API docs   {url}/docs",
        f"  Zenoh      {', '.join(zenoh)} ({settings.zenoh_resolved_mode}; keys millsim/{settings.mill}/**)",
    ]
    if runtime.foxglove is not None:
        lines.append(
            f"  Foxglove   ws://{host}:{runtime.foxglove.port} (Open connection; layout docs/foxglove-layout.json)"
        )
    lines.append("Stop with Ctrl-C.")
    return "\n".join(lines)


@contextlib.contextmanager
def _deaf_to(sig: int):
    previous = signal.signal(sig, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(sig, previous)
