"""The regression suite: scenario files found in folders, their schedules, and the runs (cases) they list.

A file that cannot be loaded is kept as a ``SuiteScenario`` with its ``error``, so one bad file fails
its own entry in the report and the rest of the batch still runs.
"""

import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from millsim.control.base import SLIDING_CONTROLLERS, ControllerOptions
from millsim.errors import MillsimError
from millsim.runner import seeds_of
from millsim.scenario import (
    ControllerSet,
    Scenario,
    load_coil_schedules,
    load_scenario,
    resolve_schedule_path,
)
from millsim.schedule import Schedule, load_schedule
from services.shipped import SCHEDULES_DIR

SCENARIO_SUFFIXES = (".yaml", ".yml")
SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")  # a scenario name is also its baseline's file name


@dataclass(frozen=True)
class SuiteScenario:
    """One scenario file of the suite, loaded with the schedules it names, or the reason it could not be."""

    name: str
    path: Path
    scenario: Scenario | None = None
    schedule: Schedule | None = None
    coil_schedules: dict[str, Schedule] = field(default_factory=dict)
    error: str = ""


@dataclass(frozen=True)
class Case:
    """One run of the batch: a scenario under one controller set with one seed (what a worker receives)."""

    scenario_name: str
    scenario: Scenario
    schedule: Schedule
    coil_schedules: dict[str, Schedule]
    controller_set: ControllerSet
    seed: int
    options: ControllerOptions
    keep_traces: bool

    @property
    def key(self) -> str:
        """The case's name inside its scenario's baseline file."""
        return f"{self.controller_set.label}/seed-{self.seed}"


def scenario_files(dirs: list[str | Path]) -> list[Path]:
    """The scenario files of the given folders (sorted) or files, refusing paths that do not exist."""
    files = []
    for d in map(Path, dirs):
        if d.is_dir():
            files += sorted(p for p in d.iterdir() if p.suffix in SCENARIO_SUFFIXES and p.is_file())
        elif d.is_file():
            files.append(d)
        else:
            raise MillsimError(f"dirs: '{d}' is neither a scenario folder nor a scenario file")
    return files


def load_suite(dirs: list[str | Path]) -> list[SuiteScenario]:
    """Every scenario of the suite, in file order; a second file using a taken name is an error entry."""
    entries: list[SuiteScenario] = []
    seen: dict[str, Path] = {}
    schedules = ScheduleFiles()
    for path in scenario_files(dirs):
        entry = load_entry(path, schedules.load)
        if entry.name in seen:
            entry = SuiteScenario(entry.name, path, error=f"name: '{entry.name}' is already used by {seen[entry.name]}")
        else:
            seen[entry.name] = path
        entries.append(entry)
    return entries


class ScheduleFiles:
    """Schedule files read once each: the shipped suite's 27 scenarios roll four schedules, and reading and
    validating a schedule was most of the time the suite took to load (while the pool's workers start)."""

    def __init__(self):
        self._by_path: dict[Path, Schedule] = {}

    def load(self, path: Path) -> Schedule:
        """``load_schedule(path)``, read only the first time (schedules are frozen, so the scenarios share one)."""
        key = path.resolve()
        if key not in self._by_path:
            self._by_path[key] = load_schedule(path)
        return self._by_path[key]


def load_entry(path: Path, load: Callable[[Path], Schedule] = load_schedule) -> SuiteScenario:
    """A scenario file and its schedules (read by ``load``), each looked up next to it, in the folder above, then
    among the shipped schedules."""
    try:
        scenario = load_scenario(path)
        if not SAFE_NAME.match(scenario.name):
            raise MillsimError(
                f"name: '{scenario.name}' must be letters, digits, '.', '_' or '-' (it names the baseline file)"
            )
        schedule = load(resolve_schedule_path(scenario, path.resolve(), SCHEDULES_DIR))
        coils = load_coil_schedules(scenario, path.resolve(), SCHEDULES_DIR, load)
    except MillsimError as exc:
        return SuiteScenario(path.stem, path, error=str(exc))
    return SuiteScenario(scenario.name, path, scenario, schedule, coils)


def cases_of(entry: SuiteScenario, ismc_rho: float | None = None) -> list[Case]:
    """Every controller set x seed of a loaded scenario; ``ismc_rho`` overrides rho where a sliding design runs."""
    if entry.error:
        return []
    scenario = entry.scenario
    seeds = seeds_of(scenario)
    return [
        Case(
            entry.name,
            scenario,
            entry.schedule,
            entry.coil_schedules,
            controller_set,
            seed,
            _options(scenario, controller_set, ismc_rho),
            keep_traces=seed == seeds[0],
        )
        for controller_set in scenario.controller_sets()
        for seed in seeds
    ]


def _options(scenario: Scenario, controller_set: ControllerSet, ismc_rho: float | None) -> ControllerOptions:
    # rho only acts in the sliding designs; other cases keep the default options, so their cached designs stay valid
    names = {controller_set.default, *controller_set.loopers.values()} | {
        ev.controller for ev in scenario.events if ev.kind == "controller"
    }
    if ismc_rho is None or not names & SLIDING_CONTROLLERS:
        return ControllerOptions()
    return replace(ControllerOptions(), rho=ismc_rho)
