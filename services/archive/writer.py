"""Write one MCAP archive from a dedicated thread, so neither the real-time loop nor a batch worker waits
on the disk for each message.

Examples
--------
>>> with ArchiveWriter(tmp / "run.mcap", metadata={"schedule": "demo"}) as archive:  # doctest: +SKIP
...     archive.write("millsim/hsm/events", "event", 0, {"t": 0.0, "kind": "fault", "detail": "x"})
"""

from __future__ import annotations

import logging
import operator
import os
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from millsim.errors import MillsimError
from services.archive.schemas import KINDS, LIBRARY, METADATA_NAME, STATS_METADATA_NAME, schema_record
from services.bus import codec

_log = logging.getLogger(__name__)

DEFAULT_CHUNK_SIZE = 256 * 1024
_MEDIA_TYPES = {
    ".yaml": "application/yaml",
    ".yml": "application/yaml",
    ".json": "application/json",
    ".txt": "text/plain",
    ".csv": "text/csv",
}


class ArchiveError(MillsimError):
    """An archive that cannot be written (writer thread failed, or already closed)."""


@dataclass(frozen=True)
class _MessageItem:
    topic: str
    kind: str
    log_time_ns: int
    data: bytes


@dataclass(frozen=True)
class _MetadataItem:
    name: str
    data: dict[str, str]


_STOP = object()


def _check_metadata(name: str, data: dict[str, str]) -> dict[str, str]:
    bad = [k for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)]
    if bad:
        raise ValueError(f"metadata {name!r} entry {bad[0]!r} is not str -> str (MCAP metadata is text)")
    return dict(data)


def _check_log_time(log_time_ns: int) -> int:
    try:
        value = operator.index(log_time_ns)
    except TypeError:
        raise ValueError(f"log_time_ns {log_time_ns!r} must be an int (ns of simulated time)") from None
    if not 0 <= value < 2**64:
        raise ValueError(f"log_time_ns {value} is outside 0 .. 2**64-1")
    return value


