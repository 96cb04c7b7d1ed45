"""The schedules a server knows: posted ones by content id (kept as JSON), and the shipped files by name.

A schedule is named by its id (the first 16 hex digits of its content hash) or by its name, and the two are
never confused: an id looks like one and a name may not. Names are unique: a different schedule under a name
already stored, or under the name of a shipped file, is refused (409), so a name always means one schedule.
"""

from __future__ import annotations

import json
import logging
import os
import re
import threading
from dataclasses import dataclass
from pathlib import Path

from millsim.documents import read_yaml
from millsim.errors import MillsimError, ScenarioError, ScheduleError, shown
from millsim.schedule import Schedule, parse_schedule, schedule_hash
from services.shipped import SCHEDULES_DIR, find_schedule, schedule_names
from services.timestamps import utc_now

_log = logging.getLogger(__name__)


SCHEDULE_ID = re.compile(r"^[0-9a-f]{16}$")


class UnknownSchedule(MillsimError):
    """No stored schedule has this id, and no schedule file has this name."""


class ScheduleNameTaken(MillsimError):
    """Another schedule already has this name (stored, or shipped)."""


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
        self._by_name: dict[str, str] = {}  # name -> id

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
        """Validate (``millsim.schedule.parse_schedule``) and store; the same schedule keeps its id. A name
        that looks like an id, or that another schedule has (stored or shipped), is refused."""
        return self._insert(document, None)

    def _insert(self, document: dict, created_utc: str | None, shipped: bool = False) -> StoredSchedule:
        schedule = parse_schedule(document)
        schedule_id = schedule_hash(schedule)[:16]
        if SCHEDULE_ID.fullmatch(schedule.name):
            raise ScheduleError(f"name: {shown(schedule.name)} looks like a schedule id; give it a name")
        if not shipped:
            self._check_not_shipped_name(schedule.name, schedule_id)
        with self._lock:
            existing = self._items.get(schedule_id)
            if existing is not None:
                return existing
            taken = self._by_name.get(schedule.name)
            if taken is not None:
                raise ScheduleNameTaken(
                    f"name: a different schedule named {shown(schedule.name)} is stored already (id {taken}); "
                    "give this one a name of its own"
                )
            item = StoredSchedule(
                schedule_id, schedule.name, schedule.description, created_utc or utc_now(), document, schedule
            )
            self._items[schedule_id] = item
            self._by_name[schedule.name] = schedule_id
        self._persist(item)
        return item

    def _check_not_shipped_name(self, name: str, schedule_id: str) -> None:
        path = find_schedule(name)
        if path is None:
            return
        shipped = self.add_file(path)
        if shipped.id != schedule_id:
            raise ScheduleNameTaken(
                f"name: {shown(name)} is the name of a shipped schedule (schedules/{path.name}); "
                "give this one a name of its own"
            )

    def _persist(self, item: StoredSchedule) -> None:
        if self.directory is None:
            return
        path = self.directory / f"{item.id}.json"
        if not path.exists():
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps({"id": item.id, "created_utc": item.created_utc, "document": item.document}))
            os.replace(tmp, path)

    def add_file(self, path: Path) -> StoredSchedule:
        """Validate and store a schedule file (a shipped one, or the one ``millsim serve --schedule`` names)."""
        document = read_yaml(path, "schedule", ScheduleError)
        try:
            return self._insert(document, None, shipped=True)
        except MillsimError as exc:
            raise type(exc)(f"schedule {path}: {exc}") from None

    def get(self, schedule_id: str) -> StoredSchedule:
        with self._lock:
            item = self._items.get(schedule_id)
        if item is None:
            raise UnknownSchedule(f"schedule: no stored schedule has id {shown(schedule_id)}")
        return item

    def list(self) -> list[StoredSchedule]:
        with self._lock:
            return sorted(self._items.values(), key=lambda s: (s.created_utc, s.id))

    def resolve(self, ref: str) -> StoredSchedule:
        """A stored id (16 hex digits), else a name: of a stored schedule, or of a file in ``schedules/`` (only
        there: a request names no paths)."""
        if SCHEDULE_ID.fullmatch(ref):
            return self.get(ref)
        return self.by_name(ref)

    def by_name(self, name: str) -> StoredSchedule:
        """The schedule called ``name``: a stored one, or the shipped file ``name`` (``medium``, ``medium.yaml``)."""
        with self._lock:
            schedule_id = self._by_name.get(name)
        if schedule_id is not None:
            return self.get(schedule_id)
        path = find_schedule(name)
        if path is None:
            raise UnknownSchedule(
                f"schedule: no schedule is named {shown(name)}, stored or in {SCHEDULES_DIR.name}/ "
                f"({', '.join(schedule_names())})"
            )
        return self.add_file(path)

    def resolve_for_run(self, ref: str):
        """``(schedule, document, id)`` of ``ref``, for ``services.runs.requests.prepare_run``; an unknown one is
        a field of the request (a ScenarioError), not a missing resource."""
        try:
            item = self.resolve(ref)
        except UnknownSchedule as exc:
            raise ScenarioError(str(exc)) from None
        return item.schedule, item.document, item.id
