"""The live mill: one ``Simulation`` advanced against the wall clock, steered while it rolls.

Three kinds of thread touch it, and only one touches the simulation:

* the **pacing thread** advances the simulation in blocks of control periods (``periods_per_block``), each
  when its end is due on the wall clock (``lag = wall - simulated`` is measured per block), and applies
  queued commands (setpoints, controller switches, coil changes) between blocks, so the kernel needs
  no lock;
* the **telemetry thread** turns each block into per-sample JSON messages for the bus and the coil's
  MCAP archive; it is fed through a bounded queue, so a slow bus or disk drops (and counts) samples
  instead of stalling the mill;
* controller synthesis and the trim of a new coil run in a **design process** (``DesignPool``), so
  neither the GIL nor the CPU of the real-time loop is taken by an LMI solve.

Setpoints arrive by REST or Zenoh and go through the same ``LiveMill.request_setpoint``; a refused one
leaves the mill rolling, changes nothing and is published on ``events`` with its reason.
"""

from __future__ import annotations

import concurrent.futures as cf
import gc
import logging
import queue
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np

from millsim.control.base import LooperController, check_controller_name
from millsim.errors import MillsimError, ScheduleError, SetpointError
from millsim.params import MillParams
from millsim.physics.mill import layout_of
from millsim.runner import design_looper
from millsim.schedule import Schedule, schedule_hash, to_params
from millsim.sim import kernel
from millsim.sim.engine import STATUS_NAMES, Block, Simulation
from millsim.units import DEG, MPA
from services.archive.metadata import metadata_text, package_versions, schedule_yaml
from services.archive.writer import ArchiveWriter
from services.bus import keys
from services.procs import ignore_interrupts, spawn_pool
from services.telemetry import MillSamples, TelemetryKeys, stand_numbers, telemetry_messages

_log = logging.getLogger(__name__)

LAG_WINDOW = 12_000  # blocks in the lag percentiles: the last minute at 5 ms blocks
RESYNC_LAG_S = 0.5  # further behind than this, the mill re-anchors to the wall clock instead of racing
OUTBOX_SIZE = 2000  # telemetry blocks and events waiting for the telemetry thread


class MillBusy(MillsimError):
    """The live mill cannot take this command now (not rolling yet, or the same change is synthesizing)."""


class Publisher(Protocol):
    """What the live mill needs from a bus (``services.bus.zenoh_bus.ZenohBus`` is one)."""

    def publish(self, key: str, payload: dict[str, Any]) -> bool: ...

    def publish_event(self, t: float, kind: str, detail: str, **fields: Any) -> bool: ...

    def stats(self) -> dict[str, int]: ...


def tune_for_real_time() -> None:
    """Process settings the pacing thread needs, called once the heavy imports are done and before the
    mill rolls (this collection itself takes 0.1-0.2 s): the GIL back within a millisecond of its due
    time, and no full garbage collection walking the start-up heap later (numba, scipy and cvxpy leave
    about a million objects; collecting them stalled every thread for 85-95 ms about every 35 s)."""
    sys.setswitchinterval(0.001)
    gc.collect()
    gc.freeze()


# --- coils and their design ----------------------------------------------------------------------------


@dataclass(frozen=True)
class CoilPlan:
    """What a coil change asks for: a validated schedule and the controller of each looper."""

    schedule: Schedule
    schedule_id: str
    document: dict
    controller: str = "ismc-hinf"
    loopers: dict[int, str] = field(default_factory=dict)  # overrides of ``controller`` by looper number

    def controller_for(self, number: int) -> str:
        return self.loopers.get(number, self.controller)


@dataclass(frozen=True)
class CoilDesign:
    """A plan with its trimmed SI parameters and one synthesised controller per looper."""

    plan: CoilPlan
    params: MillParams
    controllers: tuple[LooperController, ...]


def check_plan(plan: CoilPlan) -> None:
    """Refuse, before any synthesis, controller names or looper numbers the plan's mill cannot take."""
    check_controller_name(plan.controller)
    n_loopers = len(plan.schedule.loopers)
    for number, name in plan.loopers.items():
        if not 1 <= number <= n_loopers:
            raise ScheduleError(f"loopers.{number}: not a looper of schedule {plan.schedule.name} (1..{n_loopers})")
        check_controller_name(name)


