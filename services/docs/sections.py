"""The generated parts of the README: what each one runs and how it is written.

Each part is a ``Section``: a name (its README region), a function that renders its Markdown from fresh
computations, the tolerance within which a rerun may move its numbers, and optionally a figure it draws
under docs/. Scenario tables keep the nightly baselines' KPI tolerances, so "the README still holds" means
what "the regression passes" means.
"""

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from millsim import paper
from millsim.control.norms import hinf_norm
from services.analysis import linear_model_report, simulate_report, synthesis_report, trim_table_rows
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


def _range_of(prop: dict) -> str | None:
    """``[low, high]`` (a parenthesis for an open end) of a JSON-schema number, or None if it has no bounds."""
    prop = next((p for p in prop.get("anyOf", [prop]) if p.get("type") in ("number", "integer")), prop)
    low = prop.get("minimum", prop.get("exclusiveMinimum"))
    high = prop.get("maximum", prop.get("exclusiveMaximum"))
    if low is None or high is None:
        return None
    left = "(" if "exclusiveMinimum" in prop else "["
    right = ")" if "exclusiveMaximum" in prop else "]"
    return f"{left}{low:g}, {high:g}{right}"


def input_ranges_section() -> Section:
    """The ranges of every number a schedule may hold, read from the models (``millsim.fields``)."""

    def render() -> str:
        from millsim.schedule import Looper, Schedule, Stand, Strip

        rows = []
        for prefix, model in (("", Schedule), ("strip.", Strip), ("stands[].", Stand), ("loopers[].", Looper)):
            for name, prop in model.model_json_schema()["properties"].items():
                bounds = _range_of(prop)
                if bounds is not None:
                    rows.append([f"`{prefix}{name}`", bounds])
        stands = Schedule.model_json_schema()["properties"]["stands"]
        rows.append(["stands (a looper between each two)", f"[{stands['minItems']}, {stands['maxItems']}]"])
        return table(["field", "accepted"], rows)

    return Section("input-ranges", render)


def _second_half_trend_per_h(samples: list[dict], key: str) -> float:
    """Least-squares slope of a soak sample series over the second half of the run, per hour: what is left of
    a growth once the warm-up (designs, kernels, the archive folder filling to its limit) is over."""
    half = samples[-1]["t_s"] / 2
    t, y = np.array([(s["t_s"], s[key]) for s in samples if s["t_s"] >= half], dtype=float).T
    return float(np.polyfit(t / 3600.0, y, 1)[0])


def soak_section(root: Path) -> Section:
    """The soak benchmark's figures (``benchmarks/soak.py --record``)."""

    def render() -> str:
        doc = read_measurement(root, "soak")
        f = doc["figures"]
        churn = f["churn"]
        grown = lambda key, unit: (
            f"{f[key]['after_warm_up']:g} → {f[key]['end']:g} {unit} (max {f[key]['max']:g}; "
            f"trend {f[key]['trend_per_h']:+g} {unit}/h)"
        )
        rows = [
            ["minutes under churn", f"{f['minutes']:g}"],
            [
                "churn",
                f"{churn['coil_changes']} coil changes, {churn['setpoints']} setpoints, {churn['runs']} runs, "
                f"{churn['subscribers']} subscribers, {churn['hostile']} hostile inputs",
            ],
            [
                "lag p50 / p99 / max (ms), the mill's own, per-minute windows",
                f"{f['lag_p50_ms']:.2f} / {f['lag_p99_ms_median']:.2f} (worst {f['lag_p99_ms_worst']:.1f}) "
                f"/ {f['lag_max_ms']:.1f}",
            ],
            [
                "lag p50 / p99 / max (ms) of a bare process sleeping to 5 ms deadlines meanwhile",
                f"{f['peer_lag_p50_ms']:.2f} / {f['peer_lag_p99_ms']:.2f} / {f['peer_lag_max_ms']:.1f}",
            ],
            ["samples dropped (fraction)", f"{f['samples_dropped']} ({f['drop_fraction']:.2g})"],
            ["server RSS after 2 min → end", grown("server_rss_mb", "MB")],
            ["RSS with its children", grown("family_rss_mb", "MB")],
            ["open files of the server", grown("open_files", "")],
            [
                "trend over the second half of the run (server RSS, with children, open files), per hour",
                " / ".join(
                    f"{_second_half_trend_per_h(f['samples'], key):+.3g}"
                    for key in ("server_rss_mb", "family_rss_mb", "open_files")
                ),
            ],
            ["archive folder at the end (segments of 300 s, pruned at 200 MB)", f"{f['archive_mb_end']:g} MB"],
            ["5xx answers; exit after SIGTERM", f"{churn['errors_5xx']}; {f['exit_code']} in {f['stop_s']:g} s"],
        ]
        return table(["figure", "measured"], rows) + "\n\n" + provenance(doc)

    return Section("bench:soak", render)


def readme_sections(root: Path) -> list[Section]:
    """Every generated region of the README, in the order they appear."""
    schedules, docs = root / "schedules", root / "docs"
    scenarios = schedules / "scenarios"
    return [
        eq21_section(schedules),
        synth_section(schedules),
        schedule_check_section(schedules, "medium"),
        *(scenario_section(scenarios, name, docs) for name in ("paper-fig5", "matched-bias", "plantwide-paper")),
        input_ranges_section(),
        soak_section(root),
    ]
