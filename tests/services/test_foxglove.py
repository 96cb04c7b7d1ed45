"""Foxglove live, read by a real Foxglove WebSocket client spoken with ``websockets``: the subscribe flow of the
Foxglove WebSocket protocol (serverInfo, advertise, subscribe, binary message frames). foxglove-sdk 0.30 names
it ``foxglove.sdk.v1`` and refuses the older ``foxglove.websocket.v1`` name alone, so the client offers both, as
the Foxglove app does. The server advertises the archives' topics with the archives' JSON Schemas, and a
subscription brings looper telemetry whose fields are the schema's. The shipped layout names those topics."""

import asyncio
import json
import struct
import time
from pathlib import Path

import pytest
import websockets

from services.archive.schemas import SCHEMAS, schema_record
from services.bus import keys
from services.foxglove_layout import layout

pytestmark = [pytest.mark.service, pytest.mark.timeout(120)]

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove-layout.json"
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01  # binary opcode of a subscribed message: subscription id (u32), log time (u64), payload


async def subscribe_and_read(url: str, topic: str, count: int):
    """serverInfo, the advertised channels, and ``count`` messages of ``topic`` after subscribing to it."""
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=2**24) as ws:
        assert ws.subprotocol in SUBPROTOCOLS
        server_info, channels = None, {}
        deadline = time.monotonic() + 20
        while topic not in channels:
            assert time.monotonic() < deadline, f"{topic} was not advertised"
            message = json.loads(await ws.recv())
            if message["op"] == "serverInfo":
                server_info = message
            elif message["op"] == "advertise":
                channels.update({c["topic"]: c for c in message["channels"]})
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channels[topic]["id"]}]}))
        received = []
        while len(received) < count:
            frame = await asyncio.wait_for(ws.recv(), 10)
            if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                subscription, log_time_ns = struct.unpack_from("<IQ", frame, 1)
                received.append((subscription, log_time_ns, json.loads(frame[13:])))
        return server_info, channels, received


def test_a_foxglove_client_gets_looper_telemetry_with_the_archive_schema(live_server):
    url = f"ws://127.0.0.1:{live_server.runtime.foxglove.port}"
    topic = keys.looper_telemetry(4, live_server.mill)
    before_ns = time.time_ns()
    server_info, channels, received = asyncio.run(subscribe_and_read(url, topic, 20))
    assert server_info["name"] == f"millsim {live_server.mill}"
    assert "clientPublish" not in server_info.get("capabilities", [])  # a viewer cannot steer
    name, encoding, data = schema_record("looper_telemetry")
    channel = channels[topic]
    assert (channel["encoding"], channel["schemaName"], channel["schemaEncoding"]) == ("json", name, encoding)
    assert json.loads(channel["schema"]) == json.loads(data)
    assert keys.stand_telemetry(7, live_server.mill) in channels
    fields = set(SCHEMAS["looper_telemetry"]["properties"])
    for subscription, log_time_ns, payload in received:
        assert subscription == 7 and set(payload) == fields
        assert before_ns - 60e9 < log_time_ns < time.time_ns() + 1e9  # the wall clock, not the coil's
    seqs = [p["seq"] for _, _, p in received]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))


def test_the_shipped_layout_is_the_generators_and_plots_the_archive_topics():
    shipped = json.loads(LAYOUT.read_text())
    assert shipped == layout()  # python -m services.foxglove_layout > docs/foxglove-layout.json
    paths = [json_path(s["value"]) for c in shipped["configById"].values() for s in c.get("paths", [])]
    for n in range(1, 7):
        for field in ("theta_deg", "theta_ref_deg", "sigma_mpa", "sigma_ref_mpa"):
            assert (keys.looper_telemetry(n), field) in paths
    assert {(keys.stand_telemetry(n), "speed_m_s") for n in range(1, 8)} <= set(paths)
    for topic, field in paths:
        kind = "looper_telemetry" if "/looper/" in topic else "stand_telemetry"
        assert field in SCHEMAS[kind]["properties"], (topic, field)
    topics = {c.get("topicPath") for c in shipped["configById"].values()}
    assert json.dumps(keys.events()) in topics


def json_path(value: str) -> tuple[str, str]:
    """(topic, field) of a message path whose topic is a quoted JSON string."""
    topic, end = json.JSONDecoder().raw_decode(value)
    assert value[end] == "."
    return topic, value[end + 1 :]
