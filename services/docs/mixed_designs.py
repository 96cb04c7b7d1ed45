"""The README's table of every mixed H2/H-infinity design tried, from ``benchmarks/mixed_designs.py --record``
(docs/measurements/mixed-designs.json), and why the defaults are what they are.

The table is recorded, not recomputed (the benchmark runs some 60 designs through the engine), so it is checked
before it is shown: the recorded defaults must be today's ``ControllerOptions``, and the recorded rows of the PID
and of the default design must give what the code gives now (the same linear figures as ``millsim synth``, the
same KPIs as the scenario tables), or `make docs` stops and asks for a new recording.
"""

from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

from millsim.control.base import ControllerOptions
from services.docs.control_sections import DEVIATIONS, PAPER_LOOPER, paper_synthesis, shipped_figures
from services.docs.markdown import SOLVER, Section, number, paragraph, table
from services.docs.measurements import provenance, read_measurement
from services.docs.regions import DocsError, Tolerance
from services.regress.baselines import DEFAULT_TOLERANCES

DEFAULT_ROW = "default (p 30; input 0.01; 2.4 gamma*; band -300)"
PEERS = ("pid", "hinf", "ismc-hinf")
RERUN = "rerun benchmarks/mixed_designs.py --record"
KPI_SHORT = {"theta_rms_deg": "θ rms", "theta_peak_deg": "θ peak", "sigma_rms_mpa": "σ rms", "sigma_peak_mpa": "σ peak"}


def require_current_recording(doc: dict, schedules: Path, scenario_reports: Callable[[], dict]) -> None:
    """Refuse a recording the current code would not reproduce (see the module docstring)."""
    rows = doc["figures"]["rows"]
    stale = f"docs/measurements/mixed-designs.json (recorded {doc['measured_utc']})"
    defaults = asdict(ControllerOptions())
    recorded = rows[DEFAULT_ROW]["options"]
    if any(_plain(defaults[k]) != _plain(v) for k, v in recorded.items()):
        raise DocsError(
            f"{stale}: its defaults are not ControllerOptions' (rerun benchmarks/mixed_designs.py --record)"
        )
    now = paper_synthesis(schedules, "ismc-h2hinf")
    for key in ("gamma", "h2_norm", "max_abs_K"):
        if not SOLVER.holds(rows[DEFAULT_ROW][key], now[key]):
            old, new = f"{rows[DEFAULT_ROW][key]:.6g}", f"{now[key]:.6g}"
            raise DocsError(f"{stale}: default {key} {old}, the code gives {new} ({RERUN})")
    reports = scenario_reports()
    for label, controller in ((DEFAULT_ROW, "ismc-h2hinf"), ("pid", "pid")):
        for scenario, kpis in rows[label]["kpis"].items():
            fresh = reports[scenario]["results"][controller]["loopers"][str(PAPER_LOOPER)]
            for kpi in DEVIATIONS:
                if not Tolerance(**DEFAULT_TOLERANCES[kpi]).holds(kpis[kpi], fresh[kpi]):
                    raise DocsError(
                        f"{stale}: {label} {kpi} on {scenario} {kpis[kpi]:.4g}, the code gives {fresh[kpi]:.4g}"
                    )


def _plain(value):
    return list(value) if isinstance(value, tuple | list) else value


def _row(label: str, r: dict) -> list[str]:
    worst = r.get("worst_ratio_to_pid")
    where = f" ({KPI_SHORT[r['worst_kpi']]}, {r['worst_scenario']})" if worst is not None else ""
    name = f"**{label}**" if label == DEFAULT_ROW else label
    return [
        name,
        number(r["gamma"], 4),
        number(r["h2_norm"], 4),
        f"[{r['pole_real_min_per_s']:.4g}, {r['pole_real_max_per_s']:.3g}]",
        number(r["max_abs_K"], 3),
        f"{r['spectral_radius_delay_1']:.5f} / {r['spectral_radius_delay_2']:.5f}",
        ("—" if worst is None else f"{worst:.3f}") + where,
    ]


