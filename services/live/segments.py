"""The live archives: one MCAP file per coil, cut into segments of ``archive_segment_s`` of rolling, the
oldest files deleted beyond ``archive_keep_bytes``, so a service that runs for weeks does not fill its disk."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from pathlib import Path

from millsim.errors import MillsimError
from millsim.schedule import schedule_hash
from services.archive.metadata import metadata_text, package_versions, schedule_yaml
from services.archive.writer import ArchiveWriter
from services.live.coils import Coil
from services.live.config import LiveConfig

_log = logging.getLogger(__name__)


class CoilArchives:
    """The archive of the coil rolling now, for the telemetry thread alone; opening the next one (a new
    coil, or the next segment of this one) closes the previous file in a closer thread."""

    def __init__(self, config: LiveConfig, on_error: Callable[[str], None]):
        self.config = config
        self._on_error = on_error
        self._archive: ArchiveWriter | None = None
        self._coil: Coil | None = None
        self._info: dict = {}
        self._closers: list[threading.Thread] = []

    def archive_for(self, coil: Coil, open_new: bool = True, t_s: float | None = None) -> ArchiveWriter | None:
        """The archive of ``coil`` for samples from simulated time ``t_s`` on (None: no live archive, or
        ``coil`` has none and ``open_new`` is False)."""
        if self.config.archive_dir is None:
            return None
        if coil is self._coil:
            if t_s is None or t_s - self._info["segment_start_s"] < self.config.archive_segment_s:
                return self._archive
            part = self._info["part"] + 1
        elif not open_new:
            return None
        else:
            part = 1
        previous = self._archive
        archive = self._open(coil, part)
        info = {
            "path": str(archive.path) if archive else None,
            "coil": coil.number,
            "part": part,
            "segment_start_s": 0.0 if t_s is None else t_s,
        }
        # the next file is open before the previous one goes: state() never sees no archive between two
        self._coil, self._archive, self._info = coil, archive, info
        self._close_in_thread(previous, wait=False)
        return archive

    def _open(self, coil: Coil, part: int) -> ArchiveWriter | None:
        try:
            archive = open_coil_archive(self.config, coil, part)
        except (OSError, MillsimError) as exc:
            self._on_error(f"live archive: {exc}")
            _log.error("cannot open the live archive of coil %d: %s", coil.number, exc)
            return None
        try:
            prune_archives(archive.path.parent, self.config.archive_keep_bytes, keep=archive.path)
        except OSError as exc:  # a file removed by hand meanwhile: try again at the next segment
            _log.warning("pruning the live archives failed: %s", exc)
        return archive

    def close(self) -> None:
        """Close the open archive and wait for every closer thread."""
        self._close_current(wait=True)
        for closer in self._closers:
            closer.join()

    def _close_current(self, wait: bool) -> None:
        archive, self._archive, self._coil = self._archive, None, None
        self._close_in_thread(archive, wait)

    def _close_in_thread(self, archive: ArchiveWriter | None, wait: bool) -> None:
        if archive is None:
            return
        closer = threading.Thread(
            target=_close_quietly, args=(archive,), name=f"archive-close-{archive.path.name}", daemon=True
        )
        closer.start()
        self._closers = [c for c in self._closers if c.is_alive()] + [closer]
        if wait:
            closer.join()

    def state(self) -> dict | None:
        """The open archive's path, coil, part and counters, for ``GET /mill/state``."""
        archive = self._archive
        if archive is None:
            return None
        try:
            return {**self._info, **archive.stats()}
        except MillsimError:
            return dict(self._info)


def open_coil_archive(config: LiveConfig, coil: Coil, part: int = 1) -> ArchiveWriter:
    """The MCAP file of one live coil (``part`` > 1: its next segment), its metadata and the schedule
    attached."""
    design = coil.design
    plan = design.plan
    directory = config.archive_dir / "live"
    directory.mkdir(parents=True, exist_ok=True)
    stamp = coil.started_utc.replace(":", "").replace("-", "")
    suffix = f"-part{part:03d}" if part > 1 else ""
    path = directory / f"{config.mill}-{stamp}-coil{coil.number:04d}{suffix}.mcap"
    controllers = {str(n): c.summary() for n, c in zip(design.params.looper_numbers, design.controllers)}
    metadata = {
        "kind": "live-coil",
        "mill": config.mill,
        "coil": str(coil.number),
        "part": str(part),
        "started_utc": coil.started_utc,
        "schedule": plan.schedule.name,
        "schedule_id": plan.schedule_id,
        "schedule_hash": schedule_hash(plan.schedule),
        "scenario": "live",
        "seed": "none",
        "telemetry_rate_hz": repr(config.telemetry_rate_hz),
        "archive_rate_hz": repr(config.telemetry_rate_hz / config.archive_every),
        "control_delay_periods": str(config.control_delay_periods),
        "controllers": metadata_text(controllers),
        "versions": metadata_text(package_versions()),
    }
    return ArchiveWriter(
        path, metadata=metadata, attachments={"schedule.yaml": schedule_yaml(plan.document)}, block_when_full=False
    )


def prune_archives(directory: Path, keep_bytes: int, keep: Path) -> list[Path]:
    """Delete the oldest ``*.mcap`` of ``directory`` until the rest fit in ``keep_bytes``; ``keep`` (the file
    being written) always stays. Returns what was deleted."""
    files = sorted((p for p in directory.glob("*.mcap") if p != keep), key=lambda p: p.stat().st_mtime)
    total = sum(p.stat().st_size for p in files) + (keep.stat().st_size if keep.exists() else 0)
    deleted = []
    for path in files:
        if total <= keep_bytes:
            break
        size = path.stat().st_size
        path.unlink(missing_ok=True)
        total -= size
        deleted.append(path)
    if deleted:
        _log.info(
            "live archives over %d bytes: deleted the oldest %d (%s ...)", keep_bytes, len(deleted), deleted[0].name
        )
    return deleted


def _close_quietly(archive: ArchiveWriter) -> None:
    try:
        archive.close()
    except MillsimError as exc:
        _log.error("%s", exc)
