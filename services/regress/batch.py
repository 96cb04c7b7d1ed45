"""Running the cases of a suite on an executor: controller designs first, figures as scenarios complete.

Every distinct controller design the cases need is one task (the slow PID tunings first); a case is
submitted as soon as all its designs are in the cache, so the workers never tune the same PID twice and
the cores stay busy while a long tuning runs. When the last case of a scenario is back, its figure is
drawn on a worker too. Results come back in case order whatever the executor.
"""

import time
from collections.abc import Callable
from dataclasses import dataclass

from millsim.control.base import is_plant_wide
from millsim.control.pid import PID_SCHEMES
from millsim.control.plantwide import criterion_of
from millsim.runner import scenario_options
from millsim.schedule import schedule_hash, to_params
from services.regress.results import CaseResult, DesignOutcome
from services.regress.suite import Case
from services.regress.worker import (
    DesignTask,
    PlotTask,
    crash_reason,
    design_task,
    plot_task,
    run_case,
)

# (phase "synthesis", "runs" or "plots", finished count, total, what finished)
Progress = Callable[[str, int, int, str], None]


@dataclass(frozen=True)
class BatchRun:
    results: list[CaseResult]
    designs: list[DesignOutcome]
    figures: dict[str, bytes]
    figure_errors: dict[str, str]
    wall_s: float
    executor: str


def design_tasks(case: Case) -> dict[tuple, DesignTask]:
    """The designs a case's run starts with, keyed by what makes them distinct (as the design cache does): one
    per looper, and one for all the loopers of a plant-wide design (its criterion, with or without the cascade)."""
    scenario = case.scenario
    options = scenario_options(scenario, case.options)  # what run_scenario designs with: its design section too
    tasks = {}
    for schedule in (case.schedule, *case.coil_schedules.values()):
        numbers = [scenario.looper] if scenario.looper is not None else to_params(schedule).looper_numbers
        for n in numbers:
            name = case.controller_set.for_looper(n)
            which = ("plant", criterion_of([name]), scenario.speed_cascade) if is_plant_wide(name) else (n, name)
            key = (schedule_hash(schedule), scenario.looper, *which, options)
            tasks.setdefault(key, DesignTask(scenario, schedule, n, name, options))
    return tasks


def run_batch(cases: list[Case], executor, progress: Progress | None = None, figures: bool = True) -> BatchRun:
    t0 = time.perf_counter()
    batch = _Batch(cases, executor, progress or (lambda *a: None), figures)
    batch.run()
    return BatchRun(
        batch.results,
        batch.designs_done,
        batch.figures,
        batch.figure_errors,
        time.perf_counter() - t0,
        executor.describe(),
    )


class _Batch:
    """The bookkeeping of one batch: what is pending on the executor and what each case still waits for."""

    def __init__(self, cases: list[Case], executor, note: Progress, figures: bool):
        self.cases, self.executor, self.note, self.want_figures = cases, executor, note, figures
        needs = [design_tasks(c) for c in cases]
        self.designs = {k: t for n in needs for k, t in n.items()}
        self.waiting = [set(n) for n in needs]
        self.results: list[CaseResult | None] = [None] * len(cases)
        self.designs_done: list[DesignOutcome] = []
        self.figures: dict[str, bytes] = {}
        self.figure_errors: dict[str, str] = {}
        self.plots_done = 0
        self.left_in_scenario: dict[str, int] = {}
        for c in cases:
            self.left_in_scenario[c.scenario_name] = self.left_in_scenario.get(c.scenario_name, 0) + 1
        self.pending = {}

    def run(self) -> None:
        for key, task in sorted(self.designs.items(), key=lambda kv: kv[1].controller not in PID_SCHEMES):
            self.pending[self.executor.submit(design_task, task)] = ("design", key)
        self._submit_ready(None)
        while self.pending:
            for future in self.executor.wait_any(self.pending):
                kind, ref = self.pending.pop(future)
                {"design": self._on_design, "case": self._on_case, "plot": self._on_plot}[kind](future, ref)

    def _on_design(self, future, key) -> None:
        self.designs_done.append(_design_outcome(future, self.designs[key]))
        d = self.designs_done[-1]
        self.note(
            "synthesis",
            len(self.designs_done),
            len(self.designs),
            f"{d.controller} looper {d.number} ({d.schedule_name})",
        )
        self._submit_ready(key)

    def _submit_ready(self, finished) -> None:
        """Submit the cases whose last missing design is ``finished`` (None: cases that need none), longest first."""
        ready = []
        for i, missing in enumerate(self.waiting):
            if finished is not None and finished in missing:
                missing.discard(finished)
                if not missing:
                    ready.append(i)
            elif finished is None and not missing:
                ready.append(i)
        for i in sorted(ready, key=lambda i: -_cost(self.cases[i])):
            self.pending[self.executor.submit(run_case, self.cases[i])] = ("case", i)

    def _on_case(self, future, i: int) -> None:
        case = self.cases[i]
        self.results[i] = _case_result(future, case)
        self.note("runs", sum(r is not None for r in self.results), len(self.cases), f"{case.scenario_name} {case.key}")
        self.left_in_scenario[case.scenario_name] -= 1
        if self.want_figures and self.left_in_scenario[case.scenario_name] == 0:
            traced = [
                r
                for c, r in zip(self.cases, self.results)
                if c.scenario_name == case.scenario_name and r.traces is not None
            ]
            if traced:
                task = PlotTask(case.scenario_name, traced, [e.time_s for e in case.scenario.events])
                self.pending[self.executor.submit(plot_task, task)] = ("plot", case.scenario_name)
            else:
                self._on_plot(None, case.scenario_name)

    def _on_plot(self, future, name: str) -> None:
        try:
            png = future.result() if future is not None else None
            if png:
                self.figures[name] = png
        except Exception as exc:  # noqa: BLE001 - a lost figure must not lose the results: the report says why it is missing
            self.figure_errors[name] = crash_reason(exc)
        self.plots_done += 1
        self.note("plots", self.plots_done, len(self.left_in_scenario), name)


def _cost(case: Case) -> float:
    """Rough run time, to start the long runs first."""
    n = 1 if case.scenario.looper is not None else len(case.schedule.loopers)
    return case.scenario.duration_s / case.scenario.control_period_s * n


def _design_outcome(future, task: DesignTask) -> DesignOutcome:
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - a lost worker: the cases redesign (or fail) on their own
        return DesignOutcome(task.number, task.controller, task.schedule.name, 0.0, crash_reason(exc))


def _case_result(future, case: Case) -> CaseResult:
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - the worker died (killed, out of memory): the case fails with that reason
        return CaseResult(
            case.scenario_name,
            case.key,
            case.controller_set.label,
            case.seed,
            "crashed",
            f"worker lost: {crash_reason(exc)}",
            None,
            None,
            0.0,
            "",
        )