def _why_the_defaults(rows: dict, schedules: Path) -> str:
    """The reasons for the defaults, each figure taken from the recording or computed now."""
    default = rows[DEFAULT_ROW]
    tried = [v for k, v in rows.items() if k not in PEERS]
    option = lambda v, name: _plain(v["options"][name])
    others_default = lambda v, name: all(option(v, k) == option(default, k) for k in default["options"] if k != name)
    varied = lambda name: sorted(
        (v for v in tried if others_default(v, name) and option(v, name) != option(default, name)),
        key=lambda v: option(v, name),
    )
    factor, edge = default["options"]["gamma_max_factor"], default["options"]["pole_band_per_s"][0]
    looser = min((v for v in tried if option(v, "gamma_max_factor") > factor), key=lambda v: v["worst_ratio_to_pid"])
    wide = min(varied("pole_band_per_s"), key=lambda v: option(v, "pole_band_per_s")[0])
    pid_norms = [r["gamma"] for _, _, r in shipped_figures(schedules, "pid")[0]]
    gamma_opt = paper_synthesis(schedules, "h2hinf")["gamma_opt"]
    listed = lambda name, unit="": ", ".join(
        f"{option(v, name):g}{unit}: {v['worst_ratio_to_pid']:.3f}" for v in varied(name)
    )
    input_free = next(v for v in varied("h2_input_weight") if option(v, "h2_input_weight") == 0.0)
    return paragraph(
        f"γ_max is the choice that binds. {factor:g} γ* = {factor * gamma_opt:.4g} keeps the certified bound below "
        f"the tuned PID's norm at every shipped looper where the PID can be tuned ({min(pid_norms):.3g}–"
        f"{max(pid_norms):.3g}), so the mixed design is better than the PID on the paper's own criterion everywhere "
        f"(issue 11's bar, tests/control/test_looper_designs.py). The best design with a looser bound, "
        f"{option(looser, 'gamma_max_factor'):g} γ*, has a worst ratio of {looser['worst_ratio_to_pid']:.3f} "
        f"against the default's {default['worst_ratio_to_pid']:.3f}, but its bound, "
        f"{option(looser, 'gamma_max_factor') * gamma_opt:.4g}, is above the PID's norm where that is smallest. "
        f"With the other defaults held, the worst ratio by p weight is {listed('h2_weight_p')} (the default "
        f"{option(default, 'h2_weight_p'):g}: {default['worst_ratio_to_pid']:.3f}); by input weight "
        f"{listed('h2_input_weight')} (the default {option(default, 'h2_input_weight'):g}): without an input weight "
        f"the ratio is {input_free['worst_ratio_to_pid']:.3f}, slightly better, with larger gains (max \\|K\\| "
        f"{input_free['max_abs_K']:.3g} against {default['max_abs_K']:.3g}). The band's lower edge, "
        f"{edge:g} 1/s, keeps the sampled loop stable with a period of delay: with the edge at "
        f"{option(wide, 'pole_band_per_s')[0]:g} 1/s the fastest pole is at {wide['pole_real_min_per_s']:.4g} "
        f"1/s and ρ = {wide['spectral_radius_delay_1']:.5f} at d = 1."
    )


def mixed_designs_section(root: Path, scenario_reports: Callable[[], dict]) -> Section:
    """Every design tried (recorded), the peers first, the default in bold, then why the defaults."""
    schedules = root / "schedules"

    def render() -> str:
        doc = read_measurement(root, "mixed-designs")
        require_current_recording(doc, schedules, scenario_reports)
        rows = doc["figures"]["rows"]
        headers = ["design (ismc-h2hinf unless a peer)", "γ", "H2 norm", "real parts (1/s)", "max \\|K\\|"]
        headers += ["ρ at d = 1 / 2", "worst ratio to pid (where)"]
        body = table(headers, [_row(label, r) for label, r in rows.items()])
        return f"{body}\n\n{provenance(doc)}\n\n{_why_the_defaults(rows, schedules)}"

    return Section("bench:mixed-designs", render)
