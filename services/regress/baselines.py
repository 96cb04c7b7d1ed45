"""Stored baselines (one JSON file per scenario under ``schedules/baselines/``) and the comparison with them.

A baseline file holds, per case (``<controller set>/seed-<n>``), the KPIs of every looper, and the
tolerances of the KPIs that are gated. Every gated KPI is lower-is-better: a case regresses when a KPI
exceeds its baseline by more than ``max(abs, rel * |baseline|)``, or becomes null (no longer settles).
A KPI that improves by more than its tolerance passes and is marked "improved", so the report asks
for ``--update-baselines``. Hand-edited tolerances survive an update.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

from millsim.errors import MillsimError
from services.regress.results import CaseResult

SCHEMA = 1
DEFAULT_TOLERANCES = {
    "theta_rms_deg": {"rel": 0.05, "abs": 0.005},
    "theta_peak_deg": {"rel": 0.05, "abs": 0.01},
    "sigma_rms_mpa": {"rel": 0.05, "abs": 0.005},
    "sigma_peak_mpa": {"rel": 0.05, "abs": 0.01},
    "settling_time_s": {"rel": 0.10, "abs": 0.05},
    "hinf_index": {"rel": 0.05, "abs": 0.05},
    "torque_effort_rms_knm": {"rel": 0.05, "abs": 0.005},
    "speed_effort_rms_cm_s": {"rel": 0.05, "abs": 0.005},
}
STORED_DIGITS = 6


@dataclass(frozen=True)
class KpiDelta:
    """One KPI of one looper against its baseline; ``verdict`` is ok, regressed or improved."""

    looper: str
    kpi: str
    baseline: float | None
    value: float | None
    limit: float | None
    verdict: str

    @property
    def change_pct(self) -> float | None:
        if self.baseline is None or self.value is None or self.baseline == 0:
            return None
        return 100.0 * (self.value - self.baseline) / abs(self.baseline)

    def describe(self) -> str:
        fmt = lambda v: "null" if v is None else f"{v:.4g}"
        pct = "" if self.change_pct is None else f" ({self.change_pct:+.0f} %)"
        return f"looper {self.looper} {self.kpi} {fmt(self.baseline)} -> {fmt(self.value)}{pct}"


@dataclass(frozen=True)
class CaseVerdict:
    """``status``: pass, fail (a KPI regressed), error (the run failed) or new (no baseline yet)."""

    key: str
    status: str
    reason: str = ""
    deltas: list[KpiDelta] = field(default_factory=list)

    @property
    def regressions(self) -> list[KpiDelta]:
        return [d for d in self.deltas if d.verdict == "regressed"]

    @property
    def improvements(self) -> list[KpiDelta]:
        return [d for d in self.deltas if d.verdict == "improved"]


def baseline_path(directory: Path, scenario_name: str) -> Path:
    return Path(directory) / f"{scenario_name}.json"


def load_baseline(directory: Path, scenario_name: str) -> dict | None:
    """The scenario's baseline document, None when there is none; a malformed file is a one-line error."""
    path = baseline_path(directory, scenario_name)
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise MillsimError(f"baseline {path}: cannot read: {exc}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("cases"), dict):
        raise MillsimError(f"baseline {path}: cases: expected a mapping of case name to KPIs")
    tolerances = doc.get("tolerances", {})
    if not isinstance(tolerances, dict):
        raise MillsimError(f"baseline {path}: tolerances: expected a mapping of KPI name to {{rel, abs}}")
    for kpi, tol in tolerances.items():
        bad = not isinstance(tol, dict) or any(
            not isinstance(tol.get(k, 0.0), (int, float)) or tol.get(k, 0.0) < 0 for k in ("rel", "abs")
        )
        if bad:
            raise MillsimError(f"baseline {path}: tolerances.{kpi}: expected {{rel: >= 0, abs: >= 0}}, got {tol!r}")
    return doc


def compare_case(result: CaseResult, baseline: dict | None) -> CaseVerdict:
    if not result.ok:
        return CaseVerdict(result.key, "error", result.reason or result.status)
    stored = (baseline or {}).get("cases", {}).get(result.key)
    if stored is None:
        return CaseVerdict(result.key, "new", "no baseline for this case: accept it with --update-baselines")
    tolerances = baseline.get("tolerances", DEFAULT_TOLERANCES)
    deltas = [
        _delta(number, kpi, stored["loopers"].get(number, {}).get(kpi), value, tolerances[kpi])
        for number, row in result.kpis["loopers"].items()
        for kpi, value in row.items()
        if kpi in tolerances
    ]
    missing = sorted(set(stored["loopers"]) ^ set(result.kpis["loopers"]))
    if missing:
        return CaseVerdict(result.key, "fail", f"loopers {', '.join(missing)} differ from the baseline's", deltas)
    regressed = [d for d in deltas if d.verdict == "regressed"]
    reason = "; ".join(d.describe() for d in regressed[:3]) + (" ..." if len(regressed) > 3 else "")
    return CaseVerdict(result.key, "fail" if regressed else "pass", reason, deltas)


def _delta(looper: str, kpi: str, baseline, value, tol: dict) -> KpiDelta:
    if baseline is None or value is None:
        verdict = "ok" if baseline is None and value is None else ("regressed" if value is None else "improved")
        return KpiDelta(looper, kpi, baseline, value, None, verdict)
    limit = max(float(tol.get("abs", 0.0)), float(tol.get("rel", 0.0)) * abs(baseline))
    verdict = "regressed" if value - baseline > limit else "improved" if baseline - value > limit else "ok"
    return KpiDelta(looper, kpi, baseline, value, limit, verdict)


def updated_baseline(scenario_name: str, results: list[CaseResult], old: dict | None) -> dict:
    """The baseline accepting the current results; a failed run keeps its old entry (a crash is never a baseline)."""
    cases = dict((old or {}).get("cases", {}))
    for r in results:
        if r.ok:
            cases[r.key] = {"loopers": _rounded(r.kpis["loopers"])}
    current = {r.key for r in results}
    return {
        "scenario": scenario_name,
        "schema": SCHEMA,
        "note": "written by `millsim regress --update-baselines`; tolerances may be edited by hand",
        "tolerances": (old or {}).get("tolerances", DEFAULT_TOLERANCES),
        "cases": {k: v for k, v in sorted(cases.items()) if k in current},
    }


def _rounded(loopers: dict) -> dict:
    return {
        n: {k: (None if v is None else float(f"{v:.{STORED_DIGITS}g}")) for k, v in row.items()}
        for n, row in loopers.items()
    }


def write_baseline(directory: Path, doc: dict) -> Path:
    path = baseline_path(directory, doc["scenario"])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")
    tmp.replace(path)
    return path
