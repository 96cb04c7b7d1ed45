"""The generated parts of the README: what each one runs and how it is written.

Each part is a ``Section``: a name (its README region), a function that renders its Markdown from fresh
computations, the tolerance within which a rerun may move its numbers, and optionally a figure it draws
under docs/. Scenario tables keep the nightly baselines' KPI tolerances, so "the README still holds" means
what "the regression passes" means.
"""

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path

import numpy as np

from millsim import paper
from millsim.control.norms import hinf_norm
from services.analysis import (
    isolated_looper_kpis,
    linear_model_report,
    plant_synthesis_report,
    simulate_report,
    steady_state_indices,
    synthesis_report,
    trim_table_rows,
)
from services.docs.measurements import provenance, read_measurement
from services.docs.regions import EXACT, Tolerance
from services.regress.baselines import DEFAULT_TOLERANCES
from services.tables import format_trim_table

SOLVER = Tolerance(rel=2e-3)  # interior-point solutions agree to about the solver's tolerance across versions

KPI_HEADERS = {
    "theta_rms_deg": "θ rms (deg)",
    "theta_peak_deg": "θ peak (deg)",
    "sigma_rms_mpa": "σ rms (MPa)",
    "sigma_peak_mpa": "σ peak (MPa)",
    "settling_time_s": "settling (s)",
    "hinf_index": "H∞ index",
}
KPI_TOLERANCES = {header: Tolerance(**DEFAULT_TOLERANCES[kpi]) for kpi, header in KPI_HEADERS.items()}


@dataclass(frozen=True)
class Section:
    """One generated README region."""

    name: str
    render: Callable[[], str]
    tolerance: Tolerance = EXACT
    columns: Mapping[str, Tolerance] = field(default_factory=dict)
    figure: Callable[[Path], None] | None = None


