"""Scenario KPI tables: a scenario run once per build (``simulate``), its table and its figure."""

from functools import cache
from pathlib import Path

from services.analysis import simulate_report
from services.docs.markdown import Section, number, table
from services.docs.regions import Tolerance
from services.regress.baselines import DEFAULT_TOLERANCES

KPI_HEADERS = {
    "theta_rms_deg": "θ rms (deg)",
    "theta_peak_deg": "θ peak (deg)",
    "sigma_rms_mpa": "σ rms (MPa)",
    "sigma_peak_mpa": "σ peak (MPa)",
    "settling_time_s": "settling (s)",
    "hinf_index": "H∞ index",
}
KPI_TOLERANCES = {header: Tolerance(**DEFAULT_TOLERANCES[kpi]) for kpi, header in KPI_HEADERS.items()}


@cache
def simulated_report(path: Path):
    return simulate_report(path)


def scenario_section(scenarios: Path, name: str, figure: bool = True) -> Section:
    path = scenarios / f"{name}.yaml"

    def render() -> str:
        report, _ = simulated_report(path)
        return kpi_table(report)

    def draw(out_dir: Path) -> None:
        from services.plots import plot_runs  # matplotlib: only a build that draws pays for it

        report, runs = simulated_report(path)
        plot_runs(runs, report["scenario"], out_dir / f"{name}.png")

    return Section(f"scenario:{name}", render, columns=KPI_TOLERANCES, figure=draw if figure else None)


def kpi_table(report: dict) -> str:
    """The KPIs of every controller set (and every looper, when there are several) of a ``simulate`` report."""
    results = report["results"]
    numbers = sorted({n for r in results.values() for n in r["loopers"]}, key=int)
    several = len(numbers) > 1
    rows = []
    for number_ in numbers:
        for label, r in results.items():
            kpis = r["loopers"].get(number_, {})
            cells = [number(kpis.get(k), missing="never" if k == "settling_time_s" else "—") for k in KPI_HEADERS]
            rows.append(([number_] if several else []) + [label, *cells])
    headers = (["looper"] if several else []) + ["controller", *KPI_HEADERS.values()]
    return table(headers, rows)
