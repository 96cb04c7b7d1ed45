"""The README's robustness sweeps: each shipped definition of ``schedules/sweeps/`` run at a small size in this
process, per controller the failed fraction and per looper the main KPIs' median / p95 / max.

The KPI columns keep the nightly baselines' tolerances (``scenario_sections.KPI_TOLERANCES``), so a rerun
"still says the same" as the regression would; the failure counts are exact. A docs build runs on an empty
design cache, so the designs are today's.
"""

from functools import cache
from pathlib import Path

from millsim.sweep.definition import load_sweep
from services.docs.markdown import Section, number, table
from services.docs.scenario_sections import KPI_HEADERS, KPI_TOLERANCES
from services.regress.executors import InProcess
from services.sweep.load import plan_from_target
from services.sweep.run import run_sweep

DOCS_SAMPLES = 24  # members per shipped definition: the three together take about 30 s on one core
SWEPT_KPIS = ("theta_rms_deg", "sigma_rms_mpa", "sigma_peak_mpa")
SWEEP_COLUMNS = {KPI_HEADERS[kpi]: KPI_TOLERANCES[KPI_HEADERS[kpi]] for kpi in SWEPT_KPIS}


@cache
def swept(path: Path) -> dict:
    """The JSON summary of the definition at ``path`` run with ``DOCS_SAMPLES`` members, once per build."""
    plan = plan_from_target(str(path), {"samples": DOCS_SAMPLES})
    return run_sweep(plan, InProcess()).tally.summary()


def sweep_section(sweeps: Path, name: str) -> Section:
    path = sweeps / f"{name}.yaml"
    return Section(f"sweep:{name}", lambda: sweep_table(swept(path), load_sweep(path).vary), columns=SWEEP_COLUMNS)


def sweep_table(summary: dict, vary: list[str]) -> str:
    """Per controller and looper: the members that failed (and why) and each KPI's median / p95 / max."""
    rows = []
    for name, c in summary["controllers"].items():
        failed = _failed(c, summary["samples"])
        for looper, kpis in c["loopers"].items() or {"—": {}}.items():
            rows.append([name, looper, failed, *(_distribution(kpis.get(kpi)) for kpi in SWEPT_KPIS)])
    headers = ["controller", "looper", "failed", *(KPI_HEADERS[kpi] for kpi in SWEPT_KPIS)]
    return (
        table(headers, rows)
        + f"\n\n{summary['samples']} members of `{summary['scenario']}` (seed {summary['seed']}), "
        + ", ".join(f"`{v}`" for v in vary)
        + "; each cell median / p95 / max over the members that ran to the end."
    )


def _failed(controller: dict, samples: int) -> str:
    by_status = controller["failed_by_status"]
    count = sum(by_status.values())
    why = ", ".join(f"{status} {n}" for status, n in by_status.items())
    return f"{count} of {samples}" + (f" ({why})" if why else "")


def _distribution(d: dict | None) -> str:
    if d is None or d["median"] is None:
        return "—"
    return " / ".join(number(d[k]) for k in ("median", "p95", "max"))
