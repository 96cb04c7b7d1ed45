"""What a sweep found, tallied as its groups come back: per controller the failed fraction and why, per looper
every KPI's distribution (median, p95, max), and the worst members with their parameters.

``SweepTally`` keeps a few numbers per member and controller (its status, draws and looper KPIs), never a
trace, so its memory is that of a small table whatever the members ran through; ``summary()`` is the JSON
object of ``millsim sweep --json``.
"""

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from millsim.sweep.members import MemberOutcome
from millsim.sweep.plan import SweepPlan

SUMMARY_SCHEMA = 1
WORST_MEMBERS = 5
LISTED_FAILURES = 100  # the failures listed one by one (all are counted)


@dataclass
class _Column:
    """One controller's outcomes, member by member (NaN where a KPI is missing or the member failed)."""

    status: dict[int, str] = field(default_factory=dict)
    kpis: dict[tuple[str, str], dict[int, float]] = field(default_factory=dict)


class SweepTally:
    """The outcomes of a sweep's members, added group by group in any order."""

    def __init__(self, plan: SweepPlan, draws: np.ndarray):
        self.plan, self.draws = plan, draws
        self.columns = {name: _Column() for name in plan.controllers}
        self.failures: list[dict] = []
        self.failure_count = 0

    def add(self, outcomes: list[MemberOutcome]) -> None:
        for o in outcomes:
            column = self.columns[o.controller]
            column.status[o.member] = o.status
            if not o.ok:
                self.failure_count += 1
                if len(self.failures) < LISTED_FAILURES:
                    self.failures.append(self._failure(o))
                continue
            for number, row in (o.kpis or {}).get("loopers", {}).items():
                for kpi, value in row.items():
                    column.kpis.setdefault((number, kpi), {})[o.member] = math.nan if value is None else value

    def parameters(self, member: int) -> dict[str, float]:
        """A member's draws, by dimension column."""
        return {d.column: float(x) for d, x in zip(self.plan.dimensions, self.draws[member])}

    def _failure(self, o: MemberOutcome) -> dict:
        return {
            "member": o.member,
            "controller": o.controller,
            "status": o.status,
            "reason": o.reason,
            "parameters": self.parameters(o.member),
        }

    def kpi_values(self, controller: str, looper: str, kpi: str) -> np.ndarray:
        """Every member's value of one KPI (NaN where it failed or the KPI does not exist), by member index."""
        values = np.full(self.plan.samples, np.nan)
        for member, value in self.columns[controller].kpis.get((looper, kpi), {}).items():
            values[member] = value
        return values

    def failed(self, controller: str) -> np.ndarray:
        """Which members failed under ``controller`` (by member index)."""
        out = np.zeros(self.plan.samples, dtype=bool)
        for member, status in self.columns[controller].status.items():
            out[member] = status != "ok"
        return out

    def loopers(self) -> list[str]:
        return sorted({n for c in self.columns.values() for n, _ in c.kpis}, key=int)

    def summary(self) -> dict:
        """The sweep's JSON summary."""
        plan = self.plan
        return {
            "schema": SUMMARY_SCHEMA,
            "sweep": plan.name,
            "scenario": plan.scenario.name,
            "schedule": plan.schedule.name,
            "samples": plan.samples,
            "seed": plan.seed,
            "feedforward": plan.feedforward,
            "dimensions": [{"column": d.column, "mode": d.mode, "low": d.low, "high": d.high} for d in plan.dimensions],
            "controllers": {name: self._controller_summary(name) for name in plan.controllers},
            "failures": self.failures,
            "failures_total": self.failure_count,
        }

    def _controller_summary(self, name: str) -> dict:
        column = self.columns[name]
        reasons = Counter(s for s in column.status.values() if s != "ok")
        ran = sum(1 for s in column.status.values() if s == "ok")
        loopers = {
            n: {kpi: _distribution(self.kpi_values(name, n, kpi), ran) for kpi in self._kpis(name, n)}
            for n in self.loopers()
        }
        return {
            "failed_fraction": sum(reasons.values()) / self.plan.samples,
            "failed_by_status": dict(sorted(reasons.items())),
            "loopers": loopers,
            "worst_members": [self._member(name, i) for i in self.worst(name)],
        }

    def _kpis(self, name: str, looper: str) -> list[str]:
        return [kpi for number, kpi in self.columns[name].kpis if number == looper]

    def worst(self, name: str, count: int = WORST_MEMBERS) -> list[int]:
        """The members with the largest ``rank_by`` (the largest over the loopers), worst first."""
        per_looper = [self.kpi_values(name, n, self.plan.rank_by) for n in self.loopers()]
        if not per_looper:
            return []
        largest = np.max(np.nan_to_num(np.array(per_looper), nan=-np.inf), axis=0)
        return [int(i) for i in np.argsort(-largest, kind="stable")[:count] if np.isfinite(largest[i])]

    def _member(self, name: str, member: int) -> dict:
        loopers = {
            n: {kpi: _finite(self.kpi_values(name, n, kpi)[member]) for kpi in self._kpis(name, n)}
            for n in self.loopers()
        }
        return {"member": member, "parameters": self.parameters(member), "loopers": loopers}


def _finite(value: float) -> float | None:
    return None if math.isnan(value) else float(value)


def _distribution(values: np.ndarray, ran: int) -> dict:
    """Median, 95th percentile and maximum over the members that have the KPI; ``missing`` counts those of the
    ``ran`` members that ran to the end without one (a run that never settles: its settling time is null)."""
    have = values[~np.isnan(values)]
    out: dict = {
        "median": float(np.median(have)) if have.size else None,
        "p95": float(np.percentile(have, 95)) if have.size else None,
        "max": float(np.max(have)) if have.size else None,
    }
    if ran > have.size:
        out["missing"] = ran - have.size
    return out
