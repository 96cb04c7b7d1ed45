"""MCAP archives of runs: a writer thread and a reader; the only module that imports mcap.

One file per run. Messages are JSON (message encoding ``json``) described by JSON Schemas
(schema encoding ``jsonschema``), one schema per message kind and one channel per topic, so
Foxglove plots every field. The topic is the Zenoh key the same sample has on the bus, and the
log time is the *simulated* time in ns.

Chunks are small and flushed regularly, so a run killed mid-way leaves a file that
:func:`archive_info` and :func:`iter_messages` still read up to its last complete chunk. For the
same reason the run's metadata (record ``"millsim"``) and attachments are written first, not at
close; close adds a record ``"millsim.archive"`` with the written/dropped counts, then the summary.

Examples
--------
>>> with ArchiveWriter(tmp / "run.mcap", metadata={"schedule": "demo"}) as archive:  # doctest: +SKIP
...     archive.write("millsim/hsm/events", "event", 0, {"t": 0.0, "kind": "fault", "detail": "x"})
"""

from __future__ import annotations

import csv
import json
import logging
import operator
import os
import queue
import struct
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, NamedTuple

import zstandard
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from millsim.errors import MillsimError
from services.bus import codec, keys

_log = logging.getLogger(__name__)

MCAP_MAGIC = b"\x89MCAP0\r\n"
LIBRARY = "millsim"
METADATA_NAME = "millsim"
STATS_METADATA_NAME = "millsim.archive"
DEFAULT_CHUNK_SIZE = 256 * 1024
# What a file cut mid-record raises from inside the mcap reader: short reads surface as
# EndOfFile (McapError) or struct.error, a short chunk as a zstd or CRC (ValueError) error.
_TRUNCATION_ERRORS = (McapError, struct.error, ValueError, zstandard.ZstdError)
_MEDIA_TYPES = {
    ".yaml": "application/yaml",
    ".yml": "application/yaml",
    ".json": "application/json",
    ".txt": "text/plain",
    ".csv": "text/csv",
}


class ArchiveError(MillsimError):
    """An archive that cannot be written (writer thread failed, or already closed)."""


# -- schemas -----------------------------------------------------------------------------------


def _num(description: str) -> dict[str, str]:
    return {"type": "number", "description": description}


def _pair(description: str) -> dict[str, Any]:
    return {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2, "description": description}


def _object_schema(title: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
    }


_SEQ = {"type": "integer", "description": "sample counter of the publisher"}
_T = _num("simulated time, s")

SCHEMAS: dict[str, dict[str, Any]] = {
    "looper_telemetry": _object_schema(
        "millsim.LooperTelemetry",
        {
            "t": _T,
            "theta_deg": _num("looper angle, deg"),
            "omega_deg_s": _num("looper angular speed, deg/s"),
            "sigma_mpa": _num("inter-stand strip tension stress, MPa"),
            "torque_knm": _num("looper motor torque, kN m"),
            "speed_m_s": _num("upstream stand speed, m/s"),
            "theta_ref_deg": _num("angle setpoint, deg"),
            "sigma_ref_mpa": _num("tension setpoint, MPa"),
            "u0": _pair("control input, first part (2 components)"),
            "u1": _pair("control input, second part (2 components)"),
            "s": _pair("sliding variables (2 components)"),
            "controller": {"type": "string", "description": "active controller"},
            "seq": _SEQ,
        },
    ),
    "stand_telemetry": _object_schema(
        "millsim.StandTelemetry",
        {
            "t": _T,
            "speed_m_s": _num("roll peripheral speed, m/s"),
            "speed_ref_m_s": _num("roll speed reference, m/s"),
            "exit_thickness_mm": _num("strip exit thickness, mm"),
            "forward_slip": _num("forward slip, 1"),
            "seq": _SEQ,
        },
    ),
    "event": {
        **_object_schema(
            "millsim.Event",
            {
                "t": _T,
                "kind": {"type": "string", "enum": list(keys.EVENT_KINDS)},
                "detail": {"type": "string"},
            },
        ),
        "additionalProperties": True,
    },
}
KINDS = tuple(SCHEMAS)


