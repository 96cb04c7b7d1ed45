"""The console's fan-out on its own: decimation into frames of one sample instant with the payloads untouched,
a bounded queue per client that drops its oldest frames, events kept for late clients; and, behind a real
server, a browser socket that never reads leaves the other browsers their frames."""

import asyncio
import base64
import itertools
import json
import os
import socket
import threading
import time

import pytest
import websockets

from services.bus import keys
from services.console.hub import ConsoleHub
from services.telemetry import Message

pytestmark = pytest.mark.timeout(120)

SAMPLE_NS = 10_000_000  # 100 Hz telemetry


def block(first_sample: int, samples: int, loopers=6, stands=7) -> list[Message]:
    """Telemetry messages as the outbox hands them: per sample instant, loopers then stands."""
    out = []
    for k in range(first_sample, first_sample + samples):
        t_ns = k * SAMPLE_NS
        for n in range(1, loopers + 1):
            out.append(Message(keys.looper_telemetry(n), "looper_telemetry", t_ns, {"t": t_ns / 1e9, "theta_deg": n}))
        for n in range(1, stands + 1):
            out.append(Message(keys.stand_telemetry(n), "stand_telemetry", t_ns, {"t": t_ns / 1e9, "speed_m_s": n}))
    return out


def event(t_s: float, detail: str) -> list[Message]:
    return [Message(keys.events(), "event", round(t_s * 1e9), {"t": t_s, "kind": "fault", "detail": detail})]


def test_frames_hold_one_instant_in_stride_with_every_looper_and_stand_as_published():
    hub = ConsoleHub(sample_period_s=0.01, rate_hz=50.0)
    messages = block(0, 10)
    frames = hub.frames_of(messages)
    assert [f["t_ns"] for f in frames] == [0, 20_000_000, 40_000_000, 60_000_000, 80_000_000]
    for frame in frames:
        assert sorted(frame["loopers"], key=int) == [str(n) for n in range(1, 7)]
        assert sorted(frame["stands"], key=int) == [str(n) for n in range(1, 8)]
        published = {m.key: m.payload for m in messages if m.log_time_ns == frame["t_ns"]}
        assert frame["loopers"]["4"] is published[keys.looper_telemetry(4)]
    assert hub.frames_of(event(1.5, "x")) == [{"type": "event", "t": 1.5, "kind": "fault", "detail": "x"}]


def test_slower_telemetry_than_the_console_rate_is_framed_whole():
    hub = ConsoleHub(sample_period_s=0.05, rate_hz=50.0)  # 20 Hz telemetry
    assert hub.stride == 1 and hub.rate_hz == pytest.approx(20.0)


def test_a_client_that_does_not_read_keeps_its_newest_frames_and_costs_the_others_none():
    hub = ConsoleHub(sample_period_s=0.01, rate_hz=50.0, max_frames=8)

    async def scenario():
        reader, stalled = hub.connect(), hub.connect()
        received = []

        async def read_all():
            while True:
                received.append(json.loads(await reader.next_frame(5.0)))

        task = asyncio.create_task(read_all())

        def telemetry_thread():  # a block of ten samples every 5 ms: twice real time at 100 Hz
            for i in range(20):
                hub.offer(block(10 * i, 10))
                time.sleep(0.005)

        producer = threading.Thread(target=telemetry_thread)
        producer.start()
        await asyncio.to_thread(producer.join)
        await asyncio.sleep(0.2)
        task.cancel()
        return received, stalled

    received, stalled = asyncio.run(scenario())
    assert [f["t_ns"] for f in received] == [2 * SAMPLE_NS * i for i in range(100)]
    assert len(stalled.frames) == 8 and stalled.dropped == 92
    assert json.loads(stalled.frames[-1])["t_ns"] == received[-1]["t_ns"]


def test_events_before_a_client_connects_are_sent_to_it_first_and_telemetry_is_not_kept():
    hub = ConsoleHub(sample_period_s=0.01)
    hub.offer(block(0, 10))
    hub.offer(event(0.5, "first"))
    hub.offer(event(0.6, "second"))

    async def first_frames():
        client = hub.connect()
        return [json.loads(await client.next_frame(1.0)) for _ in range(2)], len(client.frames)

    frames, left = asyncio.run(first_frames())
    assert [f["detail"] for f in frames] == ["first", "second"] and left == 0


def open_stalled_socket(url: str) -> socket.socket:
    """A WebSocket client that completes the handshake and then never reads, with a small receive buffer."""
    host, port = url.removeprefix("http://").split(":")
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect((host, int(port)))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        (
            f"GET /console/telemetry HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    assert sock.recv(12) == b"HTTP/1.1 101"
    return sock


@pytest.mark.service
def test_a_stalled_browser_socket_drops_its_own_frames_while_another_browser_gets_all_of_its(live_server, wait_for):
    hub = live_server.runtime.console
    before = set(hub.clients())
    stalled_socket = open_stalled_socket(live_server.url)
    try:
        stalled = wait_for(lambda: next(iter(set(hub.clients()) - before), None), what="the stalled client")
        wait_for(lambda: stalled.dropped > 0, timeout_s=60, what="the stalled client's queue to overflow")

        async def count_frames(seconds: float) -> list[int]:
            uri = live_server.url.replace("http://", "ws://") + "/console/telemetry"
            async with websockets.connect(uri) as ws:
                t_ns, end = [], time.monotonic() + seconds
                while time.monotonic() < end:
                    message = json.loads(await ws.recv())
                    if message["type"] == "telemetry":
                        t_ns.append(message["t_ns"])
                return t_ns

        t_ns = asyncio.run(count_frames(2.0))
        step = hub.every_ns
        assert len(t_ns) >= 0.8 * 2.0 * hub.rate_hz
        assert all(b - a == step for a, b in itertools.pairwise(t_ns)), "the reading browser lost frames"
        assert len(stalled.frames) == hub.max_frames
        assert live_server.runtime.mill.state()["telemetry"]["samples_dropped"] == 0
    finally:
        stalled_socket.close()
