"""What runs on a worker (pool process or Dask worker): cases, or one controller design to warm the cache.

``run_cases`` runs cases that share a mill on one batch (``millsim.batch_runner.fold_together``: each run is
the one ``run_scenario`` gives alone, its KPIs and strip break folded as its blocks arrive, its traces taken
from the records only where they are wanted), ``run_case`` one case alone (a coil change), and
both send back only what the report needs: a health verdict, the KPIs of every looper and, for the first seed of
each scenario or a failed run, decimated traces. A crash or a divergence becomes a ``CaseResult`` with its
reason, never an exception, so the rest of the batch completes.
"""

import math
import os
import socket
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from millsim.batch_runner import FoldedRun, RunRequest, TraceSamples, fold_together
from millsim.control.base import ControllerOptions
from millsim.errors import MillsimError
from millsim.health import strip_break_reason, strip_break_tension_pa
from millsim.kpi import run_kpis
from millsim.runner import build_mill, check_events, design_looper, run_scenario, scenario_options
from millsim.scenario import Scenario
from millsim.schedule import Schedule
from millsim.sim.result import SimResult
from millsim.units import DEG, MPA
from services.regress.results import CaseResult, DesignOutcome, Traces

MAX_TRACE_POINTS = 400  # per trace: the report's figures draw at most 300 points


@dataclass(frozen=True)
class DesignTask:
    """One controller design: looper ``number`` of the mill a scenario builds from ``schedule``, with ``options``
    as the case's run designs it (the scenario's ``design`` section applied: ``runner.scenario_options``)."""

    scenario: Scenario
    schedule: Schedule
    number: int
    controller: str
    options: ControllerOptions


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run_case(case) -> CaseResult:
    """Run one ``services.regress.suite.Case`` alone and judge its health."""
    t0 = time.perf_counter()
    try:
        r = run_scenario(
            case.scenario,
            case.schedule,
            case.controller_set,
            case.seed,
            case.options,
            coil_schedules=case.coil_schedules,
        )
        flow_stress_pa = _flow_stress_limits_pa(case)
    except Exception as exc:  # noqa: BLE001 - one crashing scenario must not stop the batch: its reason goes in the report
        return _crashed(case, exc, time.perf_counter() - t0)
    return judged(case, r, time.perf_counter() - t0, flow_stress_pa)


def run_cases(cases: list) -> list[CaseResult]:
    """Run cases that share a mill together on one batch (``batch.batch_key``), each judged as
    ``run_case`` judges it alone; a case whose scenario cannot run on its mill fails alone, with its reason."""
    if len(cases) == 1 or cases[0].coil_schedules:
        return [run_case(c) for c in cases]
    t0 = time.perf_counter()
    results: dict[int, CaseResult] = {}
    runnable = []
    try:  # the batch's one mill: its cases share the schedule and the looper
        mill = build_mill(cases[0].scenario, cases[0].schedule)
    except Exception as exc:  # noqa: BLE001 - as run_case: every case fails with the reason
        return [_crashed(c, exc, 0.0) for c in cases]
    for i, case in enumerate(cases):
        try:
            check_events(case.scenario, mill)
            runnable.append(i)
        except Exception as exc:  # noqa: BLE001 - as run_case: the reason goes in the report
            results[i] = _crashed(case, exc, 0.0)
    requests = [
        RunRequest(c.scenario, c.schedule, c.controller_set, c.seed, c.options) for c in (cases[i] for i in runnable)
    ]
    try:
        together = (
            fold_together(requests, [cases[i].keep_traces for i in runnable], MAX_TRACE_POINTS) if requests else []
        )
    except Exception as exc:  # noqa: BLE001 - a batch that cannot start: every case fails with the reason
        return [results.get(i) or _crashed(c, exc, 0.0) for i, c in enumerate(cases)]
    share = (time.perf_counter() - t0) / max(1, len(requests))  # the batch's wall time, shared by its cases
    for i, run in zip(runnable, together):
        results[i] = judged_folded(cases[i], run, share)
    return [results[i] for i in range(len(cases))]


def judged_folded(case, run: FoldedRun, wall_s: float) -> CaseResult:
    """``judged`` for a run of a batch reduced as it ran: the same verdict, from the engine's status, the strip
    break the fold noticed and the folded KPIs; traces where the report draws them."""
    status, reason, kpis, traces = "crashed", "", None, None
    try:
        status, reason = (run.status, run.message) if run.status != "ok" else ("ok", "")
        if status == "ok" and run.strip_break:
            status, reason = "strip-break", run.strip_break
        if status == "ok":
            kpis = run.kpis
            status, reason = kpi_health(kpis)
        if run.traces is not None and (case.keep_traces or status != "ok"):
            traces = report_traces(run.traces)
    except Exception as exc:  # noqa: BLE001 - as run_case
        reason = crash_reason(exc)
    return _case_result(case, status, reason, kpis if status == "ok" else None, traces, wall_s, run.engine_s)


