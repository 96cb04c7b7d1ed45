"""Repair archives whose writer was killed: a file the standard reader cannot open (no footer, a record cut
short) is rewritten from its readable prefix into a fresh, finished MCAP file, atomically.

What a kill can lose: the writer finishes its chunk and flushes the file every ``flush_interval_s`` (1 s)
or every ``chunk_size`` (256 KiB uncompressed), whichever comes first, so a ``kill -9`` loses at most the
chunk in progress, plus the messages still queued for the writer thread. The rest is kept: schemas,
channels, messages, metadata and attachments, in their order. The repaired file records the repair as the
metadata record ``millsim.repair`` (when, bytes before and after, messages kept).

``millsim serve`` repairs every ``*.mcap`` under its archive folder before it starts, and ``millsim archive
repair FILE`` repairs one file.
"""

from __future__ import annotations

import logging
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from services.archive.reader import is_complete, scan_records
from services.archive.writer import DEFAULT_CHUNK_SIZE
from services.timestamps import utc_now

_log = logging.getLogger(__name__)

REPAIR_METADATA_NAME = "millsim.repair"
REPAIR_SUFFIX = ".repair"  # the file being written; a stale one (killed during a repair) is deleted


@dataclass(frozen=True)
class RepairOutcome:
    """What a repair did to one file (``repaired`` False: the file was finished, and is left as it was)."""

    path: str
    repaired: bool
    messages: int = 0
    bytes_before: int = 0
    bytes_after: int = 0

    def to_json(self) -> dict:
        return asdict(self)


def repair_archive(path: str | os.PathLike[str]) -> RepairOutcome:
    """Rewrite ``path`` from its readable prefix if its writer never finished it; a finished file is left alone."""
    path = Path(path)
    if is_complete(path):
        return RepairOutcome(str(path), False)
    stat = path.stat()
    size = stat.st_size
    tmp = path.with_name(path.name + REPAIR_SUFFIX)
    with open(tmp, "wb") as stream:
        messages = _rewrite(path, stream, size)
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(tmp, path)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # the pruning of live archives goes by age
    outcome = RepairOutcome(str(path), True, messages, size, path.stat().st_size)
    _log.warning("archive %s was not finished (a killed writer): repaired, %d messages kept", path, messages)
    return outcome


def _rewrite(source: Path, stream, size: int) -> int:
    writer: Writer | None = None
    schemas: dict[int, int] = {0: 0}
    channels: dict[int, int] = {}
    messages = 0
    for record in scan_records(source):
        if isinstance(record, Header):
            writer = _start(stream, record.profile, record.library)
            continue
        writer = writer or _start(stream, "", "millsim repair")
        if isinstance(record, Schema):
            schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
        elif isinstance(record, Channel) and record.schema_id in schemas:
            channels[record.id] = writer.register_channel(
                record.topic, record.message_encoding, schemas[record.schema_id], dict(record.metadata)
            )
        elif isinstance(record, Message) and record.channel_id in channels:
            writer.add_message(
                channels[record.channel_id], record.log_time, record.data, record.publish_time, record.sequence
            )
            messages += 1
        elif isinstance(record, Metadata):
            writer.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Attachment):
            writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
    writer = writer or _start(stream, "", "millsim repair")
    writer.add_metadata(
        REPAIR_METADATA_NAME, {"repaired_utc": utc_now(), "bytes_before": str(size), "messages_kept": str(messages)}
    )
    writer.finish()
    return messages


def _start(stream, profile: str, library: str) -> Writer:
    writer = Writer(stream, chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.ZSTD)
    writer.start(profile=profile, library=library)
    return writer


def repair_archives(directory: str | os.PathLike[str]) -> list[RepairOutcome]:
    """Repair every unfinished ``*.mcap`` under ``directory`` (at start, before anything writes there), and
    delete what a killed writer leaves besides: a run's ``*.mcap.part`` (the run is queued again and
    rewrites it) and a repair's own ``*.mcap.repair``."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    for leftover in [*directory.rglob("*.mcap.part"), *directory.rglob(f"*.mcap{REPAIR_SUFFIX}")]:
        leftover.unlink(missing_ok=True)
    return [outcome for p in sorted(directory.rglob("*.mcap")) if (outcome := repair_archive(p)).repaired]
