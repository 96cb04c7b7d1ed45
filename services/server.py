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
import signal
import socket

import uvicorn

from services.api.app import create_app
from services.runtime import Runtime
from services.settings import SettingsError, settings_from_args

_log = logging.getLogger(__name__)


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
        _log.info(
            "millsim: REST on http://%s:%d (docs at /docs), zenoh %s %s, mill '%s'",
            settings.host,
            sock.getsockname()[1],
            settings.zenoh_resolved_mode,
            settings.zenoh_resolved_listen or settings.zenoh_connect,
            settings.mill,
        )
        config = uvicorn.Config(create_app(settings, runtime), log_level="info", lifespan="on")
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        with _deaf_to(signal.SIGTERM):  # a second SIGTERM must not cut the archives' close short
            runtime.close()
        sock.close()


@contextlib.contextmanager
def _deaf_to(sig: int):
    previous = signal.signal(sig, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(sig, previous)
