"""Running the cases of a suite on an executor: controller designs first, then the cases in batches, figures as
scenarios complete.

Each distinct PID tuning the cases need is one task (they come first: on an empty cache they are the slow
ones), and the other designs of a mill one task together. Cases that share
a mill (the same schedule, looper, options, control period, substeps and recording: the seeds of a scenario
under every controller set, and the scenarios of one schedule) run together on one ``BatchSimulation``, up to
``MAX_BATCH_CASES`` at a time (``worker.run_cases``, ``millsim.batch_runner.fold_together``), each with its own
controllers, disturbances and events and the result it has alone; a case that changes coil runs alone. A batch is
ready once all its designs are in the cache, and the longest ready batch is submitted whenever a worker is about to
free up, so the workers never tune the same PID twice, the cores stay busy while a long tuning runs, and the workers
finish together. When the last case of a scenario is back, its figure is drawn here
(``svg``: milliseconds), while the workers run on. Results come back in case order whatever the executor.
"""

import time
from collections.abc import Callable
from dataclasses import dataclass

from millsim.control.base import is_plant_wide
from millsim.control.pid import PID_SCHEMES
from millsim.control.plantwide import criterion_of
from millsim.runner import scenario_options
from millsim.schedule import Schedule, hashed_once, schedule_hash, to_params
from services.regress.results import CaseResult, DesignOutcome
from services.regress.suite import Case
from services.regress.svg import scenario_figure_svg
from services.regress.worker import DesignTask, crash_reason, design_tasks_of, run_cases

# (phase "synthesis", "runs" or "plots", finished count, total, what finished)
Progress = Callable[[str, int, int, str], None]


@dataclass(frozen=True)
class BatchRun:
    results: list[CaseResult]
    designs: list[DesignOutcome]
    figures: dict[str, str]  # SVG by scenario
    figure_errors: dict[str, str]
    wall_s: float
    executor: str


def design_tasks(case: Case, digest: Callable[[Schedule], str] = schedule_hash) -> dict[tuple, DesignTask]:
    """The designs a case's run starts with, keyed by what makes them distinct (as the design cache does): one
    per looper, and one for all the loopers of a plant-wide design (its criterion, with or without the cascade);
    a schedule is named by its ``digest``."""
    scenario = case.scenario
    options = scenario_options(scenario, case.options)  # what run_scenario designs with: its design section too
    tasks = {}
    for schedule in (case.schedule, *case.coil_schedules.values()):
        numbers = [scenario.looper] if scenario.looper is not None else to_params(schedule).looper_numbers
        hashed = digest(schedule)
        for n in numbers:
            name = case.controller_set.for_looper(n)
            which = ("plant", criterion_of([name]), scenario.speed_cascade) if is_plant_wide(name) else (n, name)
            key = (hashed, scenario.looper, *which, options)
            tasks.setdefault(key, DesignTask(scenario, schedule, n, name, options))
    return tasks


def _design_needs(cases: list[Case]) -> list[dict[tuple, DesignTask]]:
    """``design_tasks`` of each case, found once for the seeds of a scenario under one controller set (they need the
    same designs): finding them trims the mill, and the suite's 272 cases took a tenth of a second of this process
    while the pool's workers were starting."""
    found: dict[tuple, dict[tuple, DesignTask]] = {}
    digest = hashed_once()  # the scenarios of a schedule share its object (suite.ScheduleFiles)
    needs = []
    for c in cases:
        same = (id(c.scenario), id(c.schedule), c.controller_set.model_dump_json(), c.options)
        if same not in found:
            found[same] = design_tasks(c, digest)
        needs.append(found[same])
    return needs


# A batch holds at most this many cases: the cases of a mill under every controller set are a few hundred
# (the paper's looper: 16 seeds of two scenarios under five controllers), and the pool's workers share them out
# by batch, so a handful of batches per mill keeps both cores busy to the end.
MAX_BATCH_CASES = 48


def batch_key(case: Case, digest: Callable[[Schedule], str] = schedule_hash) -> tuple | None:
    """What a case must share with others to run in their batch (None: it runs alone, a coil change): the mill
    (its schedule's ``digest``) and the engine's settings. Controller sets may differ: each member has its own
    controllers, and the cases of one scenario and seed under different controllers then share their disturbances
    (``batch_runner._stacked``)."""
    s = case.scenario
    if s.coil_change_schedules():
        return None
    engine = (s.control_period_s, s.substeps, s.record_every)
    return (digest(case.schedule), s.looper, case.options, *engine)


def case_batches(cases: list[Case]) -> list[list[int]]:
    """The cases' indices grouped by ``batch_key`` (each coil change alone), in order of first appearance, cut
    into batches of at most ``MAX_BATCH_CASES`` that keep the cases of one scenario and seed together."""
    digest = hashed_once()  # the suite's cases share a handful of schedule objects (suite.ScheduleFiles)
    groups: dict = {}
    for i, case in enumerate(cases):
        key = batch_key(case, digest)
        groups.setdefault(("alone", i) if key is None else key, []).append(i)
    return [batch for group in groups.values() for batch in _cut(cases, group)]