def table(headers: list[str], rows: list[list[str]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def number(value: float | None, digits: int = 4, missing: str = "—") -> str:
    """``digits`` significant digits; None (a figure that does not exist) as ``missing``."""
    return missing if value is None else f"{value:.{digits}g}"


def eq21_section(schedules: Path) -> Section:
    def render() -> str:
        model = linear_model_report(schedules / "paper-table2.yaml", 4, "auto")
        rows = []
        for entry in paper.EQ21_ENTRIES:
            ours = model[entry.matrix][entry.row][entry.col]
            delta = 100.0 * abs(abs(ours) - abs(entry.printed)) / abs(entry.printed)
            sign = "" if np.sign(ours) == np.sign(entry.printed) else ", opposite sign (model (5))"
            rows.append([entry.label, f"{entry.printed:g}", f"{ours:.6g}", f"{delta:.2f} %{sign}"])
        return table(["entry", "paper", "millsim", "Δ"], rows)

    return Section("eq21", render, tolerance=Tolerance(rel=1e-6, abs=1e-6))


def synth_section(schedules: Path) -> Section:
    def render() -> str:
        report = synthesis_report(schedules / "paper-table2.yaml", 4, "auto", "hinf")
        A, B, D, C, H = paper.eq23_plant()
        K = paper.EQ24_K
        paper_gamma = hinf_norm(A + B @ K, D, C + H @ K)
        fastest = min(p[0] for p in report["poles"])
        rows = [
            ["γ* (LMI infimum)", f"{paper.GAMMA_PRINTED}", number(report["gamma_opt"], 6)],
            ["γ of the returned K (Hamiltonian bisection)", "—", number(report["gamma"], 6)],
            ["largest \\|K\\| entry", f"{np.abs(K).max():.3g}", number(float(np.abs(report["K"]).max()), 3)],
            ["fastest closed-loop pole (1/s)", "—", number(fastest, 4)],
            ["γ of the paper's own K (eq 24), same norm routine", f"{paper.GAMMA_PRINTED}", number(paper_gamma, 6)],
        ]
        return table(["", "paper", "millsim"], rows)

    return Section("synth-paper", render, tolerance=SOLVER)


def schedule_check_section(schedules: Path, name: str) -> Section:
    def render() -> str:
        return "```\n" + format_trim_table(*trim_table_rows(schedules / f"{name}.yaml")) + "\n```"

    return Section(f"schedule-check:{name}", render, tolerance=Tolerance(rel=1e-6, abs=1e-3))


@cache
def _simulated(path: Path):
    return simulate_report(path)


def scenario_section(scenarios: Path, name: str, docs: Path) -> Section:
    path = scenarios / f"{name}.yaml"

    def render() -> str:
        report, _ = _simulated(path)
        return kpi_table(report)

    def figure(out_dir: Path) -> None:
        from services.plots import plot_runs  # matplotlib: only a build that draws pays for it

        report, runs = _simulated(path)
        plot_runs(runs, report["scenario"], out_dir / f"{name}.png")

    return Section(f"scenario:{name}", render, columns=KPI_TOLERANCES, figure=figure)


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
        report, _ = _simulated(path)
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
        report, runs = _simulated(path)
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


def engine_section(root: Path) -> Section:
    def render() -> str:
        doc = read_measurement(root, "engine")
        f = doc["figures"]
        sizes = list(f["rtf_batch"])
        per = lambda d, unit="×": " / ".join(f"{d[n]:g}{unit}" for n in sizes)
        rows = [
            ["one 60 s plant-wide run, six ismc-hinf loopers, 1 ms control (`rtf_single`)", f"{f['rtf_single']:g}×"],
            [f"batch of {' / '.join(sizes)}, aggregate (`rtf_batch`)", per(f["rtf_batch"])],
            [f"µs per member-period at {' / '.join(sizes)}", per(f["us_per_member_period"], "")],
            [
                "speed-up over solve_ivp of the same closed loop (`speedup_vs_solve_ivp`)",
                f"{f['speedup_vs_solve_ivp']:g}×",
            ],
        ]
        rows += [
            [f"batch of {sizes[-1]} recording one period in {key.rsplit('_', 1)[1]} (`{key}`)", f"{f[key]:g}×"]
            for key in f
            if key.startswith("rtf_batch_100_record_every_")
        ]
        rows += [
            [
                f"batch of {sizes[-1]} keeping every Block (`rtf_batch_100_blocks_kept`)",
                f"{f['rtf_batch_100_blocks_kept']:g}×",
            ],
            [
                "outside the clock: disturbance tables (µs per period), compile or cache load (s)",
                f"{f['outside_the_clock']['disturbance_table_us_per_period']:g} µs, "
                f"{f['outside_the_clock']['compile_or_load_s']:g} s",
            ],
        ]
        return table(["figure", "measured"], rows) + "\n\n" + provenance(doc)

    return Section("bench:engine", render)


def plant_design_bench_section(root: Path) -> Section:
    """``benchmarks/plant_design.py --record``: synthesis times against the isolated designs, the live mill's lag
    while a plant-wide coil is designed."""

    def render() -> str:
        doc = read_measurement(root, "plant_design")
        f = doc["figures"]
        rows = [
            [
                key.split("/")[0],
                f"`plant-{key.split('/')[1]}`",
                f"{v['plant_s']:g} s",
                f"{v['isolated_six_s']:g} s",
                f"{v['ratio']:g}×",
            ]
            for key, v in f["synthesis"].items()
        ]
        synthesis = table(["schedule", "design", "plant-wide, 43 states", "six isolated, 7 states", "ratio"], rows)
        rows = []
        for niceness in sorted({run["niceness"] for run in f["live"]}):
            runs = [run for run in f["live"] if run["niceness"] == niceness]
            design_s = ", ".join(f"{run['design_and_switch_s']:g}" for run in runs)
            rows.append([f"niceness {niceness}, while it designs ({design_s} s)", _lag_cells(runs, "during_design")])
            rows.append([f"niceness {niceness}, as many blocks just before", _lag_cells(runs, "before")])
        stall = table(["design process", "pacing lag (ms): p99 of each run; max of all; blocks"], rows)
        return synthesis + "\n\n" + stall + "\n\n" + provenance(doc)

    return Section("bench:plant-design", render)


def _lag_cells(runs: list[dict], window: str) -> str:
    """The p99 of each run, the largest lag of all, and the blocks over 10 ms of all, in one cell."""
    p99 = ", ".join(f"{run[window]['p99_ms']:g}" for run in runs)
    over, blocks = (sum(run[window][k] for run in runs) for k in ("blocks_over_10ms", "blocks"))
    return f"p99 {p99}; max {max(run[window]['max_ms'] for run in runs):g}; {over} of {blocks} over 10 ms"


def readme_sections(root: Path) -> list[Section]:
    """Every generated region of the README, in the order they appear."""
    schedules, docs = root / "schedules", root / "docs"
    scenarios = schedules / "scenarios"
    return [
        eq21_section(schedules),
        synth_section(schedules),
        schedule_check_section(schedules, "medium"),
        *(scenario_section(scenarios, name, docs) for name in ("paper-fig5", "matched-bias", "plantwide-paper")),
        plant_synth_section(schedules),
        plantwide_bars_section(schedules, scenarios),
        plantwide_index_section(scenarios),
        *(
            replace(scenario_section(scenarios, name, docs), figure=None)
            for name in ("plantwide-thin", "plantwide-agc")
        ),
        plant_design_bench_section(root),
    ]
