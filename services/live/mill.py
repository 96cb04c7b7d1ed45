"""``LiveMill``: the pacing thread that advances one ``Simulation`` against the wall clock, and the commands
(coil changes, setpoints, controller switches) it applies between blocks."""

from __future__ import annotations

import concurrent.futures as cf
import logging
import queue
import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from millsim.control.base import LooperController, check_controller_name
from millsim.errors import MillsimError, SetpointError
from millsim.runner import design_looper
from millsim.sim import kernel
from millsim.sim.engine import STATUS_NAMES, Simulation
from millsim.units import DEG, MPA
from services.live.coils import Coil, CoilDesign, CoilPlan, DesignPool, check_plan, design_coil, failure_reason
from services.live.config import LiveConfig
from services.live.outbox import Outbox, Publisher, Taps
from services.live.pacing import LagStats
from services.live.state import Snapshot, coil_state, telemetry_counts
from services.telemetry import TelemetryKeys, stand_numbers
from services.timestamps import utc_now

_log = logging.getLogger(__name__)

RESYNC_LAG_S = 0.5  # further behind than this, the mill re-anchors to the wall clock instead of racing


class MillBusy(MillsimError):
    """The live mill cannot take this command now (not rolling yet, or the same change is synthesizing)."""


@dataclass(frozen=True)
class SetpointApplied:
    looper: int
    theta_ref_deg: float
    sigma_ref_mpa: float
    t_s: float


