"""Every mixed H2/H-infinity design tried for issue 11, measured against the tuned PID in the same run:

    .venv/bin/python benchmarks/mixed_designs.py [--json] [--record] [--only LABEL ...]

Each design is the default ``ControllerOptions`` with some fields changed. For each: on the paper's looper
4 at its trim, the figures ``millsim synth`` reports (``millsim.control.figures.design_figures``: the
measured ``||T_zw||_inf`` on the paper's z, the closed-loop poles, the largest gain, the spectral radius of
the sampled loop with one period of delay), the H2 norm and the spectral radius with two periods; and
looper 4's theta rms / theta peak / sigma rms / sigma peak (deg, MPa) and efforts of ``ismc-h2hinf`` in the
nonlinear engine on paper-fig5 (mean over its 16 seeds) and matched-bias, with the worst ratio to the PID
over the eight deviation KPIs. The peers (pid, hinf, ismc-hinf) are measured first, the same way.
``--record`` writes everything to docs/measurements/mixed-designs.json, which `make docs` renders.
"""

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from millsim.control.base import ControllerOptions  # noqa: E402 - after the path insert
from millsim.control.delay import spectral_radius_delayed  # noqa: E402
from millsim.control.figures import design_figures  # noqa: E402
from millsim.physics.linearize import looper_model  # noqa: E402
from millsim.physics.trim import isolated_looper, trim_mill  # noqa: E402
from millsim.runner import compare_controllers, design_looper  # noqa: E402
from millsim.scenario import load_scenario  # noqa: E402
from millsim.schedule import load_schedule, to_params  # noqa: E402
from services.docs.measurements import write_measurement  # noqa: E402

KPIS = ("theta_rms_deg", "theta_peak_deg", "sigma_rms_mpa", "sigma_peak_mpa")
EFFORTS = ("torque_effort_rms_knm", "speed_effort_rms_cm_s")
SCENARIOS = ("paper-fig5", "matched-bias")
DESIGN_FIELDS = (
    "h2_weight_q",
    "h2_weight_theta",
    "h2_weight_p",
    "h2_weight_sigma",
    "h2_input_weight",
    "gamma_max_factor",
    "pole_band_per_s",
)
OLD = {"h2_weight_p": 1.0, "h2_input_weight": 0.1, "gamma_max_factor": 3.0}  # the first defaults tried

# label -> fields changed from the defaults, in the order they were tried
DESIGNS = {
    "first: all weights 1, input 0.1, 3 gamma*": OLD,
    "first, input 0": OLD | {"h2_input_weight": 0.0},
    "first, input 0.01": OLD | {"h2_input_weight": 0.01},
    "first, input 0.03": OLD | {"h2_input_weight": 0.03},
    "first, input 1": OLD | {"h2_input_weight": 1.0},
    "first, 1.2 gamma*": OLD | {"gamma_max_factor": 1.2},
    "first, 2 gamma*": OLD | {"gamma_max_factor": 2.0},
    "first, band -100": OLD | {"pole_band_per_s": (-100.0, -0.5)},
    "first, sigma, p x3": OLD | {"h2_weight_sigma": 3.0, "h2_weight_p": 3.0},
    "first, sigma, p x10": OLD | {"h2_weight_sigma": 10.0, "h2_weight_p": 10.0},
    "input 0.03, sigma, p x3": OLD | {"h2_input_weight": 0.03, "h2_weight_sigma": 3.0, "h2_weight_p": 3.0},
    "input 0.03, sigma, p x10": OLD | {"h2_input_weight": 0.03, "h2_weight_sigma": 10.0, "h2_weight_p": 10.0},
}
for theta in (1.0, 0.3):
    for sigma in (1.0, 3.0, 10.0):
        for p in (1.0, 10.0):
            for u in (0.01, 0.03):
                DESIGNS[f"q, theta {theta}; sigma {sigma}; p {p}; input {u}; 3 gamma*"] = {
                    "h2_weight_q": theta,
                    "h2_weight_theta": theta,
                    "h2_weight_sigma": sigma,
                    "h2_weight_p": p,
                    "h2_input_weight": u,
                    "gamma_max_factor": 3.0,
                }
G3 = {"gamma_max_factor": 3.0}
for p in (3.0, 10.0, 30.0, 100.0):
    DESIGNS[f"p {p}; 3 gamma*"] = G3 | {"h2_weight_p": p}
for p in (10.0, 30.0):
    DESIGNS[f"p {p}; input 0.003; 3 gamma*"] = G3 | {"h2_weight_p": p, "h2_input_weight": 0.003}
    DESIGNS[f"p {p}; input 0; 3 gamma*"] = G3 | {"h2_weight_p": p, "h2_input_weight": 0.0}
    DESIGNS[f"p {p}; q 10; 3 gamma*"] = G3 | {"h2_weight_p": p, "h2_weight_q": 10.0}
    DESIGNS[f"p {p}; 2 gamma*"] = {"h2_weight_p": p, "gamma_max_factor": 2.0}
    DESIGNS[f"p {p}; band -150; 3 gamma*"] = G3 | {"h2_weight_p": p, "pole_band_per_s": (-150.0, -0.5)}
    for factor in (2.2, 2.4, 2.6):
        DESIGNS[f"p {p}; {factor} gamma*"] = {"h2_weight_p": p, "gamma_max_factor": factor}