def design_coil(plan: CoilPlan) -> CoilDesign:
    """Trim the schedule and synthesise every looper's controller (runs in the design process)."""
    p = to_params(plan.schedule)
    controllers = tuple(design_looper(p, n, plan.controller_for(n)) for n in p.looper_numbers)
    return CoilDesign(plan, p, controllers)


def _warm_up() -> None:
    """The design process's initializer (its module imports the synthesis stack on unpickling)."""
    ignore_interrupts()


class DesignPool:
    """One design process (spawned, so no thread of the server is forked); replaced if it dies."""

    def __init__(self, max_workers: int = 1):
        self._max_workers = max_workers
        self._lock = threading.Lock()
        self._executor = self._new()

    def _new(self) -> cf.ProcessPoolExecutor:
        executor = spawn_pool(self._max_workers, initializer=_warm_up)
        self.warm = executor.submit(_warm_up)  # start the process now, not at the first coil change
        return executor

    def submit(self, fn: Callable, *args) -> cf.Future:
        with self._lock:
            try:
                return self._executor.submit(fn, *args)
            except cf.process.BrokenProcessPool:
                _log.warning("design process died; starting a new one")
                self._executor.shutdown(wait=False)
                self._executor = self._new()
                return self._executor.submit(fn, *args)

    def shutdown(self) -> None:
        with self._lock:
            self._executor.shutdown(wait=True, cancel_futures=True)


@dataclass(frozen=True)
class LiveConfig:
    """How the live mill paces, samples and archives."""

    mill: str = keys.DEFAULT_MILL
    period_s: float = 1e-3
    block_periods: int = 5
    record_every: int = 10  # control periods per telemetry sample
    archive_dir: Path | None = None  # None: no live archive
    archive_every: int = 1  # telemetry samples per archived sample
    archive_segment_s: float = 900.0  # simulated seconds per live archive file: a coil may roll for weeks
    archive_keep_bytes: int = 10 * 2**30  # the live archives' total; the oldest files go first
    outbox_size: int = OUTBOX_SIZE
    lag_window: int = LAG_WINDOW  # blocks kept for the lag percentiles

    @property
    def telemetry_rate_hz(self) -> float:
        return 1.0 / (self.period_s * self.record_every)

    @property
    def periods_per_block(self) -> int:
        """Control periods per block: at least one telemetry sample each, so no block is empty."""
        return max(self.block_periods, self.record_every)


@dataclass(frozen=True)
class SetpointApplied:
    looper: int
    theta_ref_deg: float
    sigma_ref_mpa: float
    t_s: float


@dataclass
class _Coil:
    """A coil on the mill: its number, design and the telemetry keys of its layout."""

    number: int
    design: CoilDesign
    started_utc: str
    tkeys: TelemetryKeys
    next_sample: int = 0  # index of the telemetry sample the telemetry thread expects next


class _Snapshot(NamedTuple):
    coil: _Coil
    t_s: float
    x: np.ndarray
    params: MillParams
    controllers: tuple[str, ...]


class _BlockItem(NamedTuple):
    coil: _Coil
    block: Block
    params: MillParams
    controllers: tuple[str, ...]


class _EventItem(NamedTuple):
    coil: _Coil | None
    t_s: float
    kind: str
    detail: str
    fields: dict


_STOP = object()


class LagStats:
    """Lag of each block (wall minus simulated time at its end), with percentiles over the last ``window``."""

    def __init__(self, window: int = LAG_WINDOW):
        self._ring = np.zeros(window)
        self.max_s = 0.0
        self.count = 0

    def add(self, lag_s: float) -> None:
        self._ring[self.count % self._ring.size] = lag_s
        self.count += 1
        if lag_s > self.max_s:
            self.max_s = lag_s

    def values_s(self) -> np.ndarray:
        """The lags in the window, oldest first."""
        n, size = self.count, self._ring.size
        if n <= size:
            return self._ring[:n].copy()
        return np.roll(self._ring, -(n % size))

    def summary_ms(self) -> dict[str, float | None]:
        lags = self.values_s()
        if lags.size == 0:
            return {"last": None, "p50": None, "p99": None, "max": None, "blocks": 0}
        p50, p99 = np.percentile(lags, [50, 99]) * 1e3
        return {
            "last": float(lags[-1] * 1e3),
            "p50": float(p50),
            "p99": float(p99),
            "max": self.max_s * 1e3,
            "blocks": self.count,
        }