# -- writer ------------------------------------------------------------------------------------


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
        if kind not in SCHEMAS:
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
            schema = SCHEMAS[kind]
            self._schema_ids[kind] = self._writer.register_schema(
                name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode()
            )
        return self._schema_ids[kind]


# -- reader ------------------------------------------------------------------------------------


class ArchivedMessage(NamedTuple):
    """One message read back: unpacks as ``(topic, log_time_ns, payload)``."""

    topic: str
    log_time_ns: int
    payload: dict[str, Any]


@dataclass(frozen=True)
class ArchiveInfo:
    """What an archive holds.

    ``complete`` is False for a file whose writer never finished (killed run); its numbers then
    cover the complete chunks only.
    """

    path: Path
    complete: bool
    channels: dict[str, int]  # topic -> message count
    message_count: int
    start_ns: int | None
    end_ns: int | None
    duration_s: float
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)  # record name -> entries
    attachments: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        """The ``millsim archive info`` report."""
        return {
            "path": str(self.path),
            "complete": self.complete,
            "channels": self.channels,
            "message_count": self.message_count,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "duration_s": self.duration_s,
            "metadata": self.metadata,
            "attachments": self.attachments,
        }


def is_complete(path: str | os.PathLike[str]) -> bool:
    """True if the file ends with the MCAP magic, i.e. its writer finished it."""
    with open(path, "rb") as stream:
        stream.seek(0, os.SEEK_END)
        if stream.tell() < 2 * len(MCAP_MAGIC):
            return False
        stream.seek(-len(MCAP_MAGIC), os.SEEK_END)
        return stream.read() == MCAP_MAGIC


def archive_info(path: str | os.PathLike[str]) -> ArchiveInfo:
    """Summarise an archive; a truncated file is scanned up to its first incomplete record."""
    if is_complete(path):
        return _info_from_summary(Path(path))
    return _info_from_scan(Path(path))


def _info_from_summary(path: Path) -> ArchiveInfo:
    with open(path, "rb") as stream:
        reader = SeekingReader(stream)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            return _info_from_scan(path)
        stats = summary.statistics
        channels = {ch.topic: stats.channel_message_counts.get(cid, 0) for cid, ch in summary.channels.items()}
        metadata = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
        attachments = [index.name for index in summary.attachment_indexes]
    has_messages = stats.message_count > 0
    return _make_info(
        path,
        True,
        channels,
        stats.message_start_time if has_messages else None,
        stats.message_end_time if has_messages else None,
        metadata,
        attachments,
    )


def _make_info(
    path: Path,
    complete: bool,
    channels: dict[str, int],
    start_ns: int | None,
    end_ns: int | None,
    metadata: dict[str, dict[str, str]],
    attachments: list[str],
) -> ArchiveInfo:
    duration_s = (end_ns - start_ns) / 1e9 if start_ns is not None and end_ns is not None else 0.0
    return ArchiveInfo(
        path=path,
        complete=complete,
        channels=channels,
        message_count=sum(channels.values()),
        start_ns=start_ns,
        end_ns=end_ns,
        duration_s=duration_s,
        metadata=metadata,
        attachments=attachments,
    )


def _info_from_scan(path: Path) -> ArchiveInfo:
    channels: dict[int, Channel] = {}
    counts: dict[str, int] = {}
    metadata: dict[str, dict[str, str]] = {}
    attachments: list[str] = []
    start_ns = end_ns = None
    for record in _scan_records(path):
        if isinstance(record, Channel):
            channels[record.id] = record
            counts.setdefault(record.topic, 0)
        elif isinstance(record, Message) and record.channel_id in channels:
            counts[channels[record.channel_id].topic] += 1
            start_ns = record.log_time if start_ns is None else min(start_ns, record.log_time)
            end_ns = record.log_time if end_ns is None else max(end_ns, record.log_time)
        elif isinstance(record, Metadata):
            metadata[record.name] = dict(record.metadata)
        elif isinstance(record, Attachment):
            attachments.append(record.name)
    return _make_info(path, False, counts, start_ns, end_ns, metadata, attachments)


