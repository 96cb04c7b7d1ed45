"""``millsim serve``: the runtime (bus, live mill, run queue, schedule store) and the HTTP server around it.

``Runtime.start`` opens everything in dependency order and refuses a bad setting, schedule or taken port
with one line before uvicorn starts; ``Runtime.close`` stops in reverse order. Tests and benchmarks start
a ``Runtime`` the same way on ephemeral ports.
"""

from __future__ import annotations

import json
import logging
import os
import re
import socket
import threading
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import yaml

from millsim.errors import MillsimError, ScheduleError
from millsim.schedule import Schedule, parse_schedule, schedule_hash
from services.settings import SCHEDULES_DIR, Settings, SettingsError, settings_from_args

_log = logging.getLogger(__name__)

SCHEDULE_FILE = re.compile(r"^[A-Za-z0-9_.\-]+$")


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

    def __init__(self, directory: Path | None, files_dir: Path = SCHEDULES_DIR):
        self.directory = directory
        self.files_dir = files_dir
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
                schedule_id, schedule.name, schedule.description, created_utc or _utc_now(), document, schedule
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
        try:
            document = yaml.safe_load(Path(path).read_text())
        except OSError as exc:
            raise ScheduleError(f"schedule {path}: cannot read: {exc.strerror}") from None
        except yaml.YAMLError as exc:
            raise ScheduleError(f"schedule {path}: not valid YAML: {str(exc).splitlines()[0]}") from None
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
        names = sorted(p.name for p in self.files_dir.glob("*.yaml"))
        name = ref if ref.endswith((".yaml", ".yml")) else f"{ref}.yaml"
        if not SCHEDULE_FILE.fullmatch(ref or "") or name not in names:
            raise ScheduleError(
                f"schedule: '{ref}' is neither a stored schedule id nor a file in "
                f"{self.files_dir.name}/ ({', '.join(names)})"
            )
        return self.add_file(self.files_dir / name)

    def resolve_for_run(self, ref: str):
        item = self.resolve(ref)
        return item.schedule, item.document, item.id


class Runtime:
    """Everything ``millsim serve`` owns besides the HTTP server."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self.store = ScheduleStore(settings.archive_dir / "schedules")
        self.bus = None
        self.mill = None
        self.designer = None
        self.jobs = None
        self.default_schedule: StoredSchedule | None = None

    def start(self) -> None:
        """Open in dependency order; a refusal (schedule, port, config) is one MillsimError line."""
        from services.bus.zenoh_bus import ZenohBus
        from services.jobs import RunQueue
        from services.live import CoilPlan, DesignPool, LiveMill, design_coil, tune_for_real_time

        s = self.settings
        try:
            s.archive_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SettingsError(f"setting archive_dir={str(s.archive_dir)!r}: cannot create: {exc.strerror}") from None
        self.store.load()
        self.default_schedule = self.store.add_file(s.schedule)
        plan = CoilPlan(
            self.default_schedule.schedule, self.default_schedule.id, self.default_schedule.document, s.controller
        )
        try:
            self.bus = ZenohBus.open(
                s.mill,
                listen=s.zenoh_resolved_listen,
                connect=s.zenoh_connect or (),
                mode=s.zenoh_resolved_mode,
                config_file=s.zenoh_config,
                queue_size=s.telemetry_queue_size,
            )
        except ValueError as exc:
            raise SettingsError(f"zenoh: {exc}") from None
        self.designer = DesignPool()
        self.mill = LiveMill(live_config(s), self.bus, self.designer)
        design = design_coil(plan)  # imports the synthesis stack: the heap is complete before it is frozen
        tune_for_real_time()  # before the mill rolls: the collection walks a million objects
        self.mill.start()
        # on a fresh checkout the first coil compiles the kernel into numba's cache, so the run workers
        # started after it load the kernel instead of compiling it once more each
        self.mill.install_coil(design)
        self.bus.on_setpoint(self.mill.on_bus_setpoint)
        self.bus.serve_state(self.mill.state)
        self.jobs = RunQueue(s.archive_dir, s.mill, s.workers, s.max_queued_runs)
        self.jobs.start()

    def wait_ready(self, timeout_s: float = 120.0) -> None:
        """Wait until the design and run worker processes have started (their imports take seconds)."""
        import concurrent.futures as cf

        cf.wait([self.designer.warm], timeout=timeout_s)
        self.jobs.wait_ready(timeout_s)

    def close(self) -> None:
        for part, stop in (
            (self.mill, "close"),
            (self.bus, "close"),
            (self.designer, "shutdown"),
            (self.jobs, "close"),
        ):
            if part is not None:
                try:
                    getattr(part, stop)()
                except Exception:  # noqa: BLE001 - stop the rest whatever one part does
                    _log.exception("stopping %s failed", type(part).__name__)


def live_config(s: Settings):
    from services.live import LiveConfig
    from services.settings import LIVE_CONTROL_PERIOD_S

    archive_every = max(1, round(s.telemetry_rate_hz / s.live_archive_rate_hz))
    return LiveConfig(
        mill=s.mill,
        period_s=LIVE_CONTROL_PERIOD_S,
        block_periods=s.block_periods,
        record_every=s.record_every,
        archive_dir=s.archive_dir if s.live_archive else None,
        archive_every=archive_every,
        archive_segment_s=s.live_archive_segment_s,
        archive_keep_bytes=int(s.live_archive_keep_mb * 2**20),
    )


def bind_socket(host: str, port: int) -> socket.socket:
    """The listening socket, bound before anything starts so a taken port is one line, not a traceback."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise SettingsError(f"setting port={port}: cannot listen on {host}:{port}: {exc.strerror}") from None
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def _is_loopback(host: str) -> bool:
    return host in ("localhost", "::1") or host.startswith("127.")


def serve(args) -> None:
    """Run ``millsim serve`` until interrupted: the runtime, then uvicorn on the pre-bound socket."""
    import uvicorn

    from services.api.app import create_app

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    settings = settings_from_args(args)
    if not _is_loopback(settings.host) and settings.token() is None:
        _log.warning(
            "listening on %s without MILLSIM_API_TOKEN: anyone who reaches it can steer the mill", settings.host
        )
    sock = bind_socket(settings.host, settings.port)
    runtime = Runtime(settings)
    try:
        runtime.start()
        _log.info(
            "millsim: REST on http://%s:%d (docs at /docs), zenoh %s %s, mill '%s'",
            settings.host,
            sock.getsockname()[1],
            settings.zenoh_resolved_mode,
            settings.zenoh_resolved_listen or settings.zenoh_connect,
            settings.mill,
        )
        config = uvicorn.Config(create_app(settings, runtime), log_level="info", lifespan="on")
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        runtime.close()
        sock.close()


def _utc_now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