class LiveMill:
    """A mill rolling in real time; see the module docstring for who does what."""

    def __init__(self, config: LiveConfig, bus: Publisher, designer: DesignPool | cf.Executor):
        self.config = config
        self.bus = bus
        self._designer = designer
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._outbox: queue.Queue = queue.Queue(maxsize=config.outbox_size)
        self._stopping = threading.Event()
        self._lock = threading.Lock()  # pending work and counters shared with request threads
        self._sim: Simulation | None = None  # the pacing thread's alone
        self._coil: _Coil | None = None
        self._snapshot: _Snapshot | None = None
        self._seq: dict[str, int] = {}
        self._coils = 0
        self._origin = 0.0
        self._zeros = np.zeros((0, 0))
        self.lag = LagStats(config.lag_window)
        self.overruns = 0
        self.faults = 0
        self.blocks_dropped = 0
        self.samples_dropped = 0
        self.events_dropped = 0
        self.last_error: str | None = None
        self._pending_coil: dict | None = None
        self._pending_controllers: dict[int, str] = {}
        self._archive = None  # the telemetry thread's alone
        self._archive_coil: _Coil | None = None
        self._archive_info: dict = {}
        self._closers: list[threading.Thread] = []
        self._pacer = threading.Thread(target=self._pace_loop, name=f"millsim-pacing-{config.mill}", daemon=True)
        self._sender = threading.Thread(
            target=self._telemetry_loop, name=f"millsim-telemetry-{config.mill}", daemon=True
        )
        self._kernel_warm = False

    # --- lifetime --------------------------------------------------------------------------------------

    def start(self) -> None:
        self._pacer.start()
        self._sender.start()

    def close(self) -> None:
        """Stop rolling, send what is queued, close the coil's archive."""
        self._stopping.set()
        if self._pacer.is_alive():
            self._pacer.join()
        if self._sender.is_alive():
            self._outbox.put(_STOP)
            self._sender.join()
        self._close_archive(wait=True)
        for closer in self._closers:
            closer.join()

    # --- coils -----------------------------------------------------------------------------------------

    def request_coil(self, plan: CoilPlan) -> dict:
        """Start trimming and synthesising a new coil off the real-time loop; the mill switches when ready."""
        check_plan(plan)
        with self._lock:
            if self._pending_coil is not None:
                raise MillBusy(
                    f"schedule: coil {self._pending_coil['name']} is still synthesizing; try again when it is rolling"
                )
            self._pending_coil = {"schedule_id": plan.schedule_id, "name": plan.schedule.name, "since_utc": _utc_now()}
            pending = dict(self._pending_coil)
        future = self._designer.submit(design_coil, plan)
        future.add_done_callback(lambda f: self._coil_designed(f, plan))
        return pending

    def _coil_designed(self, future: cf.Future, plan: CoilPlan) -> None:
        try:
            design = future.result()
        except (Exception, cf.CancelledError) as exc:  # noqa: BLE001 - reported as an event, the mill rolls on
            with self._lock:
                self._pending_coil = None
            reason = _reason(exc)
            self.last_error = f"schedule {plan.schedule.name}: {reason}"
            self._event(
                "input_refused", f"coil change to {plan.schedule.name} refused: {reason}", schedule_id=plan.schedule_id
            )
            return
        if not self._stopping.is_set():
            self.install_coil(design)

    def install_coil(self, design: CoilDesign) -> None:
        """Queue a designed coil; the pacing thread swaps it in between two blocks."""
        sim = Simulation(
            design.params,
            list(design.controllers),
            period_s=self.config.period_s,
            record_every=self.config.record_every,
        )
        if not self._kernel_warm:  # the first advance loads (or compiles) the kernel: not on the real-time loop
            Simulation(design.params, list(design.controllers), period_s=self.config.period_s).advance(
                np.zeros((1, sim.layout.n_disturbances))
            )
            self._kernel_warm = True
        self._commands.put(lambda: self._swap_coil(sim, design))

    def _swap_coil(self, sim: Simulation, design: CoilDesign) -> None:
        self._coils += 1
        p = design.params
        coil = _Coil(
            self._coils,
            design,
            _utc_now(),
            TelemetryKeys(self.config.mill, p.looper_numbers, stand_numbers(p), self._seq),
        )
        self._sim, self._coil = sim, coil
        self._zeros = np.zeros((self.config.periods_per_block, sim.layout.n_disturbances))
        self._origin = time.perf_counter()
        with self._lock:
            if self._pending_coil is not None and self._pending_coil["schedule_id"] == design.plan.schedule_id:
                self._pending_coil = None
            self._pending_controllers.clear()
        self._take_snapshot()
        self._event(
            "schedule_loaded",
            f"coil {coil.number}: schedule {design.plan.schedule.name}",
            schedule_id=design.plan.schedule_id,
            coil=coil.number,
            controllers={str(n): c.name for n, c in zip(p.looper_numbers, design.controllers)},
        )

    # --- setpoints and controllers ---------------------------------------------------------------------

    def request_setpoint(
        self, number: int, theta_deg: float | None = None, sigma_mpa: float | None = None, source: str = "rest"
    ) -> cf.Future:
        """Queue a setpoint change; the future gives ``SetpointApplied`` or the ``SetpointError``.

        The check is ``Simulation.set_setpoint`` (``millsim.setpoint.apply_setpoint``), applied between
        blocks, whichever path the request came by; a refusal is also published on ``events``.
        """
        future: cf.Future = cf.Future()
        if theta_deg is None and sigma_mpa is None:
            self._refuse(future, number, source, SetpointError(f"looper {number}: give theta_deg, sigma_mpa or both"))
        elif self._snapshot is None:
            self._refuse(future, number, source, MillBusy("mill: not rolling yet (the first coil is synthesizing)"))
        else:
            self._commands.put(lambda: self._apply_setpoint(future, number, theta_deg, sigma_mpa, source))
        return future

    def _apply_setpoint(self, future: cf.Future, number: int, theta_deg, sigma_mpa, source: str) -> None:
        if not future.set_running_or_notify_cancel():
            return  # the caller gave up waiting; an unanswered change is not applied
        sim = self._sim
        try:
            sim.set_setpoint(
                number, None if theta_deg is None else theta_deg * DEG, None if sigma_mpa is None else sigma_mpa * MPA
            )
        except MillsimError as exc:
            future.set_exception(exc)
            self._event(
                "input_refused",
                str(exc),
                looper=number,
                source=source,
                request=_drop_none({"theta_deg": theta_deg, "sigma_mpa": sigma_mpa}),
            )
            return
        j = number - sim.params.first_looper
        applied = SetpointApplied(
            number,
            float(sim.params.loopers.theta_ref_rad[j] / DEG),
            float(sim.params.loopers.sigma_ref_pa[j] / MPA),
            sim.t_s,
        )
        future.set_result(applied)
        self._take_snapshot()
        self._event(
            "setpoint_changed",
            f"looper {number}: theta_ref_deg={applied.theta_ref_deg:g}, sigma_ref_mpa={applied.sigma_ref_mpa:g}",
            looper=number,
            source=source,
            theta_ref_deg=applied.theta_ref_deg,
            sigma_ref_mpa=applied.sigma_ref_mpa,
        )

    def _refuse(self, future: cf.Future, number: int, source: str, exc: MillsimError) -> None:
        future.set_running_or_notify_cancel()
        future.set_exception(exc)
        self._event("input_refused", str(exc), looper=number, source=source)

    def on_bus_setpoint(self, number: int, payload: dict | None, error: str | None) -> None:
        """``ZenohBus.on_setpoint`` callback: the same path as REST; refusals go out on ``events``."""
        if error is not None:
            self._event("input_refused", f"looper {number}: {error}", looper=number, source="zenoh")
            return
        self.request_setpoint(number, payload.get("theta_deg"), payload.get("sigma_mpa"), source="zenoh")

    def request_controller(self, number: int, name: str, source: str = "rest") -> dict:
        """Synthesise controller ``name`` for looper ``number`` off the loop; switch bumplessly when ready."""
        check_controller_name(name)
        snap = self._require_snapshot()
        if number not in snap.params.looper_numbers:
            raise SetpointError(
                f"looper: {number} is not a looper of this mill "
                f"({snap.params.looper_numbers[0]}..{snap.params.looper_numbers[-1]})"
            )
        with self._lock:
            if number in self._pending_controllers:
                raise MillBusy(
                    f"looper {number}: a switch to {self._pending_controllers[number]} is still synthesizing"
                )
            self._pending_controllers[number] = name
        coil = snap.coil
        future = self._designer.submit(design_looper, snap.params, number, name)
        future.add_done_callback(lambda f: self._controller_designed(f, coil, number, name, source))
        return {"looper": number, "controller": name, "status": "synthesizing"}

    def _controller_designed(self, future: cf.Future, coil: _Coil, number: int, name: str, source: str) -> None:
        try:
            controller = future.result()
        except (Exception, cf.CancelledError) as exc:  # noqa: BLE001 - reported as an event, the mill rolls on
            with self._lock:
                self._pending_controllers.pop(number, None)
            self._event(
                "input_refused", f"looper {number}: controller {name}: {_reason(exc)}", looper=number, source=source
            )
            return
        self._commands.put(lambda: self._switch(coil, number, controller, source))

    def _switch(self, coil: _Coil, number: int, controller: LooperController, source: str) -> None:
        with self._lock:
            self._pending_controllers.pop(number, None)
        if coil is not self._coil:
            self._event(
                "input_refused",
                f"looper {number}: switch to {controller.name} dropped: the coil changed while it was synthesized",
                looper=number,
                source=source,
            )
            return
        sim = self._sim
        j = sim.looper_index(number)
        before = sim.controllers[j].name
        sim.switch_controller(number, controller)
        self._take_snapshot()
        self._event(
            "controller_switched",
            f"looper {number}: {before} -> {controller.name}",
            looper=number,
            source=source,
            controller=controller.name,
            previous=before,
            gamma=controller.gamma,
            summary=controller.summary(),
        )

    def looper_numbers(self) -> tuple[int, ...]:
        """Numbers of the loopers of the coil rolling now."""
        return self._require_snapshot().params.looper_numbers

    def _require_snapshot(self) -> _Snapshot:
        snap = self._snapshot
        if snap is None:
            raise MillBusy("mill: not rolling yet (the first coil is synthesizing)")
        return snap

    # --- the real-time loop ----------------------------------------------------------------------------

    def _pace_loop(self) -> None:
        try:
            while not self._stopping.is_set():
                if self._sim is None:
                    self._run_commands(wait_s=0.02)
                    continue
                self._pace_one_block()
        except Exception as exc:  # noqa: BLE001 - a bug here must be visible in /mill/state, not silent
            _log.exception("pacing thread stopped")
            self.last_error = f"pacing thread stopped: {type(exc).__name__}: {exc}"
            self._event("fault", f"the live mill stopped: {type(exc).__name__}: {exc}")

    def _pace_one_block(self) -> None:
        sim, cfg = self._sim, self.config
        due = self._origin + (sim.k + cfg.periods_per_block) * cfg.period_s
        delay = due - time.perf_counter()
        if delay > 0 and self._stopping.wait(delay):
            return
        self._run_commands()
        if self._sim is not sim:
            return  # a new coil: it is paced from its own start
        block = sim.advance(self._zeros)
        lag = time.perf_counter() - due
        self.lag.add(lag)
        if lag > RESYNC_LAG_S:
            self.overruns += 1
            self._origin += lag
        self._take_snapshot()
        if block.k.size:
            self._offer(
                _BlockItem(self._coil, block, sim.params, tuple(c.name for c in sim.controllers)), samples=block.k.size
            )
        if sim.status != kernel.OK:
            self._restart_after_fault(sim)

    def _run_commands(self, wait_s: float = 0.0) -> None:
        try:
            command = self._commands.get(timeout=wait_s) if wait_s else self._commands.get_nowait()
        except queue.Empty:
            return
        while True:
            try:
                command()
            except Exception:  # noqa: BLE001 - one bad command must not stop the mill
                _log.exception("live mill command failed")
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return

    def _restart_after_fault(self, sim: Simulation) -> None:
        self.faults += 1
        status = STATUS_NAMES[sim.status]
        detail = (
            f"coil {self._coil.number}: plant {status} at t = {sim.t_s:.3f} s; restarted from the trim as a new coil"
        )
        self.last_error = detail
        self._event("fault", detail, status=status)
        design = replace(self._coil.design, params=sim.params, controllers=tuple(sim.controllers))
        fresh = Simulation(
            sim.params, list(sim.controllers), period_s=self.config.period_s, record_every=self.config.record_every
        )
        self._swap_coil(fresh, design)

    def _take_snapshot(self) -> None:
        sim = self._sim
        self._snapshot = _Snapshot(
            self._coil, sim.t_s, sim.x.copy(), sim.params, tuple(c.name for c in sim.controllers)
        )

    # --- telemetry -------------------------------------------------------------------------------------

    def _offer(self, item, samples: int = 0) -> None:
        try:
            self._outbox.put_nowait(item)
        except queue.Full:
            with self._lock:
                if isinstance(item, _BlockItem):
                    self.blocks_dropped += 1
                    self.samples_dropped += samples * (len(item.coil.tkeys.loopers) + len(item.coil.tkeys.stands))
                else:
                    self.events_dropped += 1

    def _event(self, kind: str, detail: str, **fields) -> None:
        snap = self._snapshot
        coil = self._coil if threading.current_thread() is self._pacer else (snap.coil if snap else None)
        t_s = self._sim.t_s if threading.current_thread() is self._pacer and self._sim else (snap.t_s if snap else 0.0)
        self._offer(_EventItem(coil, round(t_s, 9), kind, detail, fields))

    def _telemetry_loop(self) -> None:
        while True:
            item = self._outbox.get()
            if item is _STOP:
                return
            try:
                if isinstance(item, _BlockItem):
                    self._send_block(item)
                else:
                    self._send_event(item)
            except Exception:  # noqa: BLE001 - the thread must outlive one bad sample
                _log.exception("live telemetry failed for one item")

    def _send_block(self, item: _BlockItem) -> None:
        coil = item.coil
        archive = self._archive_for(coil, t_s=item.block.k[0] * self.config.period_s)
        _skip_dropped(coil, item.block.k, self.config.record_every)
        samples = MillSamples.from_block(item.block, layout_of(item.params), item.params, self.config.period_s)
        # the archive keeps every archive_every-th telemetry sample (k is a multiple of record_every)
        every_ns = round(self.config.record_every * self.config.archive_every * self.config.period_s * 1e9)
        bus = self.bus
        for message in telemetry_messages(samples, item.controllers, coil.tkeys):
            try:
                bus.publish(message.key, message.payload)
                if archive is not None and message.log_time_ns % every_ns == 0:
                    archive.write(message.key, message.kind, message.log_time_ns, message.payload)
            except ValueError as exc:  # a NaN of a diverging plant: this sample cannot be sent as JSON
                with self._lock:
                    self.samples_dropped += 1
                _log.debug("sample on %s not sent: %s", message.key, exc)

    def _send_event(self, item: _EventItem) -> None:
        fields = {k: v for k, v in item.fields.items() if k != "summary"}
        self.bus.publish_event(item.t_s, item.kind, item.detail, **fields)
        if item.coil is None:
            return
        archive = self._archive_for(item.coil, open_new=False)
        if archive is None:
            return
        t_ns = round(item.t_s * 1e9)
        archive.write(
            keys.events(self.config.mill),
            "event",
            t_ns,
            {"t": item.t_s, "kind": item.kind, "detail": item.detail, **fields},
        )
        if item.kind == "controller_switched":
            archive.add_metadata(
                f"millsim.controller_switch.looper{item.fields['looper']}.t{t_ns}",
                {
                    "t_s": repr(item.t_s),
                    "looper": str(item.fields["looper"]),
                    "summary": metadata_text(item.fields.get("summary")),
                },
            )

    def _archive_for(self, coil: _Coil, open_new: bool = True, t_s: float | None = None):
        """The archive of ``coil`` for samples from simulated time ``t_s`` on; opening one (a new coil, or the
        next segment of this one once ``archive_segment_s`` have passed) closes the previous file in a closer
        thread and prunes the oldest live archives beyond ``archive_keep_bytes``."""
        if self.config.archive_dir is None:
            return None
        if coil is self._archive_coil:
            if t_s is None or t_s - self._archive_info["segment_start_s"] < self.config.archive_segment_s:
                return self._archive
            part = self._archive_info["part"] + 1
        elif not open_new:
            return None
        else:
            part = 1
        self._close_archive(wait=False)
        self._archive_coil = coil
        try:
            self._archive = open_coil_archive(self.config, coil.number, coil.design, coil.started_utc, part)
        except (OSError, MillsimError) as exc:
            self._archive = None
            self.last_error = f"live archive: {exc}"
            _log.error("cannot open the live archive of coil %d: %s", coil.number, exc)
        else:
            try:
                prune_archives(self._archive.path.parent, self.config.archive_keep_bytes, keep=self._archive.path)
            except OSError as exc:  # a file removed by hand meanwhile: try again at the next segment
                _log.warning("pruning the live archives failed: %s", exc)
        self._archive_info = {
            "path": str(self._archive.path) if self._archive else None,
            "coil": coil.number,
            "part": part,
            "segment_start_s": 0.0 if t_s is None else t_s,
        }
        return self._archive

    def _close_archive(self, wait: bool) -> None:
        archive, self._archive, self._archive_coil = self._archive, None, None
        if archive is None:
            return
        closer = threading.Thread(
            target=_close_quietly, args=(archive,), name=f"archive-close-{archive.path.name}", daemon=True
        )
        closer.start()
        self._closers = [c for c in self._closers if c.is_alive()] + [closer]
        if wait:
            closer.join()

    # --- state -----------------------------------------------------------------------------------------

    def state(self) -> dict:
        """JSON-ready snapshot for ``GET /mill/state`` and the Zenoh ``state`` queryable."""
        snap = self._snapshot
        with self._lock:
            pending_coil = dict(self._pending_coil) if self._pending_coil else None
            pending_controllers = {str(n): name for n, name in self._pending_controllers.items()}
            drops = {
                "blocks_dropped": self.blocks_dropped,
                "samples_dropped": self.samples_dropped,
                "events_dropped": self.events_dropped,
            }
        synthesizing = pending_coil is not None or bool(pending_controllers)
        rolling = snap is not None and self._pacer.is_alive()
        if not self._pacer.is_alive():
            status = "stopped"
        else:
            status = "synthesizing" if synthesizing or snap is None else "rolling"
        bus = self.bus.stats()
        lost = bus["dropped"] + drops["samples_dropped"]
        offered = bus["published"] + bus["failed"] + bus["queue_depth"] + lost
        state = {
            "mill": self.config.mill,
            "status": status,
            "rolling": rolling,
            "telemetry_rate_hz": self.config.telemetry_rate_hz,
            "block_s": self.config.periods_per_block * self.config.period_s,
            "lag_ms": self.lag.summary_ms(),
            "overruns": self.overruns,
            "faults": self.faults,
            "pending": {"schedule": pending_coil, "controllers": pending_controllers},
            "telemetry": {**bus, **drops, "drop_fraction": lost / offered if offered else 0.0},
            "archive": self._archive_state(),
            "last_error": self.last_error,
            "coil": None,
            "t_s": None,
            "schedule": None,
            "loopers": [],
            "stands": [],
        }
        if snap is not None:
            state.update(_rolling_state(snap))
        return state

    def _archive_state(self) -> dict | None:
        archive = self._archive
        if archive is None:
            return None
        try:
            return {**self._archive_info, **archive.stats()}
        except MillsimError:
            return dict(self._archive_info)


