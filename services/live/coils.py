"""Coils: what a coil change asks for (``CoilPlan``), its trim and controllers (``CoilDesign``, designed in
the ``DesignPool``'s process), and a coil on the mill (``Coil``)."""

from __future__ import annotations

import concurrent.futures as cf
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

from millsim.control.base import LooperController, check_controller_name
from millsim.errors import MillsimError
from millsim.params import MillParams
from millsim.runner import design_looper
from millsim.schedule import Schedule, to_params
from millsim.sim.engine import Simulation
from services.procs import spawn_pool, stop_pool
from services.telemetry import TelemetryKeys

_log = logging.getLogger(__name__)


class MillBusy(MillsimError):
    """The live mill cannot take this command now (not rolling yet, or the same change is synthesizing)."""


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

    def simulation(self, period_s: float, record_every: int = 1) -> Simulation:
        """A fresh simulation of this coil from its trim."""
        return Simulation(self.params, list(self.controllers), period_s=period_s, record_every=record_every)


@dataclass
class Coil:
    """A coil on the mill: its number, design and the telemetry keys of its layout."""

    number: int
    design: CoilDesign
    started_utc: str
    tkeys: TelemetryKeys
    next_sample: int = 0  # index of the telemetry sample the telemetry thread expects next


def check_plan(plan: CoilPlan) -> None:
    """Refuse, before any synthesis, controller names or looper numbers the plan's mill cannot take."""
    check_controller_name(plan.controller)
    p = to_params(plan.schedule)  # 0.2 ms, and it cannot fail: the stored schedule passed the same trim
    for number, name in plan.loopers.items():
        p.looper_index(number, "loopers")
        check_controller_name(name)


def design_coil(plan: CoilPlan) -> CoilDesign:
    """Trim the schedule and synthesise every looper's controller (runs in the design process)."""
    p = to_params(plan.schedule)
    controllers = tuple(design_looper(p, n, plan.controller_for(n)) for n in p.looper_numbers)
    return CoilDesign(plan, p, controllers)


def _warm_up() -> None:
    """Unpickling this in the design process imports this module, and with it the synthesis stack."""


class DesignPool:
    """One design process (spawned, so no thread of the server is forked); replaced if it dies or is killed."""

    def __init__(self, max_workers: int = 1):
        self._max_workers = max_workers
        self._lock = threading.Lock()
        self._executor = self._new()

    def _new(self) -> cf.ProcessPoolExecutor:
        executor = spawn_pool(self._max_workers)
        self.warm = executor.submit(_warm_up)  # import the synthesis stack now, not at the first coil change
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

    def restart(self) -> None:
        """Kill the design process and what it was designing (its futures fail), and start a fresh one."""
        with self._lock:
            old, self._executor = self._executor, self._new()
        stop_pool(old)

    def shutdown(self) -> None:
        """Kill the design process: a stopping server never waits for a synthesis."""
        with self._lock:
            stop_pool(self._executor)


def failure_reason(exc: BaseException) -> str:
    """Why a design in the design process failed, in one line for an ``input_refused`` event."""
    if isinstance(exc, MillsimError):
        return str(exc)
    if isinstance(exc, cf.CancelledError):
        return "cancelled (the server is stopping)"
    if isinstance(exc, cf.process.BrokenProcessPool):
        return "cancelled (its design process was stopped)"
    return f"{type(exc).__name__}: {exc}"
