"""Foxglove live: the live mill's messages on a Foxglove WebSocket server (the official ``foxglove-sdk``), with
the topics and JSON Schemas of the MCAP archives, so one Foxglove layout reads the live mill and its archives.
The only module that imports ``foxglove``.

Off unless ``millsim serve --foxglove-listen HOST:PORT`` (``MILLSIM_FOXGLOVE_LISTEN``) asks for it: the
protocol has no authentication, so it is opened only where the operator chose to. The server advertises no
client-publish capability: a viewer reads, it cannot steer.

The SDK keeps a bounded backlog per client and drops the oldest message when it fills, so a stalled viewer
costs the mill nothing; a channel nobody subscribes to is not even encoded.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import foxglove

from services.archive.schemas import KINDS, schema_record
from services.bus import codec
from services.telemetry import Message

BACKLOG_MESSAGES = 4096  # per client: a few tenths of a second of telemetry at 1 kHz
NEW_COIL_GAP_NS = 1_000_000_000  # simulated time falling back by more than this is a new coil's clock


class FoxgloveLive:
    """A Foxglove WebSocket server of one mill's telemetry and events; ``offer`` is the outbox tap."""

    def __init__(self, host: str, port: int, mill: str, backlog: int = BACKLOG_MESSAGES):
        self._context = foxglove.Context()  # not the SDK's global one: each server its own channels
        self._server = foxglove.start_server(
            name=f"millsim {mill}", host=host, port=port, context=self._context, message_backlog_size=backlog
        )
        self._schemas = {
            kind: foxglove.Schema(name=name, encoding=encoding, data=data)
            for kind in KINDS
            for name, encoding, data in [schema_record(kind)]
        }
        self._channels: dict[str, foxglove.Channel] = {}  # the telemetry thread's alone
        self._offset_ns = 0
        self._last_ns: int | None = None

    @property
    def port(self) -> int:
        """The port it listens on (the one chosen by the system for port 0)."""
        return self._server.port

    def offer(self, messages: Sequence[Message]) -> None:
        """Log each message on its topic's channel, timed on the wall clock (the payload's ``t`` stays the
        coil's simulated time)."""
        for message in messages:
            channel = self._channel(message)
            if channel.has_sinks():
                channel.log(codec.encode(message.payload), log_time=self._wall_ns(message.log_time_ns))

    def close(self) -> None:
        self._server.stop()

    def _channel(self, message: Message) -> foxglove.Channel:
        channel = self._channels.get(message.key)
        if channel is None:
            channel = foxglove.Channel(
                message.key,
                schema=self._schemas[message.kind],
                message_encoding="json",
                context=self._context,
                metadata={"kind": message.kind},
            )
            self._channels[message.key] = channel
        return channel

    def _wall_ns(self, log_time_ns: int) -> int:
        """Simulated time anchored to the wall clock at its coil's start, so a coil change (whose clock starts
        at 0 again) does not send a live viewer back in time."""
        if self._last_ns is None or log_time_ns < self._last_ns - NEW_COIL_GAP_NS:
            self._offset_ns = time.time_ns() - log_time_ns
            self._last_ns = log_time_ns
        else:
            self._last_ns = max(self._last_ns, log_time_ns)
        return self._offset_ns + log_time_ns