class ArchiveWriter:
    """Write one MCAP file from a dedicated thread.

    Parameters
    ----------
    path : path
        The file to create (overwritten).
    metadata : dict of str to str
        Written at once as the metadata record ``"millsim"``, so even a truncated file has it.
    attachments : dict of str to bytes
        Files stored verbatim, e.g. ``{"schedule.yaml": ...}``; also written at once.
    queue_size : int
        Messages waiting for the writer thread.
    block_when_full : bool
        True (batch runs): :meth:`write` waits for room, nothing is lost. False (the live mill):
        :meth:`write` drops and counts, so the real-time loop never waits on the disk.
    chunk_size : int
        Uncompressed bytes per chunk; also the most a killed run can lose beyond the last flush.
    flush_interval_s : float
        Wall time after which a partial chunk is finished and flushed to the OS.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        metadata: dict[str, str] | None = None,
        attachments: dict[str, bytes] | None = None,
        queue_size: int = 100_000,
        block_when_full: bool = True,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_interval_s: float = 1.0,
    ) -> None:
        self.path = Path(path)
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_size)
        self._block_when_full = block_when_full
        self._flush_interval_s = flush_interval_s
        self._topic_kinds: dict[str, str] = {}
        self._lock = threading.Lock()
        self._written = self._dropped = 0
        self._error: BaseException | None = None
        self._closed = False
        meta = _check_metadata(METADATA_NAME, metadata or {})
        # Opened here so a bad path fails in the caller, not later in the thread.
        self._stream: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - the writer thread owns and closes it
        try:
            self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            self._writer.start(profile="", library=LIBRARY)
            self._write_preamble(meta, attachments or {})
        except BaseException:
            self._stream.close()
            raise
        self._thread = threading.Thread(target=self._run, name=f"archive-{self.path.name}", daemon=True)
        self._thread.start()

    def _write_preamble(self, metadata: dict[str, str], attachments: dict[str, bytes]) -> None:
        self._writer.add_metadata(METADATA_NAME, metadata)
        now_ns = time.time_ns()
        for name, data in attachments.items():
            media_type = _MEDIA_TYPES.get(Path(name).suffix.lower(), "application/octet-stream")
            self._writer.add_attachment(
                create_time=now_ns, log_time=0, name=name, media_type=media_type, data=bytes(data)
            )
        self._stream.flush()

    # -- caller side ---------------------------------------------------------------------------

    def write(self, topic: str, kind: str, log_time_ns: int, payload: dict[str, Any]) -> bool:
        """Queue one message; returns False if it was dropped (only with ``block_when_full=False``).

        The payload is encoded here (a snapshot; NaN raises ``ValueError`` naming the field).
        """
        if kind not in KINDS:
            raise ValueError(f"message kind {kind!r} is not one of {KINDS}")
        known = self._topic_kinds.setdefault(topic, kind)
        if known != kind:
            raise ValueError(f"topic {topic!r} already carries {known!r}, not {kind!r}")
        item = _MessageItem(topic, kind, _check_log_time(log_time_ns), codec.encode(payload))
        return self._enqueue(item)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Queue a metadata record (str -> str), written in order with the messages."""
        self._enqueue(_MetadataItem(name, _check_metadata(name, data)), always_block=True)

    def stats(self) -> dict[str, int]:
        """Counters: messages written to the file, dropped, and waiting in the queue."""
        with self._lock:
            return {"written": self._written, "dropped": self._dropped, "queue_depth": self._queue.qsize()}

    def _enqueue(self, item: Any, always_block: bool = False) -> bool:
        self._raise_if_unusable()
        if not (self._block_when_full or always_block):
            try:
                self._queue.put_nowait(item)
                return True
            except queue.Full:
                with self._lock:
                    self._dropped += 1
                return False
        # Wait in slices so a writer thread that died cannot hang the caller.
        while True:
            try:
                self._queue.put(item, timeout=0.2)
                return True
            except queue.Full:
                self._raise_if_unusable()

    def _raise_if_unusable(self) -> None:
        if self._error is not None:
            raise ArchiveError(f"archive {self.path} failed: {self._error}") from self._error
        if self._closed or not self._thread.is_alive():
            raise ArchiveError(f"archive {self.path} is closed")

    # -- writer thread -------------------------------------------------------------------------

    def _run(self) -> None:
        registry = _ChannelRegistry(self._writer)
        last_flush = time.monotonic()
        try:
            while True:
                try:
                    item = self._queue.get(timeout=self._flush_interval_s)
                except queue.Empty:
                    item = None
                if item is _STOP:
                    break
                if item is not None:
                    self._write_item(registry, item)
                if time.monotonic() - last_flush >= self._flush_interval_s:
                    self._writer.flush()  # finishes the chunk in progress and flushes the file
                    last_flush = time.monotonic()
            self._finish()
        except Exception as exc:  # noqa: BLE001 - thread boundary: keep the error for the caller
            _log.exception("archive writer for %s failed", self.path)
            self._error = exc
        finally:
            self._stream.close()

    def _write_item(self, registry: _ChannelRegistry, item: Any) -> None:
        if isinstance(item, _MetadataItem):
            self._writer.add_metadata(item.name, item.data)
            return
        channel_id, sequence = registry.next(item.topic, item.kind)
        self._writer.add_message(
            channel_id=channel_id,
            log_time=item.log_time_ns,
            data=item.data,
            publish_time=item.log_time_ns,
            sequence=sequence,
        )
        with self._lock:
            self._written += 1

    def _finish(self) -> None:
        stats = self.stats()
        self._writer.add_metadata(STATS_METADATA_NAME, {k: str(stats[k]) for k in ("written", "dropped")})
        self._writer.finish()

    def close(self) -> None:
        """Write what is queued, the summary and the footer; idempotent.

        Raises
        ------
        ArchiveError
            If the writer thread failed (the file is then readable as a truncated archive).
        """
        if self._closed:
            return
        self._closed = True
        self._put_stop()
        self._thread.join()
        if self._error is not None:
            raise ArchiveError(f"archive {self.path} failed: {self._error}") from self._error

    def _put_stop(self) -> None:
        # Wait for room in slices: a thread that died will never make room.
        while self._thread.is_alive():
            try:
                self._queue.put(_STOP, timeout=0.2)
                return
            except queue.Full:
                continue

    def __enter__(self) -> ArchiveWriter:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


class _ChannelRegistry:
    """Lazily registers one schema per kind and one channel per topic; counts per channel."""

    def __init__(self, writer: Writer) -> None:
        self._writer = writer
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._sequences: dict[int, int] = {}

    def next(self, topic: str, kind: str) -> tuple[int, int]:
        """Return (channel id, sequence number) for the next message on `topic`."""
        channel_id = self._channel_ids.get(topic)
        if channel_id is None:
            channel_id = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=self._schema_id(kind), metadata={"kind": kind}
            )
            self._channel_ids[topic] = channel_id
        sequence = self._sequences.get(channel_id, 0)
        self._sequences[channel_id] = sequence + 1
        return channel_id, sequence % 2**32

    def _schema_id(self, kind: str) -> int:
        if kind not in self._schema_ids:
            name, encoding, data = schema_record(kind)
            self._schema_ids[kind] = self._writer.register_schema(name=name, encoding=encoding, data=data)
        return self._schema_ids[kind]