def _skip_dropped(coil: _Coil, k: np.ndarray, record_every: int) -> None:
    """Blocks dropped before the telemetry thread still use up their ``seq`` numbers, so a subscriber
    sees every lost sample as a gap, wherever it was lost."""
    first = int(k[0]) // record_every
    gap = first - coil.next_sample
    if gap > 0:
        seq = coil.tkeys.seq
        for key in coil.tkeys.loopers + coil.tkeys.stands:
            seq[key] = seq.get(key, 0) + gap
    coil.next_sample = int(k[-1]) // record_every + 1


def _rolling_state(snap: _Snapshot) -> dict:
    p = snap.params
    lay = layout_of(p)
    x = snap.x
    plan = snap.coil.design.plan
    loopers = [
        {
            "looper": n,
            "controller": snap.controllers[j],
            "theta_deg": _finite(x[lay.theta][j] / DEG),
            "sigma_mpa": _finite(x[lay.sigma][j] / MPA),
            "theta_ref_deg": float(p.loopers.theta_ref_rad[j] / DEG),
            "sigma_ref_mpa": float(p.loopers.sigma_ref_pa[j] / MPA),
            "theta_min_deg": float(p.loopers.theta_min_rad[j] / DEG),
            "theta_max_deg": float(p.loopers.theta_max_rad[j] / DEG),
        }
        for j, n in enumerate(p.looper_numbers)
    ]
    stands = [
        {"stand": number, "name": name, "speed_m_s": _finite(x[lay.speed][i])}
        for i, (number, name) in enumerate(zip(stand_numbers(p), p.stands.names))
    ]
    return {
        "coil": snap.coil.number,
        "t_s": snap.t_s,
        "schedule": {"id": plan.schedule_id, "name": plan.schedule.name, "started_utc": snap.coil.started_utc},
        "loopers": loopers,
        "stands": stands,
    }


