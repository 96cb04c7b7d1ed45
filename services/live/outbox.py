"""The live mill's telemetry thread: blocks and events arrive through a bounded queue and leave as messages
on the bus and in the coil's archive. A full queue drops the item and counts it, so a slow bus or disk
never stalls the pacing thread."""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, Protocol

import numpy as np

from millsim.params import MillParams
from millsim.physics.mill import layout_of
from millsim.sim.engine import Block
from services.archive.metadata import metadata_text
from services.bus import keys
from services.live.coils import Coil
from services.live.config import LiveConfig
from services.live.segments import CoilArchives
from services.telemetry import Message, MillSamples, telemetry_messages

_log = logging.getLogger(__name__)

Tap = Callable[[list[Message]], None]
"""A reader of the messages the bus was given (the console, Foxglove): called on the telemetry thread with
each block's messages, or one event, so it must not block; it drops what it cannot take."""
Taps = Sequence[Tap]


class Publisher(Protocol):
    """What the live mill needs from a bus (``services.bus.zenoh_bus.ZenohBus`` is one)."""

    def publish(self, key: str, payload: dict[str, Any]) -> bool: ...

    def publish_event(self, t: float, kind: str, detail: str, **fields: Any) -> bool: ...

    def stats(self) -> dict[str, int]: ...


class _BlockItem(NamedTuple):
    coil: Coil
    block: Block
    params: MillParams
    controllers: tuple[str, ...]


class _EventItem(NamedTuple):
    coil: Coil | None
    t_s: float
    kind: str
    detail: str
    fields: dict


_STOP = object()


class Outbox:
    """The telemetry thread, its queue and its drop counters; ``on_error`` hears of an archive that failed,
    ``taps`` read the messages after the bus."""

    def __init__(self, config: LiveConfig, bus: Publisher, on_error: Callable[[str], None], taps: Taps = ()):
        self.config = config
        self.bus = bus
        self._queue: queue.Queue = queue.Queue(maxsize=config.outbox_size)
        self._lock = threading.Lock()  # the counters, shared with the pacing and request threads
        self.blocks_dropped = 0
        self.samples_dropped = 0
        self.events_dropped = 0
        self.archives = CoilArchives(config, on_error)  # the telemetry thread's alone
        self._taps = tuple(taps)  # each hears every message after the bus
        self._thread = threading.Thread(target=self._loop, name=f"millsim-telemetry-{config.mill}", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        """Send what is queued, then close the coil's archive."""
        if self._thread.is_alive():
            self._queue.put(_STOP)
            self._thread.join()
        self.archives.close()

    def offer_block(self, coil: Coil, block: Block, params: MillParams, controllers: tuple[str, ...]) -> None:
        """Queue one block's samples; if the queue is full, count the block and its messages as dropped."""
        try:
            self._queue.put_nowait(_BlockItem(coil, block, params, controllers))
        except queue.Full:
            with self._lock:
                self.blocks_dropped += 1
                self.samples_dropped += block.k.size * (len(coil.tkeys.loopers) + len(coil.tkeys.stands))

    def offer_event(self, coil: Coil | None, t_s: float, kind: str, detail: str, fields: dict) -> None:
        """Queue one event (``coil`` None: before the first coil, so it goes to the bus only)."""
        try:
            self._queue.put_nowait(_EventItem(coil, t_s, kind, detail, fields))
        except queue.Full:
            with self._lock:
                self.events_dropped += 1

    def drops(self) -> dict[str, int]:
        with self._lock:
            return {
                "blocks_dropped": self.blocks_dropped,
                "samples_dropped": self.samples_dropped,
                "events_dropped": self.events_dropped,
            }

    def _loop(self) -> None:
        while (item := self._queue.get()) is not _STOP:
            self._send(item)
            # let go of the Block before waiting for the next: until then the engine cannot write its records again
            del item

    def _send(self, item: _BlockItem | _EventItem) -> None:
        try:
            if isinstance(item, _BlockItem):
                self._send_block(item)
            else:
                self._send_event(item)
        except Exception:  # noqa: BLE001 - the thread must outlive one bad sample
            _log.exception("live telemetry failed for one item")

    def _send_block(self, item: _BlockItem) -> None:
        coil, config = item.coil, self.config
        archive = self.archives.archive_for(coil, t_s=item.block.k[0] * config.period_s)
        _skip_dropped(coil, item.block.k, config.record_every)
        samples = MillSamples.from_block(item.block, layout_of(item.params), item.params, config.period_s)
        # the archive keeps every archive_every-th telemetry sample (k is a multiple of record_every)
        every_ns = round(config.record_every * config.archive_every * config.period_s * 1e9)
        bus, taps = self.bus, self._taps
        sent: list[Message] = []
        for message in telemetry_messages(samples, item.controllers, coil.tkeys):
            try:
                bus.publish(message.key, message.payload)
                if archive is not None and message.log_time_ns % every_ns == 0:
                    archive.write(message.key, message.kind, message.log_time_ns, message.payload)
            except ValueError as exc:  # a NaN of a diverging plant: this sample cannot be sent as JSON
                with self._lock:
                    self.samples_dropped += 1
                _log.debug("sample on %s not sent: %s", message.key, exc)
                continue
            if taps:
                sent.append(message)
        self._tap(taps, sent)

    def _tap(self, taps: tuple[Tap, ...], messages: list[Message]) -> None:
        for tap in taps:
            try:
                tap(messages)
            except Exception:  # noqa: BLE001 - a failing reader must not cost the bus or the archive a sample
                _log.exception("telemetry tap %r failed", tap)

    def _send_event(self, item: _EventItem) -> None:
        fields = {k: v for k, v in item.fields.items() if k != "summary"}
        self.bus.publish_event(item.t_s, item.kind, item.detail, **fields)
        t_ns = round(item.t_s * 1e9)
        message = Message(
            keys.events(self.config.mill),
            "event",
            t_ns,
            {"t": item.t_s, "kind": item.kind, "detail": item.detail, **fields},
        )
        self._tap(self._taps, [message])
        archive = None if item.coil is None else self.archives.archive_for(item.coil, open_new=False)
        if archive is None:
            return
        archive.write(message.key, message.kind, t_ns, message.payload)
        if item.kind == "controller_switched":
            archive.add_metadata(
                f"millsim.controller_switch.looper{item.fields['looper']}.t{t_ns}",
                {
                    "t_s": repr(item.t_s),
                    "looper": str(item.fields["looper"]),
                    "summary": metadata_text(item.fields.get("summary")),
                },
            )


def _skip_dropped(coil: Coil, k: np.ndarray, record_every: int) -> None:
    """Blocks dropped before the telemetry thread still use up their ``seq`` numbers, so a subscriber
    sees every lost sample as a gap, wherever it was lost."""
    first = int(k[0]) // record_every
    gap = first - coil.next_sample
    if gap > 0:
        seq = coil.tkeys.seq
        for key in coil.tkeys.loopers + coil.tkeys.stands:
            seq[key] = seq.get(key, 0) + gap
    coil.next_sample = int(k[-1]) // record_every + 1