def _cut(cases: list[Case], group: list[int]) -> list[list[int]]:
    by_noise: dict[tuple, list[int]] = {}
    for i in group:
        by_noise.setdefault((cases[i].scenario_name, cases[i].seed), []).append(i)
    batches: list[list[int]] = [[]]
    for same in by_noise.values():
        if batches[-1] and len(batches[-1]) + len(same) > MAX_BATCH_CASES:
            batches.append([])
        batches[-1].extend(same)
    return batches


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
    """The bookkeeping of one suite run: what is pending on the executor and what each batch still waits for."""

    def __init__(self, cases: list[Case], executor, note: Progress, figures: bool):
        self.cases, self.executor, self.note, self.want_figures = cases, executor, note, figures
        self.batches = case_batches(cases)
        self.costs = [sum(_cost(cases[i]) for i in b) for b in self.batches]
        needs = _design_needs(cases)
        self.designs = {k: t for n in needs for k, t in n.items()}
        self.waiting = [set().union(*(needs[i] for i in b)) for b in self.batches]
        self.results: list[CaseResult | None] = [None] * len(cases)
        self.designs_done: list[DesignOutcome] = []
        self.figures: dict[str, str] = {}
        self.figure_errors: dict[str, str] = {}
        self.plots_done = 0
        self.runs_done = 0
        self.left_in_scenario: dict[str, int] = {}
        for c in cases:
            self.left_in_scenario[c.scenario_name] = self.left_in_scenario.get(c.scenario_name, 0) + 1
        self.pending = {}
        self.ready: list[int] = []  # batches whose designs are all in the cache, not yet submitted
        # a task for each worker and one queued behind them: a worker that finishes never waits for this process
        self.in_flight = max(1, executor.workers) + 1

    def run(self) -> None:
        for keys in _design_groups(self.designs):
            self.pending[self.executor.submit(design_tasks_of, [self.designs[k] for k in keys])] = ("design", keys)
        self._mark_ready(None)
        self._submit_ready()
        while self.pending:
            for future in self.executor.wait_any(self.pending):
                kind, ref = self.pending.pop(future)
                {"design": self._on_designs, "batch": self._on_batch}[kind](future, ref)
            self._submit_ready()

    def _on_designs(self, future, keys: list[tuple]) -> None:
        for key, d in zip(keys, _design_outcomes(future, [self.designs[k] for k in keys])):
            self.designs_done.append(d)
            self.note(
                "synthesis",
                len(self.designs_done),
                len(self.designs),
                f"{d.controller} looper {d.number} ({d.schedule_name})",
            )
            self._mark_ready(key)

    def _mark_ready(self, finished) -> None:
        """Note the batches whose last missing design is ``finished`` (None: those that need none) as ready."""
        for g, missing in enumerate(self.waiting):
            if finished is not None and finished in missing:
                missing.discard(finished)
                if not missing:
                    self.ready.append(g)
            elif finished is None and not missing:
                self.ready.append(g)

    def _submit_ready(self) -> None:
        """Submit ready batches, the longest first, while fewer than ``in_flight`` tasks are out. Held here rather
        than queued on the executor, the longest batch ready when a worker frees up goes next: queued as their
        designs came back, the longest ones went last and one worker ran on alone at the end."""
        self.ready.sort(key=self.costs.__getitem__)
        while self.ready and len(self.pending) < self.in_flight:
            g = self.ready.pop()
            task = [self.cases[i] for i in self.batches[g]]
            self.pending[self.executor.submit(run_cases, task)] = ("batch", g)

    def _on_batch(self, future, g: int) -> None:
        indices = self.batches[g]
        results = _batch_results(future, [self.cases[i] for i in indices])
        for i, result in zip(indices, results):
            case = self.cases[i]
            self.results[i] = result
            self.runs_done += 1
            self.note("runs", self.runs_done, len(self.cases), f"{case.scenario_name} {case.key}")
            self.left_in_scenario[case.scenario_name] -= 1
            if self.want_figures and self.left_in_scenario[case.scenario_name] == 0:
                self._draw(case)

    def _draw(self, case: Case) -> None:
        name = case.scenario_name
        traced = [r for c, r in zip(self.cases, self.results) if c.scenario_name == name and r.traces is not None]
        try:
            svg = scenario_figure_svg(traced, [e.time_s for e in case.scenario.events])
            if svg:
                self.figures[name] = svg
        except Exception as exc:  # noqa: BLE001 - a lost figure must not lose the results: the report says why it is missing
            self.figure_errors[name] = crash_reason(exc)
        self.plots_done += 1
        self.note("plots", self.plots_done, len(self.left_in_scenario), name)


def _cost(case: Case) -> float:
    """Rough run time, to start the long runs first."""
    n = 1 if case.scenario.looper is not None else len(case.schedule.loopers)
    return case.scenario.duration_s / case.scenario.control_period_s * n


def _design_groups(designs: dict[tuple, DesignTask]) -> list[list[tuple]]:
    """The designs' keys as tasks: each PID tuning alone and first (they are the slow ones on an empty cache), the
    other designs of a mill together. On a warm cache a design is a millisecond's look-up, and a task of its own
    cost as much again in passing it to a worker and back: 110 of them held the batches up for a quarter second."""
    pid = [[k] for k, t in designs.items() if t.controller in PID_SCHEMES]
    by_mill: dict[tuple, list[tuple]] = {}
    for k, t in designs.items():
        if t.controller not in PID_SCHEMES:
            by_mill.setdefault(k[:2], []).append(k)  # the schedule's hash and the scenario's looper
    return pid + list(by_mill.values())


def _design_outcomes(future, tasks: list[DesignTask]) -> list[DesignOutcome]:
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - a lost worker: the cases redesign (or fail) on their own
        return [DesignOutcome(t.number, t.controller, t.schedule.name, 0.0, crash_reason(exc)) for t in tasks]


def _batch_results(future, cases: list[Case]) -> list[CaseResult]:
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - the worker died (killed, out of memory): its cases fail with that reason
        reason = f"worker lost: {crash_reason(exc)}"
        return [
            CaseResult(c.scenario_name, c.key, c.controller_set.label, c.seed, "crashed", reason, None, None, 0.0, "")
            for c in cases
        ]
