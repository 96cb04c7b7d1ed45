"""``LiveMill``: the pacing thread that advances one ``Simulation`` against the wall clock, and the commands
(coil changes, setpoints, controller switches) it applies between blocks."""

from __future__ import annotations

import concurrent.futures as cf
import logging
import queue
import threading
import time
from dataclasses import replace

import numpy as np

from millsim.control.base import LooperController, check_controller_name
from millsim.errors import MillsimError, SetpointError
from millsim.sim import kernel
from millsim.sim.engine import STATUS_NAMES, Simulation
from millsim.units import DEG, MPA
from services.live.coil_change import CoilChanges
from services.live.coils import Coil, CoilDesign, CoilPlan, DesignPool, MillBusy, check_plan
from services.live.config import LiveConfig
from services.live.faults import FaultGuard, FaultReport, give_up
from services.live.outbox import Outbox, Publisher, Taps
from services.live.pacing import LagStats
from services.live.state import SetpointApplied, Snapshot, mill_state, telemetry_counts
from services.live.switches import ControllerSwitches
from services.telemetry import TelemetryKeys, stand_numbers
from services.timestamps import utc_now

_log = logging.getLogger(__name__)

RESYNC_LAG_S = 0.5  # further behind than this, the mill re-anchors to the wall clock instead of racing
__all__ = ["LiveMill", "MillBusy", "SetpointApplied"]


