"""``millsim regress``: load the suite, run it on the chosen executor, judge it, write the report.

Returns the exit code: 1 when any scenario regressed, has no baseline or failed to run, else 0. With
``--update-baselines`` the current results become the baselines and only runs that failed give 1.
``--report`` may hold ``{date}`` or ``{time}`` (UTC), so a nightly job keeps one report per night.
"""

import argparse
import datetime as dt
import sys
import time
from contextlib import nullcontext
from pathlib import Path

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
)

from millsim.errors import MillsimError
from services.regress.baselines import load_baseline, updated_baseline, write_baseline
from services.regress.batch import run_batch
from services.regress.executors import open_executor
from services.regress.outcome import SuiteOutcome, judge
from services.regress.report import summary_of, write_report
from services.regress.suite import cases_of, load_suite


def regress(args: argparse.Namespace, executor=None) -> int:
    """Run ``millsim regress`` with parsed ``args``; ``executor`` (left open) replaces ``--dask``/``--workers``."""
    started = dt.datetime.now(dt.UTC)
    ismc_rho = getattr(args, "ismc_rho", None)  # a deliberately worsened ISMC, to prove the suite bites
    if ismc_rho is not None and not ismc_rho >= 0:
        raise MillsimError(f"ismc_rho: {ismc_rho} must be >= 0")
    if ismc_rho is not None and args.update_baselines:
        raise MillsimError("update_baselines: refused with --ismc-rho; baselines come from the shipped controllers")
    report_dir = report_path(args.report, started)
    console = Console(stderr=True)
    timing = {}
    t0 = time.perf_counter()
    # the pool's processes start first: they import the worker and load the kernel (most of a second) while this
    # one loads the suite, and a run's engine time is then the engine's alone
    preload = ("services.regress.worker", "millsim.sim.engine:load_kernel")
    with nullcontext(executor) if executor else open_executor(args.dask, args.workers, preload) as runner:
        t_load = time.perf_counter()
        entries = load_suite(args.dirs)
        if not entries:
            raise MillsimError(f"dirs: no scenario files in {', '.join(map(str, args.dirs))}")
        cases = [c for e in entries for c in cases_of(e, ismc_rho)]
        timing["load"] = time.perf_counter() - t_load
        console.print(f"millsim regress: {len(entries)} scenarios, {len(cases)} runs on {runner.describe()}")
        with _ProgressBars(console) as bar:
            batch = run_batch(cases, runner, bar)
    timing["batch"] = batch.wall_s
    timing["engine"] = round(sum(r.engine_s for r in batch.results), 3)  # in the engine's advances, all workers
    baselines_dir = Path(args.baselines)
    outcome = SuiteOutcome(
        judge(entries, batch, baselines_dir),
        batch,
        started.isoformat(timespec="seconds"),
        timing,
        baselines_dir,
        bool(args.update_baselines),
        ismc_rho,
    )
    if args.update_baselines:
        _update_baselines(outcome, baselines_dir)
    timing["total"] = time.perf_counter() - t0
    paths = write_report(report_dir, summary_of(outcome), batch.figures)
    _print_outcome(console, outcome, paths["html"])
    return _exit_code(outcome)


def report_path(template: str, now: dt.datetime) -> Path:
    return Path(template.replace("{date}", now.strftime("%Y-%m-%d")).replace("{time}", now.strftime("%H%M%S")))


def _update_baselines(outcome: SuiteOutcome, baselines_dir: Path) -> None:
    for s in outcome.scenarios:
        if s.entry.error or not s.results:
            continue
        old = None if s.error else load_baseline(baselines_dir, s.name)
        doc = updated_baseline(s.name, s.results, old)
        if doc["cases"]:  # a scenario none of whose runs ever succeeded gets no baseline file
            write_baseline(baselines_dir, doc)
    outcome.notes.append("Runs that failed keep their previous baseline entry; a failed run is never accepted.")


def _exit_code(outcome: SuiteOutcome) -> int:
    if outcome.baselines_updated:
        return 1 if any(s.entry.error or any(not r.ok for r in s.results) for s in outcome.scenarios) else 0
    return 0 if outcome.passed else 1


class _ProgressBars:
    """A rich progress bar per phase (controller synthesis, runs), fed by ``run_batch``."""

    def __init__(self, console: Console):
        self._bar = Progress(
            TextColumn("{task.description:<10}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("{task.fields[last]}"),
            console=console,
            transient=False,
        )
        self._tasks = {}

    def __enter__(self):
        self._bar.__enter__()
        return self

    def __exit__(self, *exc):
        self._bar.__exit__(*exc)

    def __call__(self, phase: str, done: int, total: int, what: str) -> None:
        if phase not in self._tasks:
            self._tasks[phase] = self._bar.add_task(phase, total=total, last="")
        self._bar.update(self._tasks[phase], completed=done, total=total, last=what)


def _print_outcome(console: Console, outcome: SuiteOutcome, html: Path) -> None:
    out = Console(file=sys.stdout, highlight=False, soft_wrap=True)
    for s in outcome.scenarios:
        if s.error:
            out.print(f"[red]ERROR[/red] {s.name}: {s.error}")
        new = [v for v in s.verdicts if v.status == "new"]
        if new:
            out.print(f"[yellow]NEW[/yellow] {s.name}: {len(new)} runs without a baseline")
        for v in s.verdicts:
            if v.status in ("fail", "error"):
                out.print(f"[red]{v.status.upper()}[/red] {s.name} {v.key}: {v.reason}")
    c = outcome.counts()
    if outcome.baselines_updated:
        label = "[red]INCOMPLETE[/red]" if c["runs_error"] + c["scenarios_error"] else "[green]UPDATED[/green]"
        out.print(
            f"{label} baselines in {outcome.baselines_dir}: {c['runs'] - c['runs_error']}/{c['runs']} runs "
            f"accepted in {outcome.timing_s['total']:.1f} s ({outcome.batch.executor}); report: {html}"
        )
        return
    verdict = "[green]PASS[/green]" if outcome.passed else "[red]FAIL[/red]"
    out.print(
        f"{verdict} {c['scenarios_passed']}/{c['scenarios']} scenarios, {c['runs_passed']}/{c['runs']} runs "
        f"passed in {outcome.timing_s['total']:.1f} s ({outcome.batch.executor}); report: {html}"
    )
