"""``millsim serve``: settings, then the runtime, then uvicorn on a socket bound before anything starts;
the runtime closes when uvicorn stops (Ctrl-C, SIGTERM)."""

from __future__ import annotations

import logging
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
        runtime.close()
        sock.close()
