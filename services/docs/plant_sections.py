"""The plant-wide design's README parts (issue 14): its synthesis figures, the bars, the H-infinity index floor."""

from functools import cache
from pathlib import Path

from services.analysis import isolated_looper_kpis, plant_synthesis_report, steady_state_indices
from services.docs.markdown import SOLVER, Section, number, table
from services.docs.regions import Tolerance
from services.docs.scenario_sections import simulated_report


def plant_synth_section(schedules: Path) -> Section:
    """``synth medium --controller plant-NAME``: the plant-wide designs against their family's isolated designs,
    both on the coupled mill, without and with the speed cascade in the model."""

    def render() -> str:
        rows = []
        for name in ("plant-hinf", "plant-h2hinf"):
            for cascade in (False, True):
                r = _plant_synthesis(schedules / "medium.yaml", name, cascade)
                rows.append(
                    [
                        f"`{name}`",
                        "on" if cascade else "off",
                        number(r["gamma"]),
                        number(r["gamma_isolated_designs"]),
                        number(r["gamma_opt"]),
                        number(r.get("gamma_max")),
                        number(r.get("h2_norm")),
                        number(r.get("h2_bound")),
                        number(r["spectral_radius_delay_1"], 6),
                        number(r["spectral_radius_delay_1_isolated_designs"], 6),
                        number(min(pole[0] for pole in r["poles"])),
                        number(r["max_abs_K"], 3),
                    ]
                )
        headers = [
            "design",
            "cascade",
            "γ, plant-wide",
            "γ, six isolated designs",
            "LMI infimum γ*",
            "γ_max",
            "H2",
            "H2 bound",
            "ρ delay 1, plant-wide",
            "ρ delay 1, isolated",
            "fastest pole (1/s)",
            "max \\|K\\|",
        ]
        return table(headers, rows)

    return Section("plant-synth", render, tolerance=SOLVER)


@cache
def _alone(path: Path, family: str) -> dict:
    return isolated_looper_kpis(path, family)


@cache
def _plant_synthesis(schedule: Path, name: str, cascade: bool) -> dict:
    return plant_synthesis_report(schedule, name, cascade)


def plantwide_bars_section(schedules: Path, scenarios: Path) -> Section:
    """What issue 14 asks to hold on plantwide-paper, for each plant-wide family: the measured figure, its limit."""
    path = scenarios / "plantwide-paper.yaml"

    def render() -> str:
        report, _ = simulated_report(path)
        results = report["results"]
        today = results["ismc-hinf"]["loopers"]  # the isolated design the issue measured against
        rows = []
        for family in ("hinf", "h2hinf"):
            plant, kpis = f"plant-ismc-{family}", results[f"plant-ismc-{family}"]["loopers"]
            synth = _plant_synthesis(schedules / "medium.yaml", f"plant-{family}", False)
            alone = _alone(path, f"ismc-{family}")
            checks = [
                ("coupled γ", synth["gamma"], "<", synth["gamma_isolated_designs"]),
                ("looper 1 θ peak (deg)", kpis["1"]["theta_peak_deg"], "<", 1.5),
                ("worst θ rms / ismc-hinf's", _worst_ratio(kpis, today, "theta_rms_deg"), "≤", 1.0),
                ("worst σ rms / ismc-hinf's", _worst_ratio(kpis, today, "sigma_rms_mpa"), "≤", 1.0),
                (f"worst H∞ index / ismc-{family} alone", _worst_ratio(kpis, alone, "hinf_index"), "≤", 1.25),
                ("ρ, one period of delay", synth["spectral_radius_delay_1"], "<", 1.0),
            ]
            for what, value, relation, limit in checks:
                holds = value < limit if relation == "<" else value <= limit
                rows.append(
                    [f"`{plant}`", what, number(value), f"{relation} {number(limit)}", "yes" if holds else "no"]
                )
        return table(["design", "figure", "measured", "limit", "holds"], rows)

    return Section("plantwide-bars", render, tolerance=Tolerance(rel=0.05, abs=0.005))


def _worst_ratio(kpis: dict, reference: dict, key: str) -> float:
    """The largest ratio of a KPI to the reference's, over the loopers."""
    return max(kpis[n][key] / reference[n][key] for n in kpis)


def plantwide_index_section(scenarios: Path) -> Section:
    """Figure 7's index per looper on plantwide-paper: each design's, the isolated single-looper index of its
    family (the paper's plant, same disturbances), and the steady-state part no integral controller avoids."""
    path = scenarios / "plantwide-paper.yaml"

    def render() -> str:
        report, runs = simulated_report(path)
        floor = steady_state_indices(path, next(iter(runs.values())))
        alone = {family: _alone(path, family) for family in ("ismc-hinf", "ismc-h2hinf")}
        labels = list(report["results"])
        rows = []
        for n in sorted(floor, key=int):
            cells = [number(report["results"][label]["loopers"][n]["hinf_index"]) for label in labels]
            isolated = [number(alone[f][n]["hinf_index"]) for f in alone]
            rows.append([n, *isolated, *(number(1.25 * alone[f][n]["hinf_index"]) for f in alone), number(floor[n])])
            rows[-1] += cells
        headers = [
            "looper",
            *(f"{f} alone" for f in alone),
            *(f"1.25 × {f} alone" for f in alone),
            "steady-state part",
            *labels,
        ]
        return table(headers, rows)

    return Section("plantwide-index", render, tolerance=Tolerance(rel=0.05, abs=0.05))