def _scan_records(path: Path) -> Iterator[Any]:
    """Yield records in file order, stopping quietly at the first one that is cut or corrupt."""
    with open(path, "rb") as stream:
        records = StreamReader(stream, validate_crcs=True, record_size_limit=2**31).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except _TRUNCATION_ERRORS as exc:
                _log.info(
                    "archive %s ends in an incomplete record at byte %d: %s", path, stream.tell(), type(exc).__name__
                )
                return
            yield record


def iter_messages(path: str | os.PathLike[str], topics: Iterable[str] | None = None) -> Iterator[ArchivedMessage]:
    """Yield the messages of an archive in file order (log-time order for one producer).

    Parameters
    ----------
    topics : iterable of str, optional
        Only these topics; all when None.
    """
    wanted = None if topics is None else ({topics} if isinstance(topics, str) else set(topics))
    if is_complete(path):
        with open(path, "rb") as stream:
            for _schema, channel, message in SeekingReader(stream).iter_messages(
                topics=None if wanted is None else sorted(wanted), log_time_order=False
            ):
                yield ArchivedMessage(channel.topic, message.log_time, codec.decode(message.data))
        return
    yield from _iter_scanned_messages(Path(path), wanted)


def _iter_scanned_messages(path: Path, wanted: set[str] | None) -> Iterator[ArchivedMessage]:
    channels: dict[int, str] = {}
    for record in _scan_records(path):
        if isinstance(record, Channel):
            channels[record.id] = record.topic
        elif isinstance(record, Message):
            topic = channels.get(record.channel_id)
            if topic is not None and (wanted is None or topic in wanted):
                yield ArchivedMessage(topic, record.log_time, codec.decode(record.data))


# -- CSV export --------------------------------------------------------------------------------


def flatten(payload: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested JSON into columns: lists as ``u0_0, u0_1``, objects as ``a_b``.

    >>> flatten({"t": 1.0, "u0": [0.5, 0.25], "x": {"y": 2}})
    {'t': 1.0, 'u0_0': 0.5, 'u0_1': 0.25, 'x_y': 2}
    """
    columns: dict[str, Any] = {}
    for name, value in payload.items():
        _flatten_value(f"{prefix}{name}", value, columns)
    return columns


def _flatten_value(name: str, value: Any, columns: dict[str, Any]) -> None:
    if isinstance(value, dict):
        columns.update(flatten(value, prefix=f"{name}_"))
    elif isinstance(value, list):
        for i, element in enumerate(value):
            _flatten_value(f"{name}_{i}", element, columns)
    else:
        columns[name] = value


def csv_name(topic: str) -> str:
    """File name of a topic's CSV: ``millsim/hsm/looper/4/telemetry`` -> ``millsim_hsm_looper_4_telemetry.csv``."""
    return topic.strip("/").replace("/", "_") + ".csv"


def export_csv(path: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write one CSV per channel into `out_dir`; columns ``log_time_s`` then the flattened fields.

    Two passes over the archive: the first collects each topic's columns (events may differ
    from one to the next), the second streams the rows, so memory stays flat for long runs.
    """
    columns: dict[str, dict[str, None]] = {}  # ordered set of columns per topic
    for message in iter_messages(path):
        columns.setdefault(message.topic, {}).update(dict.fromkeys(flatten(message.payload)))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {topic: out / csv_name(topic) for topic in columns}
    files = {topic: open(p, "w", newline="", encoding="utf-8") for topic, p in paths.items()}  # noqa: SIM115 - closed below
    try:
        writers = {
            topic: csv.DictWriter(files[topic], fieldnames=["log_time_s", *cols], restval="")
            for topic, cols in columns.items()
        }
        for writer in writers.values():
            writer.writeheader()
        for message in iter_messages(path):
            row = flatten(message.payload)
            row["log_time_s"] = message.log_time_ns / 1e9
            writers[message.topic].writerow(row)
    finally:
        for handle in files.values():
            handle.close()
    return list(paths.values())