def open_coil_archive(config: LiveConfig, number: int, design: CoilDesign, started_utc: str, part: int = 1):
    """The MCAP file of one live coil (``part`` > 1: its next segment), its metadata and the schedule
    attached."""
    plan = design.plan
    directory = config.archive_dir / "live"
    directory.mkdir(parents=True, exist_ok=True)
    stamp = started_utc.replace(":", "").replace("-", "")
    suffix = f"-part{part:03d}" if part > 1 else ""
    path = directory / f"{config.mill}-{stamp}-coil{number:04d}{suffix}.mcap"
    metadata = {
        "kind": "live-coil",
        "mill": config.mill,
        "coil": str(number),
        "part": str(part),
        "started_utc": started_utc,
        "schedule": plan.schedule.name,
        "schedule_id": plan.schedule_id,
        "schedule_hash": schedule_hash(plan.schedule),
        "scenario": "live",
        "seed": "none",
        "telemetry_rate_hz": repr(config.telemetry_rate_hz),
        "archive_rate_hz": repr(config.telemetry_rate_hz / config.archive_every),
        "controllers": metadata_text(
            {str(n): c.summary() for n, c in zip(design.params.looper_numbers, design.controllers)}
        ),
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


def _close_quietly(archive) -> None:
    try:
        archive.close()
    except MillsimError as exc:
        _log.error("%s", exc)


def _finite(value) -> float | None:
    """A float for JSON; None for the NaN of a plant that diverged in the last block."""
    value = float(value)
    return value if np.isfinite(value) else None


def _reason(exc: BaseException) -> str:
    if isinstance(exc, MillsimError):
        return str(exc)
    if isinstance(exc, cf.CancelledError):
        return "cancelled (the server is stopping)"
    return f"{type(exc).__name__}: {exc}"


def _drop_none(d: dict) -> dict:
    return {k: v for k, v in d.items() if v is not None}


def _utc_now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
