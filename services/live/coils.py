"""Coils: what a coil change asks for (``CoilPlan``), its trim and controllers (``CoilDesign``, designed in
the ``DesignPool``'s process), and a coil on the mill (``Coil``)."""

from __future__ import annotations

import concurrent.futures as cf
import logging
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from millsim.control.base import LooperController, is_plant_wide
from millsim.errors import MillsimError
from millsim.params import MillParams
from millsim.runner import check_controller_names, design_looper, design_loopers
from millsim.scenario import ControllerSet
from millsim.schedule import Schedule, to_params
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
    controller: str
    loopers: dict[int, str] = field(default_factory=dict)  # overrides of ``controller`` by looper number

    def controller_for(self, number: int) -> str:
        return self.loopers.get(number, self.controller)

    def controller_set(self) -> ControllerSet:
        return ControllerSet(label=self.controller, default=self.controller, loopers=self.loopers)


@dataclass(frozen=True)
class CoilDesign:
    """A plan with its trimmed SI parameters and one synthesised controller per looper."""

    plan: CoilPlan
    params: MillParams
    controllers: tuple[LooperController, ...]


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
    p = to_params(plan.schedule)  # 0.2 ms, and it cannot fail: the stored schedule passed the same trim
    for number in plan.loopers:
        p.looper_index(number, "loopers")
    check_controller_names([plan.controller_for(n) for n in p.looper_numbers])


def design_coil(plan: CoilPlan, on_looper: Callable[[int, LooperController, float], None] | None = None) -> CoilDesign:
    """Trim the schedule and synthesise every looper's controller, the plant-wide ones together (runs in the
    design process); ``on_looper(number, controller, seconds)`` hears of each one as it is done (of every
    looper at once when they are designed together)."""
    p = to_params(plan.schedule)
    controller_set = plan.controller_set()
    if any(is_plant_wide(controller_set.for_looper(n)) for n in p.looper_numbers):
        started = time.perf_counter()
        controllers = design_loopers(p, controller_set)
        for n, controller in zip(p.looper_numbers, controllers):
            if on_looper is not None:
                on_looper(n, controller, time.perf_counter() - started)
        return CoilDesign(plan, p, tuple(controllers))
    designed = []
    for n in p.looper_numbers:
        started = time.perf_counter()
        designed.append(design_looper(p, n, plan.controller_for(n)))
        if on_looper is not None:
            on_looper(n, designed[-1], time.perf_counter() - started)
    return CoilDesign(plan, p, tuple(designed))


# The design process's niceness: a plant-wide design keeps a core busy for seconds, and on a machine of two
# cores the pacing thread must win that core whenever it wants it (benchmarks/plant_design.py measures both).
DESIGN_NICENESS = 10


def _warm_up(niceness: int = 0) -> None:
    """The design process's initializer (signals and parent death are ``services.procs``'s); unpickling it
    imports this module, and with it the synthesis stack."""
    if niceness:
        os.nice(niceness)


class DesignPool:
    """One design process (spawned, so no thread of the server is forked), below the server's priority by
    ``niceness``; replaced if it dies or is killed."""

    def __init__(self, max_workers: int = 1, niceness: int = DESIGN_NICENESS):
        self._max_workers, self._niceness = max_workers, niceness
        self._lock = threading.Lock()
        self._executor = self._new()

    def _new(self) -> cf.ProcessPoolExecutor:
        executor = spawn_pool(self._max_workers, initializer=_warm_up, initargs=(self._niceness,))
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
