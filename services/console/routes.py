"""The console's routes: the page at ``/``, its assets under ``/console/static/`` (files of this package, so a
wheel serves them with no network), and the telemetry WebSocket ``/console/telemetry``.

Messages on the WebSocket are JSON text: ``hello`` (the frame rate), ``telemetry`` frames (one sample
instant: ``loopers`` and ``stands`` by number, each the payload of its Zenoh telemetry key), ``event`` (the
payload of the events key) and, once a second, ``stats`` (this client's sent and dropped frames).
"""

from __future__ import annotations

import asyncio
import time
from importlib import resources
from pathlib import Path

from fastapi import APIRouter, FastAPI, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from services.bus import codec
from services.console.hub import ConsoleClient, ConsoleHub

STATIC_DIR = Path(str(resources.files("services.console") / "static"))
STATS_EVERY_S = 1.0
PAGE_POLICY = "default-src 'self'; img-src 'self' data:; connect-src 'self'"  # nothing but this server

router = APIRouter(tags=["console"])


def install_console(app: FastAPI) -> None:
    """The page, its assets and the telemetry WebSocket on ``app``."""
    app.include_router(router)
    app.mount("/console/static", StaticFiles(directory=STATIC_DIR), name="console-static")


@router.get("/", include_in_schema=False)
async def console_page() -> FileResponse:
    return FileResponse(
        STATIC_DIR / "index.html", media_type="text/html", headers={"Content-Security-Policy": PAGE_POLICY}
    )


@router.websocket("/console/telemetry")
async def telemetry_socket(websocket: WebSocket) -> None:
    """Frames of the live mill at the hub's rate, through this client's bounded queue."""
    hub: ConsoleHub = websocket.app.state.runtime.console
    await websocket.accept()
    client = hub.connect()
    pump = asyncio.create_task(_pump(websocket, hub, client))
    try:
        while True:  # the browser sends nothing; this only notices it leaving
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                break
    except WebSocketDisconnect:
        pass
    finally:
        hub.disconnect(client)
        pump.cancel()  # it may be waiting on a browser that stopped reading
        await asyncio.gather(pump, return_exceptions=True)


async def _pump(websocket: WebSocket, hub: ConsoleHub, client: ConsoleClient) -> None:
    """Send the client's frames as they come, and its counters once a second."""
    await websocket.send_text(_text({"type": "hello", "rate_hz": hub.rate_hz, "queue_frames": hub.max_frames}))
    stats_due = time.monotonic() + STATS_EVERY_S
    try:
        while True:
            frame = await client.next_frame(STATS_EVERY_S)
            if frame is not None:
                await websocket.send_text(frame)
            if time.monotonic() >= stats_due:
                stats_due = time.monotonic() + STATS_EVERY_S
                await websocket.send_text(_text({"type": "stats", "sent": client.sent, "dropped": client.dropped}))
    except (WebSocketDisconnect, RuntimeError, OSError):  # the browser left while a frame was going out
        return


def _text(message: dict) -> str:
    return codec.encode(message).decode()
