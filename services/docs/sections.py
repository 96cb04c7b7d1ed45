"""The generated parts of the README: what each one runs and how it is written.

Each part is a ``Section``: a name (its README region), a function that renders its Markdown from fresh
computations, the tolerance within which a rerun may move its numbers, and optionally a figure it draws
under docs/. Scenario tables keep the nightly baselines' KPI tolerances, so "the README still holds" means
what "the regression passes" means.
"""

from functools import cache
from pathlib import Path

import numpy as np

from millsim import paper
from millsim.control.norms import hinf_norm
from services.analysis import linear_model_report, simulate_report, synthesis_report, trim_table_rows
from services.docs import findings
from services.docs.control_sections import (
    criterion_section,
    delay_check_section,
    mixed_defaults_section,
    synth_controllers_section,
)
from services.docs.markdown import SOLVER, Section, number, table
from services.docs.measurements import provenance, read_measurement
from services.docs.mixed_designs import mixed_designs_section
from services.docs.regions import Tolerance
from services.regress.baselines import DEFAULT_TOLERANCES
from services.tables import format_trim_table

KPI_HEADERS = {
    "theta_rms_deg": "θ rms (deg)",
    "theta_peak_deg": "θ peak (deg)",
    "sigma_rms_mpa": "σ rms (MPa)",
    "sigma_peak_mpa": "σ peak (MPa)",
    "settling_time_s": "settling (s)",
    "hinf_index": "H∞ index",
}
KPI_TOLERANCES = {header: Tolerance(**DEFAULT_TOLERANCES[kpi]) for kpi, header in KPI_HEADERS.items()}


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


def scenario_section(scenarios: Path, name: str, figure: bool = True) -> Section:
    path = scenarios / f"{name}.yaml"

    def render() -> str:
        report, _ = _simulated(path)
        return kpi_table(report)

    def draw(out_dir: Path) -> None:
        from services.plots import plot_runs  # matplotlib: only a build that draws pays for it

        report, runs = _simulated(path)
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


def console_bench_section(root: Path) -> Section:
    """``benchmarks/live.py --console-clients 10 --record``: the mill's lag without and with the console's clients."""

    def render() -> str:
        doc = read_measurement(root, "live-console")
        f, c = doc["figures"], doc["figures"]["console"]
        lag = lambda d: f"{d['p50']:.2f} / {d['p99']:.2f} / {d['max']:.1f}"
        cpu = c["mill_process_cpu"]
        rows = [
            ["no console client", lag(c["lag_ms_none"]), f"{cpu['none']:.3f}", "—", "—"],
            [
                f"{c['clients']} clients, {c['stalled_clients']} of them stalled",
                lag(c["lag_ms_clients"]),
                f"{cpu['clients']:.3f}",
                ", ".join(f"{v:g}" for v in c["reader_frames_per_s"]),
                ", ".join(str(v) for v in c["stalled_dropped_frames"]),
            ],
        ]
        headers = ["phase", "lag p50 / p99 / max (ms)", "CPU of the mill's process (cores)"]
        headers += ["frames/s of the slowest reader", "frames the stalled one lost"]
        paired = c["paired_p99_ratios"]
        load = f["load_average_1min"]
        return (
            table(headers, rows)
            + f"\n\nlag p99 with the clients / without: **{c['lag_p99_ratio']:.3f}** over all phases, "
            + f"median {float(np.median(paired)):.3f} of the rounds' ratios ({', '.join(f'{r:g}' for r in paired)}); "
            + "bar: at most 1.2. "
            + f"{c['rounds']} rounds of {c['phase_s']:g} s each way, {c['frame_rate_hz']:g} frames/s per browser, "
            + f"telemetry at {f['telemetry_rate_hz']:g} Hz; the clients' own process used "
            + f"{c['client_process_cpu']:.3f} cores. The bare peer's p99 over the run: "
            + f"{f['bare_pacer_lag_ms']['p99']:.2f} ms; load average {load['start']:.1f} at the start, "
            + f"{load['end']:.1f} at the end (other work on this 2-core machine).\n\n"
            + provenance(doc)
        )

    return Section("bench:live-console", render)


def live_bench_section(root: Path) -> Section:
    """``benchmarks/live.py --record``: the live mill's lag, drops and loss beside a bare pacer in the same run."""

    def render() -> str:
        doc = read_measurement(root, "live")
        f = doc["figures"]
        lag, bare = f["lag_ms"], f["bare_pacer_lag_ms"]
        steal = "—" if f["steal_fraction"] is None else f"{100 * f['steal_fraction']:.0f} %"
        loss = f["subscriber_loss_fraction"]
        rows = [
            [
                f"live mill, {f['loopers']} loopers + stands at {f['telemetry_rate_hz']:g} Hz, {f['seconds']:.0f} s",
                f"{lag['p50']:.2f} / {lag['p99']:.2f} / {lag['max']:.1f}",
                f"{f['blocks_over_10ms']} of {f['blocks']}",
                f"{f['dropped']} of {f['published'] + f['dropped']}",
                "—" if loss is None else f"{100 * loss:.3f} %",
            ],
            [
                "bare pacer (sleeps to the same deadlines)",
                f"{bare['p50']:.2f} / {bare['p99']:.2f} / {bare['max']:.1f}",
                f"{bare['blocks_over_10ms']}",
                "—",
                "—",
            ],
        ]
        headers = ["process", "lag p50 / p99 / max (ms)", "blocks over 10 ms", "samples dropped", "subscriber loss"]
        load = f["load_average_1min"]
        return (
            table(headers, rows)
            + f"\n\nHypervisor steal {steal} of the CPUs' time; load average {load['start']:.1f} at the start, "
            + f"{load['end']:.1f} at the end.\n\n"
            + provenance(doc)
        )

    return Section("bench:live", render)


def readme_sections(root: Path) -> list[Section]:
    """Every generated region of the README, in the order they appear."""
    schedules = root / "schedules"
    scenarios = schedules / "scenarios"
    report = lambda name: _simulated(scenarios / f"{name}.yaml")[0]
    paper_looper = lambda: {name: report(name) for name in ("paper-fig5", "matched-bias")}
    simulated = lambda path: _simulated(path)[0]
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
        console_bench_section(root),
    ]
