"""Run requests, validated before they are queued: a scenario by name or inline, its schedule and the coils
it changes to, refused with one line naming the field."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from millsim.control.base import check_controller_name
from millsim.errors import MillsimError, ScenarioError, shown
from millsim.physics.trim import trim_mill
from millsim.runner import build_mill, check_controller_names, check_events, seeds_of
from millsim.scenario import load_scenario, parse_scenario
from millsim.schedule import parse_schedule
from millsim.signals import DisturbanceTable
from services.runs.run_archive import archive_stride
from services.runs.spec import RunSpec
from services.shipped import SCENARIOS_DIR


@dataclass(frozen=True)
class PreparedRun:
    """A validated run request: the scenario to run and the schedule it runs on."""

    scenario: Any
    schedule: Any
    schedule_document: dict
    schedule_id: str
    archive_rate_hz: float
    coil_schedules: dict = field(default_factory=dict)  # name -> Schedule, for coil-change events
    coil_documents: dict = field(default_factory=dict)  # the same by name, as documents

    kind = "run"  # what the queue's records call it (``PreparedSweep`` is the other kind)

    @property
    def name(self) -> str:
        return self.scenario.name

    def request(self) -> dict:
        return {
            "scenario": self.scenario.model_dump(mode="json"),
            "schedule_document": self.schedule_document,
            "schedule_id": self.schedule_id,
            "archive_rate_hz": self.archive_rate_hz,
            "coil_documents": self.coil_documents,
        }

    @classmethod
    def from_request(cls, req: dict) -> PreparedRun:
        """The run again from its stored ``request()`` (after a restart); a MillsimError or KeyError if it cannot be."""
        coils = req.get("coil_documents", {})
        return cls(
            parse_scenario(req["scenario"]),
            parse_schedule(req["schedule_document"]),
            req["schedule_document"],
            req["schedule_id"],
            req["archive_rate_hz"],
            {name: parse_schedule(doc) for name, doc in coils.items()},
            coils,
        )

    def job(self, run_id: str, slot: int, mill: str, output: Path):
        """What a run worker executes for this run, writing ``output`` (its MCAP archive): (function, argument)."""
        from services.runs.worker import execute_run  # the worker's stack, only where a job is built

        spec = RunSpec(
            run_id,
            slot,
            self.scenario,
            self.schedule,
            self.schedule_document,
            self.schedule_id,
            mill,
            str(output),
            self.archive_rate_hz,
            self.coil_schedules,
        )
        return execute_run, spec

    @staticmethod
    def output(directory: Path, run_id: str) -> Path:
        return directory / f"{run_id}.mcap"


def check_run(scenario, schedule, archive_rate_hz: float, max_run_sim_s: float, coil_schedules=None) -> None:
    """Refuse, before queuing, what the worker would only refuse later: one line naming the field."""
    p = build_mill(scenario, schedule)
    check_events(scenario, p, coil_schedules)
    for i, controller_set in enumerate(scenario.controller_sets()):
        try:
            check_controller_names([controller_set.for_looper(n) for n in p.looper_numbers])
        except MillsimError as exc:
            raise ScenarioError(f"controllers.{i}: {exc}") from None
    DisturbanceTable(scenario, p, trim_mill(p), scenario.seed)  # refuses targets this mill lacks
    archive_stride(scenario, archive_rate_hz)
    total_s = scenario.duration_s * len(scenario.controller_sets()) * len(seeds_of(scenario))
    if total_s > max_run_sim_s:
        raise ScenarioError(
            f"duration_s: {scenario.duration_s:g} s x {len(scenario.controller_sets())} controller "
            f"sets x {len(seeds_of(scenario))} seeds = {total_s:g} s of simulated time, above the "
            f"limit of {max_run_sim_s:g} s per run"
        )


def prepare_run(
    scenario_doc,
    schedule_ref: str | None,
    resolve_schedule: Callable,
    *,
    controllers=None,
    seeds=None,
    archive_rate_hz: float = 100.0,
    max_run_sim_s: float = 3600.0,
) -> PreparedRun:
    """Validate a run request: a scenario by name (``schedules/scenarios/``) or inline, and its schedule.

    ``resolve_schedule(ref)`` returns ``(schedule, document, schedule_id)`` for a stored id or a schedule
    file name, or raises a ``MillsimError``.
    """
    scenario = load_named_scenario(scenario_doc) if isinstance(scenario_doc, str) else parse_scenario(scenario_doc)
    update = {}
    if controllers:
        update["controllers"] = list(controllers)
    if seeds:
        update["seeds"] = list(seeds)
    if update:
        scenario = parse_scenario({**scenario.model_dump(mode="json"), **update})
    schedule, document, schedule_id = resolve_schedule(schedule_ref or scenario.schedule)
    coils = {name: resolve_schedule(name) for name in scenario.coil_change_schedules()}
    coil_schedules = {name: c[0] for name, c in coils.items()}
    check_run(scenario, schedule, archive_rate_hz, max_run_sim_s, coil_schedules)
    return PreparedRun(
        scenario,
        schedule,
        document,
        schedule_id,
        archive_rate_hz,
        coil_schedules,
        {name: c[1] for name, c in coils.items()},
    )


def load_named_scenario(name: str, directory: Path | None = None):
    """A scenario file of ``schedules/scenarios/`` by name (``paper-fig5`` or ``paper-fig5.yaml``)."""
    directory = directory or SCENARIOS_DIR
    stem = name.removesuffix(".yaml").removesuffix(".yml")
    known = sorted(p.stem for p in directory.glob("*.yaml"))
    if not re.fullmatch(r"[A-Za-z0-9_.\-]+", stem) or stem not in known:
        raise ScenarioError(f"scenario: {shown(name)} is not a scenario in {directory.name}/ ({', '.join(known)})")
    return load_scenario(directory / f"{stem}.yaml")