for p in (20.0, 50.0, 100.0):
    DESIGNS[f"p {p}; 2.4 gamma*"] = {"h2_weight_p": p}
DESIGNS["p 30; sigma 0.3"] = {"h2_weight_sigma": 0.3}
DESIGNS["p 30; sigma 3"] = {"h2_weight_sigma": 3.0}
DESIGNS["p 30; input 0"] = {"h2_input_weight": 0.0}
DESIGNS["p 30; input 0.03"] = {"h2_input_weight": 0.03}
DESIGNS["p 30; band -200"] = {"pole_band_per_s": (-200.0, -0.5)}
DESIGNS["p 30; band -1000"] = {"pole_band_per_s": (-1000.0, -0.5)}
DESIGNS["default (p 30; input 0.01; 2.4 gamma*; band -300)"] = {}


def paper_looper_model(params):
    """Looper 4 alone at its trim: the model ``design_looper`` designs on."""
    segment = isolated_looper(params, 4)
    op = trim_mill(segment)
    return looper_model(segment, op.x, op.u)


def linear_figures(params, name, options):
    """What ``millsim synth --at trim`` reports for one design on the paper's looper 4, and two periods of delay."""
    c = design_looper(params, 4, name, options)
    model = paper_looper_model(params)
    f = design_figures(model, c)
    return {
        "gamma": f.gamma,
        "h2_norm": c.details.get("h2_norm"),
        "pole_real_min_per_s": f.fastest_pole_per_s,
        "pole_real_max_per_s": f.slowest_pole_per_s,
        "max_abs_K": f.max_abs_K,
        "spectral_radius_delay_1": f.spectral_radius_delay_1,
        "spectral_radius_delay_2": spectral_radius_delayed(model, c, f.period_s, 2),
    }


def engine_kpis(name, options):
    """Looper 4's deviation and effort KPIs of controller ``name`` in each scenario (None if the run failed)."""
    out = {}
    for scenario_name in SCENARIOS:
        scenario = load_scenario(ROOT / "schedules" / "scenarios" / f"{scenario_name}.yaml")
        scenario = scenario.model_copy(update={"controllers": [name]})
        schedule = load_schedule(ROOT / "schedules" / scenario.schedule)
        result = compare_controllers(scenario, schedule, options=options)["results"][name]
        ok = result["status"] == "ok"
        out[scenario_name] = {k: result["loopers"]["4"][k] for k in KPIS + EFFORTS} if ok else None
    return out


def measure(params, name, options, peer=None):
    row = {
        "controller": name,
        "options": {f: getattr(options, f) for f in DESIGN_FIELDS},
        **linear_figures(params, name, options),
        "kpis": engine_kpis(name, options),
    }
    if peer is not None and all(row["kpis"].values()):
        ratios = {(s, k): row["kpis"][s][k] / peer["kpis"][s][k] for s in SCENARIOS for k in KPIS}
        (scenario, kpi), worst = max(ratios.items(), key=lambda item: item[1])
        row.update(worst_ratio_to_pid=worst, worst_kpi=kpi, worst_scenario=scenario)
    return row


def print_row(label, row):
    deviations = lambda s: " / ".join(f"{row['kpis'][s][k]:.4f}" for k in KPIS) if row["kpis"][s] else "failed"
    kpi = " | ".join(deviations(s) for s in SCENARIOS)
    worst = row.get("worst_ratio_to_pid")
    print(
        f"| {label} | {row['gamma']:.2f} | {row['h2_norm'] or float('nan'):.3f} | "
        f"[{row['pole_real_min_per_s']:.1f}, {row['pole_real_max_per_s']:.3f}] | {row['max_abs_K']:.1f} | "
        f"{row['spectral_radius_delay_1']:.5f} / {row['spectral_radius_delay_2']:.5f} | {kpi} | "
        f"{'' if worst is None else f'{worst:.3f}'} |",
        flush=True,
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--record", action="store_true", help="write docs/measurements/mixed-designs.json")
    parser.add_argument("--only", nargs="+", metavar="LABEL", help="only these designs (labels as listed)")
    args = parser.parse_args()
    if args.record and args.only:
        parser.error("--record measures every design: do not combine it with --only")
    params = to_params(load_schedule(ROOT / "schedules" / "paper-table2.yaml"))
    defaults = ControllerOptions()
    rows = {}
    if not args.json:
        print(
            "| design | gamma | h2 | real parts (1/s) | max abs K | rho d=1 / d=2 | paper-fig5 | matched-bias | worst |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
    pid = measure(params, "pid", defaults)
    for name in ("pid", "hinf", "ismc-hinf"):
        rows[name] = pid if name == "pid" else measure(params, name, defaults, pid)
        if not args.json:
            print_row(name, rows[name])
    for label, fields in DESIGNS.items():
        if args.only and label not in args.only:
            continue
        rows[label] = {"fields": fields, **measure(params, "ismc-h2hinf", replace(defaults, **fields), pid)}
        if not args.json:
            print_row(label, rows[label])
    if args.json:
        print(json.dumps(rows, indent=1))
    if args.record:
        write_measurement(ROOT, "mixed-designs", {"scenarios": list(SCENARIOS), "rows": rows})


if __name__ == "__main__":
    main()