def judged(case, r: SimResult, wall_s: float, flow_stress_pa: np.ndarray) -> CaseResult:
    """A finished run's verdict: its health (a strip breaks at ``flow_stress_pa``, per looper), the KPIs of a healthy
    one, and traces where the report draws them."""
    status, reason, kpis, traces = "crashed", "", None, None
    try:
        status, reason = run_health(r, flow_stress_pa)
        if status == "ok":
            kpis = run_kpis(r, case.scenario.window_start_s())
            status, reason = kpi_health(kpis)
        traces = decimated_traces(r) if case.keep_traces or status != "ok" else None
    except Exception as exc:  # noqa: BLE001 - as run_case
        reason = crash_reason(exc)
    return _case_result(case, status, reason, kpis if status == "ok" else None, traces, wall_s, r.engine_s)


def _crashed(case, exc: BaseException, wall_s: float) -> CaseResult:
    return _case_result(case, "crashed", crash_reason(exc), None, None, wall_s)


def _case_result(case, status: str, reason: str, kpis, traces, wall_s: float, engine_s: float = 0.0) -> CaseResult:
    """What the parent gets back of a case: its identity, verdict, KPIs and traces, and where it ran."""
    return CaseResult(
        case.scenario_name,
        case.key,
        case.controller_set.label,
        case.seed,
        status,
        reason,
        kpis,
        traces,
        wall_s,
        worker_name(),
        engine_s,
    )


def design_task(task: DesignTask, mills: dict | None = None) -> DesignOutcome:
    """Design one looper controller (for a plant-wide name, every looper's) into the disk cache
    (``MILLSIM_CACHE_DIR``) the case workers read, with the options and the speed cascade their runs design with;
    ``mills`` keeps the mills built so far (``_mill_of``)."""
    t0 = time.perf_counter()
    error = ""
    try:
        scenario = task.scenario
        p = _mill_of(task, {} if mills is None else mills)
        options = scenario_options(scenario, task.options)
        design_looper(p, task.number, task.controller, options, scenario.speed_cascade)
    except Exception as exc:  # noqa: BLE001 - the cases that need this design will fail with the same reason, in the report
        error = crash_reason(exc)
    return DesignOutcome(task.number, task.controller, task.schedule.name, time.perf_counter() - t0, error)


def design_tasks_of(tasks: list[DesignTask]) -> list[DesignOutcome]:
    """``design_task`` of each of ``tasks``, in one task of the executor, each mill built once."""
    mills: dict = {}
    return [design_task(t, mills) for t in tasks]


def _mill_of(task: DesignTask, mills: dict):
    """``build_mill`` of the task's scenario and schedule, once per schedule object and looper in ``mills``: the
    designs of a mill go out in one task, and sharing their schedule, they trimmed it once each, a fifth of the
    time a warm design cache took to find them. A mill is never changed in place."""
    key = (id(task.schedule), task.scenario.looper)
    if key not in mills:
        mills[key] = build_mill(task.scenario, task.schedule)
    return mills[key]


def crash_reason(exc: BaseException) -> str:
    """One line: a MillsimError's own message, otherwise the exception type, message and where it was raised."""
    if isinstance(exc, MillsimError):
        return str(exc)
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {'/'.join(Path(frames[-1].filename).parts[-2:])}:{frames[-1].lineno})" if frames else ""
    message = str(exc).splitlines()[0] if str(exc) else ""
    return f"crashed: {type(exc).__name__}: {message}{where}"


def run_health(r: SimResult, flow_stress_pa: np.ndarray) -> tuple[str, str]:
    """The engine's own status (slack, diverged), then a strip break: a tension at the strip's flow stress."""
    if not r.ok:
        return r.status, r.message
    over = r.sigma_pa >= flow_stress_pa
    if over.any():
        k, j = np.argwhere(over)[0]
        return "strip-break", strip_break_reason(r.looper_numbers[j], r.sigma_pa[k, j], r.t_s[k], flow_stress_pa[j])
    return "ok", ""


def kpi_health(kpis: dict) -> tuple[str, str]:
    for number, row in kpis["loopers"].items():
        for name, value in row.items():
            if value is not None and not math.isfinite(value):
                return "nan", f"KPI {name} of looper {number} is {value}"
    return "ok", ""


def _flow_stress_limits_pa(case) -> np.ndarray:
    """Per looper, the lower flow stress of its two stands, over every coil the run rolls."""
    mills = [build_mill(case.scenario, s) for s in (case.schedule, *case.coil_schedules.values())]
    return np.min([strip_break_tension_pa(p) for p in mills], axis=0)


def decimated_traces(r: SimResult) -> Traces:
    stride = max(1, math.ceil(r.t_s.size / MAX_TRACE_POINTS))
    return report_traces(
        TraceSamples(
            r.t_s[::stride],
            r.theta_rad[::stride],
            r.sigma_pa[::stride],
            r.theta_ref_rad[::stride],
            r.sigma_ref_pa[::stride],
            tuple(r.looper_numbers),
        )
    )


def report_traces(samples: TraceSamples) -> Traces:
    """Samples in the report's units (deg, MPa), as float32: the figures need no more."""
    pick = lambda a, scale: (a / scale).astype(np.float32)
    return Traces(
        samples.t_s.astype(np.float32),
        pick(samples.theta_rad, DEG),
        pick(samples.sigma_pa, MPA),
        pick(samples.theta_ref_rad, DEG),
        pick(samples.sigma_ref_pa, MPA),
        tuple(samples.looper_numbers),
    )
