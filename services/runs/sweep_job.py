"""A robustness sweep as a job of the run queue: validated before it is queued, run in a run worker process (its
groups one after the other, progress after each), its report written beside the run archives.

The queue keeps sweeps in the same bounded queue, records and pool as runs (``RunRecord.kind`` says which),
so a sweep is refused, queued, recovered after a restart and cancelled as a run is.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from millsim.errors import MillsimError, ScenarioError
from millsim.schedule import parse_schedule
from millsim.sweep.plan import SweepPlan
from services.runs.spec import RunOutcome


@dataclass(frozen=True)
class SweepSpec:
    """What a run worker needs for one sweep."""

    run_id: str
    slot: int
    plan: SweepPlan
    report_dir: str


@dataclass(frozen=True)
class PreparedSweep:
    """A validated sweep request: its plan (every corner checked) and the definition and schedule it came from."""

    plan: SweepPlan
    definition: dict
    schedule_document: dict
    schedule_id: str

    kind = "sweep"

    @property
    def name(self) -> str:
        return self.plan.name

    def request(self) -> dict:
        return {"definition": self.definition, "schedule_document": self.schedule_document, "schedule_id": self.schedule_id}

    @classmethod
    def from_request(cls, req: dict) -> PreparedSweep:
        """The sweep again from its stored ``request()`` (after a restart)."""
        from services.sweep.load import plan_from_request

        schedule = parse_schedule(req["schedule_document"])
        plan, definition = plan_from_request(req["definition"], {}, None, lambda _ref: (schedule, None, None))
        return cls(plan, definition, req["schedule_document"], req["schedule_id"])

    def job(self, run_id: str, slot: int, mill: str, output: Path):
        """What a run worker executes for this sweep, writing its report into ``output``: (function, argument)."""
        return execute_sweep, SweepSpec(run_id, slot, self.plan, str(output))

    @staticmethod
    def output(directory: Path, run_id: str) -> Path:
        return directory / f"{run_id}.sweep"


def prepare_sweep(
    sweep, overrides: dict, schedule_ref: str | None, resolve_schedule, max_sweep_sim_s: float
) -> PreparedSweep:
    """Validate a ``POST /sweeps`` body (a shipped sweep by name, or one inline on a shipped scenario), refusing
    one whose members would simulate more than ``max_sweep_sim_s`` member-seconds in all."""
    from services.sweep.load import plan_from_request

    found = {}

    def resolve(ref: str):
        found["schedule"] = resolve_schedule(ref)
        return found["schedule"]

    plan, definition = plan_from_request(sweep, overrides, schedule_ref, resolve)
    total_s = plan.samples * len(plan.controllers) * plan.scenario.duration_s
    if total_s > max_sweep_sim_s:
        raise ScenarioError(
            f"samples: {plan.samples} members x {len(plan.controllers)} controllers x {plan.scenario.duration_s:g} s "
            f"= {total_s:g} s of simulated time, above the limit of {max_sweep_sim_s:g} s per sweep"
        )
    _, document, schedule_id = found["schedule"]
    return PreparedSweep(plan, definition, document, schedule_id)


def execute_sweep(spec: SweepSpec) -> RunOutcome:
    """Run the sweep here, group after group, and write its report; the summary is the record's ``kpis``."""
    from services.regress.executors import InProcess
    from services.runs.worker import RunCancelled, finite_or_none, report_progress
    from services.sweep.report import summary_of, write_report
    from services.sweep.run import run_sweep

    started = time.perf_counter()
    try:
        report_progress(spec, 0.0)
        run = run_sweep(spec.plan, InProcess(), lambda fraction: report_progress(spec, fraction))
        summary = finite_or_none(summary_of(run))
        write_report(Path(spec.report_dir), run, summary)
        return RunOutcome("done", "", summary, {}, time.perf_counter() - started)
    except RunCancelled:
        return RunOutcome("cancelled", "cancelled while running")
    except MillsimError as exc:
        return RunOutcome("failed", str(exc))