class LiveMill:
    """A mill rolling in real time; see ``services.live`` for who does what."""

    def __init__(self, config: LiveConfig, bus: Publisher, designer: DesignPool | cf.Executor, taps: Taps = ()):
        self.config = config
        self.bus = bus
        self._designer = designer
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        # taps: the console, Foxglove
        self._outbox = Outbox(config, bus, on_error=lambda message: setattr(self, "last_error", message), taps=taps)
        self._stopping = threading.Event()
        # the snapshot, the pending work and the fault report, read together by request threads (state)
        self._lock = threading.Lock()
        self._sim: Simulation | None = None  # the pacing thread's alone; None before the first coil, or holding
        self._coil: Coil | None = None
        self._snapshot: Snapshot | None = None
        self._changes = CoilChanges(
            designer, self._lock, config.coil_design_timeout_s, self.install_coil, self._coil_refused
        )
        self._switches = ControllerSwitches(designer, self._lock, self._switch_designed, self._switch_refused)
        self._guard = FaultGuard(config.fault_limit, config.fault_window_s)
        self._fault: FaultReport | None = None
        self._last_good: CoilDesign | None = None  # the coil rolling before the one now, as it was left
        self._seq: dict[str, int] = {}
        self._coils = 0
        self._origin = 0.0
        self._zeros = np.zeros((0, 0))
        self.lag = LagStats(config.lag_window)
        self.overruns = 0
        self.faults = 0
        self.records_given_back = self.records_kept = 0  # blocks whose records the engine may write again, or not
        self.last_error: str | None = None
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

    # --- coils -----------------------------------------------------------------------------------------

    def request_coil(self, plan: CoilPlan) -> dict:
        """Start trimming and synthesising a new coil off the real-time loop; the mill switches when ready."""
        check_plan(plan)
        return self._changes.request(plan)

    def cancel_coil(self) -> dict | None:
        """Cancel the coil change that is synthesizing (its design process is killed); None if there is none."""
        return self._changes.cancel()

    def _coil_refused(self, plan: CoilPlan, reason: str) -> None:
        self.last_error = f"schedule {plan.schedule.name}: {reason}"
        self._event(
            "input_refused", f"coil change to {plan.schedule.name} refused: {reason}", schedule_id=plan.schedule_id
        )

    def install_coil(self, design: CoilDesign, token: int | None = None) -> None:
        """Queue a designed coil; the pacing thread swaps it in between two blocks (if coil change ``token``
        still stands: it may have been cancelled meanwhile)."""
        if self._stopping.is_set():
            return
        sim = self._fresh_sim(design)
        if not self._kernel_warm:  # the first advance loads (or compiles) the kernel: not on the real-time loop
            self._fresh_sim(design).advance(np.zeros((1, sim.layout.n_disturbances)))
            self._kernel_warm = True
        self._commands.put(lambda: self._install(sim, design, token))

    def _fresh_sim(self, design: CoilDesign) -> Simulation:
        return self.config.simulation(design.params, design.controllers)

    def _install(self, sim: Simulation, design: CoilDesign, token: int | None) -> None:
        leaving = self._design_now()
        if self._swap_coil(sim, design, token, clear_fault=True) and leaving is not None:
            self._last_good = leaving

    def _design_now(self) -> CoilDesign | None:
        """The design of the coil rolling now, with the setpoints and controllers it has now."""
        if self._sim is None or self._coil is None:
            return None
        return replace(self._coil.design, params=self._sim.params, controllers=tuple(self._sim.controllers))

    def _swap_coil(self, sim: Simulation, design: CoilDesign, token: int | None = None, clear_fault=False) -> bool:
        """Roll ``sim`` as the next coil; False (and nothing changes) if coil change ``token`` was cancelled."""
        p = design.params
        coil = Coil(
            self._coils + 1,
            design,
            utc_now("seconds"),
            TelemetryKeys(self.config.mill, p.looper_numbers, stand_numbers(p), self._seq),
        )
        with self._lock:  # the snapshot and the pending work change together: state() is one moment
            if token is not None and not self._changes.finish(token):
                return False
            if clear_fault:
                self._fault = None
            self._coils += 1
            self._sim, self._coil = sim, coil
            self._switches.clear_locked()
            self._snapshot = Snapshot.of(sim, coil)
        self._zeros = np.zeros((self.config.periods_per_block, sim.layout.n_disturbances))
        self._origin = time.perf_counter()
        self._event(
            "schedule_loaded",
            f"coil {coil.number}: schedule {design.plan.schedule.name}",
            schedule_id=design.plan.schedule_id,
            coil=coil.number,
            controllers={str(n): c.name for n, c in zip(p.looper_numbers, design.controllers)},
        )
        return True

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
            if sim is None:
                raise MillBusy(_HOLDING)
            sim.set_setpoint(
                number, None if theta_deg is None else theta_deg * DEG, None if sigma_mpa is None else sigma_mpa * MPA
            )
        except MillsimError as exc:  # the event says why in words: a raw value (inf, say) may not encode
            future.set_exception(exc)
            self._event("input_refused", str(exc), looper=number, source=source)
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

    def on_bus_setpoint(self, number: int | None, payload: dict | None, error: str | None) -> None:
        """``ZenohBus.on_setpoint`` callback: the same path as REST; refusals go out on ``events``."""
        if error is not None or number is None:
            detail = error if number is None else f"looper {number}: {error}"
            self._event("input_refused", detail or "setpoint refused", looper=number, source="zenoh")
            return
        self.request_setpoint(number, payload.get("theta_deg"), payload.get("sigma_mpa"), source="zenoh")

    def request_controller(self, number: int, name: str, source: str = "rest") -> dict:
        """Synthesise controller ``name`` for looper ``number`` off the loop; switch bumplessly when ready."""
        check_controller_name(name)
        snap = self._require_snapshot()
        snap.params.looper_index(number)
        if self._sim is None:
            raise MillBusy(_HOLDING)
        return self._switches.request(snap, number, name, source)

    def _switch_designed(self, coil: Coil, number: int, controller: LooperController, source: str) -> None:
        self._commands.put(lambda: self._switch(coil, number, controller, source))

    def _switch_refused(self, number: int, detail: str, source: str) -> None:
        self._event("input_refused", detail, looper=number, source=source)

    def _switch(self, coil: Coil, number: int, controller: LooperController, source: str) -> None:
        with self._lock:
            self._switches.clear_locked(number)
        if coil is not self._coil or self._sim is None:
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
        """Restart a diverged plant from its trim as a new coil, until its schedule has faulted too often."""
        self.faults += 1
        coil = self._coil
        plan = coil.design.plan
        faults = self._guard.record(plan.schedule_id, time.monotonic())
        status = STATUS_NAMES[sim.status]
        reason = f"plant {status} at t = {sim.t_s:.3f} s"
        design = self._design_now()
        if not self._guard.exhausted(faults):
            self.last_error = f"coil {coil.number}: {reason}; restarted from the trim as a new coil"
            self._event("fault", self.last_error, status=status, faults=faults)
            self._swap_coil(self._fresh_sim(design), design)
            return
        report, good = give_up(plan, faults, reason, self._guard.window_s, self._last_good)
        self.last_error = report.describe(coil.number)
        self._event("fault", self.last_error, status=status, faults=faults, action=report.action)
        with self._lock:
            self._fault = report
            if good is None:
                self._sim = self._coil = None  # the pacing thread idles until the next coil change
        if good is not None:
            self._swap_coil(self._fresh_sim(good), good)

    def _take_snapshot(self) -> None:
        snapshot = Snapshot.of(self._sim, self._coil)
        with self._lock:
            self._snapshot = snapshot

    def _event(self, kind: str, detail: str, **fields) -> None:
        """Publish an event of the coil rolling now (from the pacing thread) or of the last snapshot."""
        on_pacer = threading.current_thread() is self._pacer
        snap = self._snapshot
        coil = self._coil if on_pacer else (snap.coil if snap else None)
        t_s = self._sim.t_s if on_pacer and self._sim else (snap.t_s if snap else 0.0)
        self._outbox.offer_event(coil, round(t_s, 9), kind, detail, fields)

    # --- state -----------------------------------------------------------------------------------------

    def state(self) -> dict:
        """JSON-ready state for ``GET /mill/state`` and the Zenoh ``state`` queryable: the snapshot, the
        pending work and the fault report of one moment (they change together, under the lock)."""
        with self._lock:
            snap = self._snapshot
            pending = {
                "schedule": self._changes.pending_locked(),
                "controllers": self._switches.pending_locked(),
            }
            fault = None if self._fault is None else self._fault.public()
            holding = self._sim is None
        return mill_state(
            self.config,
            snap,
            pending,
            fault,
            rolling=self._pacer.is_alive() and snap is not None and not holding,
            stopped=not self._pacer.is_alive(),
            counters={
                "lag_ms": self.lag.summary_ms(),
                "overruns": self.overruns,
                "faults": self.faults,
                "telemetry": telemetry_counts(self.bus.stats(), self._outbox.drops()),
                "archive": self._outbox.archives.state(),
                "last_error": self.last_error,
            },
        )


_HOLDING = "mill: holding after repeated faults; change the coil (PUT /mill/schedule) to roll again"
