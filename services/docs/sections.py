"""The generated parts of the README: what each one runs and how it is written.

Each part is a ``Section``: a name (its README region), a function that renders its Markdown from fresh
computations, the tolerance within which a rerun may move its numbers, and optionally a figure it draws
under docs/. Scenario tables keep the nightly baselines' KPI tolerances, so "the README still holds" means
what "the regression passes" means.
"""

from pathlib import Path

import numpy as np

from millsim import paper
from millsim.control.norms import hinf_norm
from services.analysis import (
    linear_model_report,
    synthesis_report,
    trim_table_rows,
)
from services.docs import findings
from services.docs.bench_sections import (
    console_bench_section,
    engine_section,
    live_bench_section,
    plant_design_bench_section,
    regress_bench_section,
    soak_section,
    sweep_bench_section,
)
from services.docs.contract_sections import input_ranges_section
from services.docs.control_sections import (
    criterion_section,
    delay_check_section,
    mixed_defaults_section,
    synth_controllers_section,
)
from services.docs.markdown import SOLVER, Section, number, table
from services.docs.mixed_designs import mixed_designs_section
from services.docs.plant_sections import plant_synth_section, plantwide_bars_section, plantwide_index_section
from services.docs.regions import Tolerance
from services.docs.scenario_sections import scenario_section, simulated_report
from services.docs.sweep_sections import sweep_section
from services.tables import format_trim_table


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


def readme_sections(root: Path) -> list[Section]:
    """Every generated region of the README (each is found by its name; the list is grouped by topic)."""
    schedules = root / "schedules"
    scenarios = schedules / "scenarios"
    sweeps = schedules / "sweeps"
    report = lambda name: simulated_report(scenarios / f"{name}.yaml")[0]
    paper_looper = lambda: {name: report(name) for name in ("paper-fig5", "matched-bias")}
    simulated = lambda path: simulated_report(path)[0]
    return [
        eq21_section(schedules),
        mixed_defaults_section(schedules),
        synth_section(schedules),
        criterion_section(schedules, lambda: report("paper-fig5")),
        synth_controllers_section(schedules),
        delay_check_section(schedules, lambda: list(paper_looper().values())),
        mixed_designs_section(root, paper_looper),
        schedule_check_section(schedules, "medium"),
        scenario_section(scenarios, "paper-fig5"),
        findings.paper_fig5_findings(scenarios / "paper-fig5.yaml", simulated),
        scenario_section(scenarios, "paper-fig5-absolute", figure=False),
        findings.absolute_time_findings(
            scenarios / "paper-fig5.yaml", scenarios / "paper-fig5-absolute.yaml", simulated
        ),
        scenario_section(scenarios, "matched-bias"),
        findings.matched_bias_findings(scenarios / "matched-bias.yaml", simulated),
        scenario_section(scenarios, "plantwide-paper"),
        findings.mixed_design_losses(scenarios, simulated),
        *(sweep_section(sweeps, name) for name in ("paper-looper-k-e", "medium-plantwide", "actuators-delay")),
        sweep_bench_section(root),
        input_ranges_section(),
        live_bench_section(root),
        console_bench_section(root),
        soak_section(root),
        regress_bench_section(root),
        plant_synth_section(schedules),
        plantwide_bars_section(schedules, scenarios),
        plantwide_index_section(scenarios),
        scenario_section(scenarios, "plantwide-thin", figure=False),
        scenario_section(scenarios, "plantwide-agc", figure=False),
        plant_design_bench_section(root),
        engine_section(root),
    ]