class LiveMill:
    """A mill rolling in real time; see ``services.live`` for who does what."""

    def __init__(self, config: LiveConfig, bus: Publisher, designer: DesignPool | cf.Executor, taps: Taps = ()):
        self.config = config
        self.bus = bus
        self._designer = designer
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._outbox = Outbox(config, bus, on_error=self._record_error, taps=taps)  # taps: the console, Foxglove
        self._stopping = threading.Event()
        self._lock = threading.Lock()  # pending work shared with request threads
        self._sim: Simulation | None = None  # the pacing thread's alone
        self._coil: Coil | None = None
        self._snapshot: Snapshot | None = None
        self._seq: dict[str, int] = {}
        self._coils = 0
        self._origin = 0.0
        self._zeros = np.zeros((0, 0))
        self.lag = LagStats(config.lag_window)
        self.overruns = 0
        self.faults = 0
        self.records_given_back = self.records_kept = 0  # blocks whose records the engine may write again, or not
        self.last_error: str | None = None
        self._pending_coil: dict | None = None
        self._pending_controllers: dict[int, str] = {}
        self._pacer = threading.Thread(target=self._pace_loop, name=f"millsim-pacing-{config.mill}", daemon=True)
        self._kernel_warm = False

    # --- lifetime --------------------------------------------------------------------------------------

    def start(self) -> None:
        self._pacer.start()
        self._outbox.start()

    def close(self) -> None:
        """Stop rolling, send what is queued, close the coil's archive."""
        self._stopping.set()
        if self._pacer.is_alive():
            self._pacer.join()
        self._outbox.close()

    def _record_error(self, message: str) -> None:
        self.last_error = message

    # --- coils -----------------------------------------------------------------------------------------

    def request_coil(self, plan: CoilPlan) -> dict:
        """Start trimming and synthesising a new coil off the real-time loop; the mill switches when ready."""
        check_plan(plan)
        with self._lock:
            if self._pending_coil is not None:
                raise MillBusy(
                    f"schedule: coil {self._pending_coil['name']} is still synthesizing; try again when it is rolling"
                )
            self._pending_coil = {
                "schedule_id": plan.schedule_id,
                "name": plan.schedule.name,
                "since_utc": utc_now("seconds"),
            }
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
            reason = failure_reason(exc)
            self.last_error = f"schedule {plan.schedule.name}: {reason}"
            self._event(
                "input_refused", f"coil change to {plan.schedule.name} refused: {reason}", schedule_id=plan.schedule_id
            )
            return
        if not self._stopping.is_set():
            self.install_coil(design)

    def install_coil(self, design: CoilDesign) -> None:
        """Queue a designed coil; the pacing thread swaps it in between two blocks."""
        sim = self.config.simulation(design.params, design.controllers)
        if not self._kernel_warm:  # the first advance loads (or compiles) the kernel: not on the real-time loop
            self.config.simulation(design.params, design.controllers).advance(np.zeros((1, sim.layout.n_disturbances)))
            self._kernel_warm = True
        self._commands.put(lambda: self._swap_coil(sim, design))

    def _swap_coil(self, sim: Simulation, design: CoilDesign) -> None:
        self._coils += 1
        p = design.params
        coil = Coil(
            self._coils,
            design,
            utc_now("seconds"),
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
            request = {k: v for k, v in {"theta_deg": theta_deg, "sigma_mpa": sigma_mpa}.items() if v is not None}
            self._event("input_refused", str(exc), looper=number, source=source, request=request)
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
        snap.params.looper_index(number)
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

    def _controller_designed(self, future: cf.Future, coil: Coil, number: int, name: str, source: str) -> None:
        try:
            controller = future.result()
        except (Exception, cf.CancelledError) as exc:  # noqa: BLE001 - reported as an event, the mill rolls on
            with self._lock:
                self._pending_controllers.pop(number, None)
            self._event(
                "input_refused",
                f"looper {number}: controller {name}: {failure_reason(exc)}",
                looper=number,
                source=source,
            )
            return
        self._commands.put(lambda: self._switch(coil, number, controller, source))

    def _switch(self, coil: Coil, number: int, controller: LooperController, source: str) -> None:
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
        before = sim.controllers[sim.looper_index(number)].name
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

    def check_looper(self, number: int) -> None:
        """Refuse a looper number the coil rolling now does not have (``UnknownLooper``), or ``MillBusy``."""
        self._require_snapshot().params.looper_index(number)

    def _require_snapshot(self) -> Snapshot:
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
        self._give_records_back(sim)
        block = sim.advance(self._zeros)
        lag = time.perf_counter() - due
        self.lag.add(lag)
        if lag > RESYNC_LAG_S:
            self.overruns += 1
            self._origin += lag
        self._take_snapshot()
        if block.k.size:
            self._outbox.offer_block(self._coil, block, sim.params, tuple(c.name for c in sim.controllers))
        if sim.status != kernel.OK:
            self._restart_after_fault(sim)

    def _give_records_back(self, sim: Simulation) -> None:
        """The last block's records go back to the engine unless the outbox or the telemetry thread still holds
        that Block (the engine counts the references and refuses): then the next block takes fresh memory."""
        try:
            sim.release_records()
            self.records_given_back += 1
        except MillsimError:
            self.records_kept += 1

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
        self._swap_coil(self.config.simulation(sim.params, sim.controllers), design)

    def _take_snapshot(self) -> None:
        sim = self._sim
        self._snapshot = Snapshot(self._coil, sim.t_s, sim.x.copy(), sim.params, tuple(c.name for c in sim.controllers))

    def _event(self, kind: str, detail: str, **fields) -> None:
        """Publish an event of the coil rolling now (from the pacing thread) or of the last snapshot."""
        on_pacer = threading.current_thread() is self._pacer
        snap = self._snapshot
        coil = self._coil if on_pacer else (snap.coil if snap else None)
        t_s = self._sim.t_s if on_pacer and self._sim else (snap.t_s if snap else 0.0)
        self._outbox.offer_event(coil, round(t_s, 9), kind, detail, fields)

    # --- state -----------------------------------------------------------------------------------------

    def state(self) -> dict:
        """JSON-ready snapshot for ``GET /mill/state`` and the Zenoh ``state`` queryable."""
        snap = self._snapshot
        with self._lock:
            pending_coil = dict(self._pending_coil) if self._pending_coil else None
            pending_controllers = {str(n): name for n, name in self._pending_controllers.items()}
        if not self._pacer.is_alive():
            status = "stopped"
        elif pending_coil is not None or pending_controllers or snap is None:
            status = "synthesizing"
        else:
            status = "rolling"
        return {
            "mill": self.config.mill,
            "status": status,
            "rolling": snap is not None and self._pacer.is_alive(),
            "telemetry_rate_hz": self.config.telemetry_rate_hz,
            "block_s": self.config.periods_per_block * self.config.period_s,
            "control_delay_periods": self.config.control_delay_periods,
            "lag_ms": self.lag.summary_ms(),
            "overruns": self.overruns,
            "faults": self.faults,
            "pending": {"schedule": pending_coil, "controllers": pending_controllers},
            "telemetry": telemetry_counts(self.bus.stats(), self._outbox.drops()),
            "archive": self._outbox.archives.state(),
            "last_error": self.last_error,
            **coil_state(snap),
        }
