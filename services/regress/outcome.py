"""The judged outcome of a regression run: per scenario its results and their verdicts against the baselines."""

from dataclasses import dataclass, field
from pathlib import Path

from millsim.errors import MillsimError
from services.regress.baselines import CaseVerdict, compare_case, load_baseline
from services.regress.batch import BatchRun
from services.regress.results import CaseResult
from services.regress.suite import SuiteScenario


@dataclass(frozen=True)
class ScenarioOutcome:
    entry: SuiteScenario
    results: list[CaseResult]
    verdicts: list[CaseVerdict]
    error: str = ""  # the file or its baseline could not be read

    @property
    def name(self) -> str:
        return self.entry.name

    @property
    def status(self) -> str:
        """error (a file or a run failed), fail (a KPI regressed or a case has no baseline) or pass."""
        if self.error or any(v.status == "error" for v in self.verdicts):
            return "error"
        return "fail" if any(v.status in ("fail", "new") for v in self.verdicts) else "pass"


@dataclass(frozen=True)
class SuiteOutcome:
    scenarios: list[ScenarioOutcome]
    batch: BatchRun
    started_utc: str
    timing_s: dict
    baselines_dir: Path
    baselines_updated: bool = False
    ismc_rho: float | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(s.status == "pass" for s in self.scenarios)

    def counts(self) -> dict:
        verdicts = [v for s in self.scenarios for v in s.verdicts]
        by = lambda what, items: sum(1 for x in items if x.status == what)
        return {
            "scenarios": len(self.scenarios),
            "runs": len(verdicts),
            "scenarios_passed": by("pass", self.scenarios),
            "scenarios_failed": by("fail", self.scenarios),
            "scenarios_error": by("error", self.scenarios),
            "runs_passed": by("pass", verdicts),
            "runs_failed": by("fail", verdicts),
            "runs_error": by("error", verdicts),
            "runs_new": by("new", verdicts),
        }


def judge(entries: list[SuiteScenario], batch: BatchRun, baselines_dir: Path) -> list[ScenarioOutcome]:
    """Each scenario's results (in case order) compared with its stored baseline."""
    by_scenario: dict[str, list[CaseResult]] = {}
    for r in batch.results:
        by_scenario.setdefault(r.scenario_name, []).append(r)
    outcomes = []
    for entry in entries:
        results = by_scenario.get(entry.name, []) if not entry.error else []
        try:
            baseline = load_baseline(baselines_dir, entry.name) if not entry.error else None
        except MillsimError as exc:
            outcomes.append(ScenarioOutcome(entry, results, [], str(exc)))
            continue
        outcomes.append(ScenarioOutcome(entry, results, [compare_case(r, baseline) for r in results], entry.error))
    return outcomes
