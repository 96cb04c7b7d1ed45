"""The schedules a server knows: posted ones by content id (kept as JSON), and the shipped files by name."""

from __future__ import annotations

import json
import logging
import os
import threading
from dataclasses import dataclass
from pathlib import Path

from millsim.documents import read_yaml
from millsim.errors import MillsimError, ScheduleError
from millsim.schedule import Schedule, parse_schedule, schedule_hash
from services.shipped import SCHEDULES_DIR, find_schedule, schedule_names
from services.timestamps import utc_now

_log = logging.getLogger(__name__)


class UnknownSchedule(MillsimError):
    """No stored schedule has this id, and no schedule file has this name."""


@dataclass(frozen=True)
class StoredSchedule:
    id: str  # the first 16 hex digits of the schedule's content hash
    name: str
    description: str
    created_utc: str
    document: dict
    schedule: Schedule

    def public(self) -> dict:
        return {
            "id": self.id,
            "name": self.name,
            "description": self.description,
            "created_utc": self.created_utc,
            "stands": len(self.schedule.stands),
            "loopers": len(self.schedule.loopers),
        }


class ScheduleStore:
    """Validated schedules by content id; kept as JSON under ``directory`` when given."""

    def __init__(self, directory: Path | None):
        self.directory = directory
        self._lock = threading.Lock()
        self._items: dict[str, StoredSchedule] = {}

    def load(self) -> None:
        if self.directory is None:
            return
        self.directory.mkdir(parents=True, exist_ok=True)
        for path in sorted(self.directory.glob("*.json")):
            try:
                doc = json.loads(path.read_text())
                self._insert(doc["document"], doc.get("created_utc"))
            except (OSError, ValueError, KeyError, MillsimError) as exc:
                _log.error("stored schedule %s ignored: %s", path, exc)

    def add(self, document: dict) -> StoredSchedule:
        """Validate (``millsim.schedule.parse_schedule``) and store; the same schedule keeps its id."""
        return self._insert(document, None)

    def _insert(self, document: dict, created_utc: str | None) -> StoredSchedule:
        schedule = parse_schedule(document)
        schedule_id = schedule_hash(schedule)[:16]
        with self._lock:
            existing = self._items.get(schedule_id)
            if existing is not None:
                return existing
            item = StoredSchedule(
                schedule_id, schedule.name, schedule.description, created_utc or utc_now(), document, schedule
            )
            self._items[schedule_id] = item
        self._persist(item)
        return item

    def _persist(self, item: StoredSchedule) -> None:
        if self.directory is None:
            return
        path = self.directory / f"{item.id}.json"
        if not path.exists():
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps({"id": item.id, "created_utc": item.created_utc, "document": item.document}))
            os.replace(tmp, path)

    def add_file(self, path: Path) -> StoredSchedule:
        document = read_yaml(path, "schedule", ScheduleError)
        try:
            return self.add(document)
        except MillsimError as exc:
            raise ScheduleError(f"schedule {path}: {exc}") from None

    def get(self, schedule_id: str) -> StoredSchedule:
        with self._lock:
            item = self._items.get(schedule_id)
        if item is None:
            raise UnknownSchedule(f"schedule: no stored schedule has id '{schedule_id}'")
        return item

    def list(self) -> list[StoredSchedule]:
        with self._lock:
            return sorted(self._items.values(), key=lambda s: (s.created_utc, s.id))

    def resolve(self, ref: str) -> StoredSchedule:
        """A stored id, or the name of a file in ``schedules/`` (only there: a request names no paths)."""
        with self._lock:
            item = self._items.get(ref)
        if item is not None:
            return item
        path = find_schedule(ref)
        if path is None:
            raise ScheduleError(
                f"schedule: '{ref}' is neither a stored schedule id nor a file in "
                f"{SCHEDULES_DIR.name}/ ({', '.join(schedule_names())})"
            )
        return self.add_file(path)

    def resolve_for_run(self, ref: str):
        item = self.resolve(ref)
        return item.schedule, item.document, item.id
