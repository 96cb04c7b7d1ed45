"""Read an MCAP archive back: its summary (channels, counts, metadata) and its messages, also of a file whose
writer was killed, up to its last complete chunk."""

from __future__ import annotations

import logging
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import zstandard
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Message, Metadata
from mcap.stream_reader import StreamReader

from services.bus import codec

_log = logging.getLogger(__name__)

MCAP_MAGIC = b"\x89MCAP0\r\n"
# What a file cut mid-record raises from inside the mcap reader: short reads surface as
# EndOfFile (McapError) or struct.error, a short chunk as a zstd or CRC (ValueError) error.
_TRUNCATION_ERRORS = (McapError, struct.error, ValueError, zstandard.ZstdError)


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
    for record in scan_records(path):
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


def scan_records(path: Path) -> Iterator[Any]:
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
    for record in scan_records(path):
        if isinstance(record, Channel):
            channels[record.id] = record.topic
        elif isinstance(record, Message):
            topic = channels.get(record.channel_id)
            if topic is not None and (wanted is None or topic in wanted):
                yield ArchivedMessage(topic, record.log_time, codec.decode(record.data))
