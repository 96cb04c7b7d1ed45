"""What a running ``millsim serve`` holds: the bus, the live mill and its design process, the run queue and
the schedule store.

``Runtime.start`` repairs the archives a killed server left unfinished, then opens everything in dependency
order and refuses a bad setting, schedule or taken port with one line before uvicorn starts;
``Runtime.close`` stops it all within ``SHUTDOWN_BUDGET_S`` (the design process is killed, not waited for; a
run still running after ``RUN_STOP_S`` is killed and runs again at the next start), so the deployments' grace
periods (``deploy/``) cover it. Tests and benchmarks start a ``Runtime`` the same way on ephemeral ports.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import time

from services.archive.repair import repair_archives
from services.bus.zenoh_bus import ZenohBus
from services.console.hub import ConsoleHub
from services.live.coils import CoilPlan, DesignPool, design_coil
from services.live.config import LiveConfig
from services.live.mill import LiveMill
from services.live.pacing import tune_for_real_time
from services.runs.queue import RunQueue
from services.schedule_store import ScheduleStore, StoredSchedule
from services.settings import LIVE_CONTROL_PERIOD_S, Settings, SettingsError
from services.shipped import schedule_file

_log = logging.getLogger(__name__)

RUN_STOP_S = 5.0  # a run that has not noticed its cancel flag by then is killed (it is re-run at the next start)
# the most close() takes: the bus drains for up to 2 x 5 s, runs stop within RUN_STOP_S, the rest in a second
SHUTDOWN_BUDGET_S = 20.0


class Runtime:
    """Everything ``millsim serve`` owns besides the HTTP server."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self.store = ScheduleStore(settings.archive_dir / "schedules")
        self.bus: ZenohBus | None = None
        self.mill: LiveMill | None = None
        self.designer: DesignPool | None = None
        self.jobs: RunQueue | None = None
        self.default_schedule: StoredSchedule | None = None
        self.console = ConsoleHub(
            settings.record_every * LIVE_CONTROL_PERIOD_S, settings.console_rate_hz, settings.console_queue_frames
        )
        self.foxglove = None  # FoxgloveLive with --foxglove-listen

    def start(self) -> None:
        """Open in dependency order; a refusal (schedule, port, config) is one MillsimError line."""
        s = self.settings
        try:
            s.archive_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SettingsError(f"setting archive_dir={str(s.archive_dir)!r}: cannot create: {exc.strerror}") from None
        repaired = repair_archives(s.archive_dir)
        if repaired:
            _log.warning("repaired %d archive(s) a killed server left unfinished", len(repaired))
        self.store.load()
        self.default_schedule = self.store.add_file(schedule_file(str(s.schedule)))  # a file or a shipped name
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
        self.foxglove = open_foxglove(s)
        taps = [self.console.offer] + ([self.foxglove.offer] if self.foxglove else [])
        self.mill = LiveMill(live_config(s), self.bus, self.designer, taps)
        _log.info(
            "millsim: synthesising the first coil's controllers (%s, %s on every looper)",
            plan.schedule.name,
            s.controller,
        )
        # imports the synthesis stack: the heap is complete before it is frozen
        design = design_coil(plan, on_looper=_report_design)
        tune_for_real_time()  # before the mill rolls: the collection walks a million objects
        self.mill.start()
        # on a fresh checkout the first coil compiles the kernel into numba's cache, so the run workers
        # started after it load the kernel instead of compiling it once more each
        _log.info("millsim: loading the engine (the first start compiles it into numba's cache: about a minute)")
        started = time.perf_counter()
        self.mill.install_coil(design)
        _log.info("millsim: engine ready in %.1f s; the mill is rolling", time.perf_counter() - started)
        self.bus.on_setpoint(self.mill.on_bus_setpoint)
        self.bus.serve_state(self.mill.state)
        self.jobs = RunQueue(s.archive_dir, s.mill, s.workers, s.max_queued_runs, stop_s=RUN_STOP_S)
        self.jobs.start()

    def wait_ready(self, timeout_s: float = 120.0) -> None:
        """Wait until the design and run worker processes have started (their imports take seconds)."""
        cf.wait([self.designer.warm], timeout=timeout_s)
        self.jobs.wait_ready(timeout_s)

    def close(self) -> None:
        """Stop everything started, whatever one part does: the design process first, so no coil arrives while
        the mill finishes its archive."""
        for part, stop in (
            (self.designer, "shutdown"),
            (self.mill, "close"),
            (self.foxglove, "close"),
            (self.bus, "close"),
            (self.jobs, "close"),
        ):
            if part is not None:
                try:
                    getattr(part, stop)()
                except Exception:  # noqa: BLE001 - stop the rest whatever one part does
                    _log.exception("stopping %s failed", type(part).__name__)


def _report_design(number: int, controller, seconds: float) -> None:
    gamma = "" if controller.gamma is None else f", gamma {controller.gamma:.3f}"
    _log.info("millsim:   looper %d: %s%s (%.1f s)", number, controller.name, gamma, seconds)


def open_foxglove(s: Settings):
    """The Foxglove WebSocket server ``--foxglove-listen`` asks for, or None; a refusal is one line."""
    if s.foxglove_address is None:
        return None
    from services.foxglove_live import FoxgloveLive  # the SDK's native library only when it is asked for

    host, port = s.foxglove_address
    try:
        return FoxgloveLive(host, port, s.mill)
    except RuntimeError as exc:  # the SDK's FoxgloveError for a taken port or a bad host
        raise SettingsError(f"setting foxglove_listen={s.foxglove_listen!r}: cannot listen: {exc}") from None


def live_config(s: Settings) -> LiveConfig:
    """The live mill's pacing, sampling and archiving, from the server's settings."""
    archive_every = max(1, round(s.telemetry_rate_hz / s.live_archive_rate_hz))
    return LiveConfig(
        mill=s.mill,
        period_s=LIVE_CONTROL_PERIOD_S,
        block_periods=s.block_periods,
        record_every=s.record_every,
        control_delay_periods=s.control_delay_periods,
        archive_dir=s.archive_dir if s.live_archive else None,
        archive_every=archive_every,
        archive_segment_s=s.live_archive_segment_s,
        archive_keep_bytes=int(s.live_archive_keep_mb * 2**20),
        coil_design_timeout_s=s.coil_design_timeout_s,
    )
