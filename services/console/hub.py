"""The console's fan-out: the live mill's messages, decimated into frames, to every browser through a bounded
queue of its own.

The telemetry thread hands each block's messages to :meth:`ConsoleHub.offer` (an outbox tap). The hub keeps
one sample instant in ``stride``, joins the loopers and stands of that instant into one frame, encodes it once
and passes it to the event loop, where each client's queue takes it and drops its oldest frame when full. A
client that stops reading only loses its own frames: the telemetry thread never waits for the loop, the loop
never waits for a client.

>>> hub = ConsoleHub(sample_period_s=0.01, rate_hz=50.0)
>>> hub.stride, hub.every_ns
(2, 20000000)
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from services.bus import codec, keys
from services.telemetry import Message

DEFAULT_RATE_HZ = 50.0  # frames a second to a browser: smooth traces, a few kB per frame
DEFAULT_QUEUE_FRAMES = 64  # about a second at 50 Hz; older frames of a stalled client are dropped
RECENT_EVENTS = 50  # a browser that connects is sent the last events first


@dataclass(eq=False)  # clients are told apart by identity, in a set
class ConsoleClient:
    """One browser's bounded queue of encoded frames (text) and what it lost."""

    max_frames: int
    frames: collections.deque = field(default_factory=collections.deque)
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    sent: int = 0
    dropped: int = 0

    def push(self, frame: str) -> None:
        """Queue ``frame``; a full queue drops its oldest frame and counts it (runs on the event loop)."""
        if len(self.frames) >= self.max_frames:
            self.frames.popleft()
            self.dropped += 1
        self.frames.append(frame)
        self.ready.set()

    async def next_frame(self, timeout_s: float) -> str | None:
        """The oldest queued frame, waiting up to ``timeout_s`` for one if there is none (then None).
        A queued frame costs no timer: at 50 frames a second for each browser, timers would add up."""
        if not self.frames:
            self.ready.clear()
            try:
                async with asyncio.timeout(timeout_s):
                    await self.ready.wait()
            except TimeoutError:
                return None
        self.sent += 1
        return self.frames.popleft()


class ConsoleHub:
    """Frames for the browsers, from the live mill's telemetry and events."""

    def __init__(
        self, sample_period_s: float, rate_hz: float = DEFAULT_RATE_HZ, max_frames: int = DEFAULT_QUEUE_FRAMES
    ):
        self.stride = max(1, round(1.0 / (rate_hz * sample_period_s)))  # telemetry samples per frame
        self.every_ns = round(self.stride * sample_period_s * 1e9)
        self.rate_hz = 1.0 / (self.stride * sample_period_s)
        self.max_frames = max_frames
        self._clients: set[ConsoleClient] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._lock = threading.Lock()  # the client set, shared with the telemetry thread
        self._targets: dict[str, tuple[str, str]] = {}  # key -> ("loopers" | "stands", number), the tap's alone
        self._recent_events: collections.deque[str] = collections.deque(maxlen=RECENT_EVENTS)

    # --- the event loop's side -----------------------------------------------------------------------

    def connect(self) -> ConsoleClient:
        """A new client's queue (call on the event loop that serves it)."""
        client = ConsoleClient(self.max_frames)
        with self._lock:
            self._loop = asyncio.get_running_loop()
            self._clients.add(client)
            recent = list(self._recent_events)
        for event in recent:
            client.push(event)
        return client

    def disconnect(self, client: ConsoleClient) -> None:
        with self._lock:
            self._clients.discard(client)

    def clients(self) -> list[ConsoleClient]:
        with self._lock:
            return list(self._clients)

    def _deliver(self, frames: list[str]) -> None:
        for client in self.clients():
            for frame in frames:
                client.push(frame)

    # --- the telemetry thread's side -----------------------------------------------------------------

    def offer(self, messages: Sequence[Message]) -> None:
        """The outbox tap: a block's telemetry, or one event, in; frames out to the loop; never blocks.
        Events are kept for the browsers that connect later, telemetry is only framed while one watches."""
        if not messages:
            return
        with self._lock:
            loop = self._loop if self._clients else None
        is_event = messages[0].kind == "event"
        if loop is None and not is_event:
            return
        frames = _encoded(self.frames_of(messages))
        if is_event:
            with self._lock:
                self._recent_events.extend(frames)
        if loop is None or not frames:
            return
        with contextlib.suppress(RuntimeError):  # the loop closed under us: the server is stopping
            loop.call_soon_threadsafe(self._deliver, frames)

    def frames_of(self, messages: Sequence[Message]) -> list[dict[str, Any]]:
        """Events as they are; telemetry of every ``stride``-th sample instant, one frame per instant."""
        frames: list[dict[str, Any]] = []
        frame: dict[str, Any] | None = None
        for message in messages:
            if message.kind == "event":
                frames.append({"type": "event", **message.payload})
                continue
            if message.log_time_ns % self.every_ns:
                continue
            if frame is None or frame["t_ns"] != message.log_time_ns:
                frame = {"type": "telemetry", "t_ns": message.log_time_ns, "t": message.payload["t"]}
                frame["loopers"], frame["stands"] = {}, {}
                frames.append(frame)
            group, number = self._target(message.key)
            frame[group][number] = message.payload
        return frames

    def _target(self, key: str) -> tuple[str, str]:
        target = self._targets.get(key)
        if target is None:
            parsed = keys.parse_telemetry_key(key)
            if parsed is None:
                raise ValueError(f"console: {key!r} is not a telemetry key")
            target = self._targets[key] = (f"{parsed.unit}s", str(parsed.number))
        return target


def _encoded(frames: list[dict[str, Any]]) -> list[str]:
    """The frames as JSON text; a frame that cannot be JSON (the NaN of a diverged plant) is left out, as the
    bus leaves out its samples."""
    out = []
    for frame in frames:
        try:
            out.append(codec.encode(frame).decode())
        except ValueError:
            continue
    return out
