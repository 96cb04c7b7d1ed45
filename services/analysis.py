"""What the analysis commands compute, as JSON-ready dicts; the CLI and the REST API both call these."""

from pathlib import Path

import numpy as np

from millsim.control.base import PAPER_C, PAPER_H, PLANT_PREFIX, design_controller, is_plant_wide
from millsim.control.coupled import coupled_model, steady_state_index
from millsim.control.delay import sampled_plant_loop
from millsim.control.figures import design_figures
from millsim.control.plantwide import coupled_gamma, criterion_of, design_plant
from millsim.errors import ScheduleError, SynthesisError
from millsim.params import entry_thickness_per_stand
from millsim.physics.linearize import looper_model, mill_model
from millsim.physics.trim import isolated_looper, printed_operating_point, trim_mill
from millsim.runner import compare_controllers, design_looper, design_loopers
from millsim.scenario import ControllerSet, load_coil_schedules, load_scenario, parse_scenario, resolve_schedule_path
from millsim.schedule import Schedule, load_schedule, to_params
from millsim.units import DEG, KNM, MM, MPA

# what the mixed H2/H-infinity designs report besides the figures every controller has
MIXED_DESIGN_FIGURES = ("h2_norm", "h2_bound", "gamma_max", "pole_band_per_s")


def _looper_linear_model(schedule: Schedule, looper: int, at: str):
    """Looper model at Table 2's printed speeds when the schedule carries them (as the paper does), else at trim."""
    segment = isolated_looper(to_params(schedule), looper)
    op = trim_mill(segment)
    printed = schedule.paper_operating_point
    has_printed = printed is not None and printed.looper == looper
    if at == "printed" and not has_printed:
        raise ScheduleError(f"paper_operating_point: the schedule prints no operating point for looper {looper}")
    if at != "trim" and has_printed:
        x = printed_operating_point(segment, op, printed.upstream_roll_speed_m_s, printed.downstream_roll_speed_m_s)
        return looper_model(segment, x, op.u), "printed"
    return looper_model(segment, op.x, op.u), "trim"


def linear_model_report(schedule_path, looper: int | None, at: str = "auto") -> dict:
    schedule = load_schedule(schedule_path)
    if looper is None:
        p = to_params(schedule)
        op = trim_mill(p)
        return {**mill_model(p, op.x, op.u).to_json(), "operating_point": "trim"}
    model, point = _looper_linear_model(schedule, looper, at)
    return {**model.to_json(), "operating_point": point, "looper": looper}


def synthesis_report(schedule_path, looper: int, at: str = "auto", controller: str = "hinf") -> dict:
    """``millsim synth --json``: controller ``controller`` for one looper and its figures, the same for every
    name (:func:`millsim.control.figures.design_figures`); the mixed designs add their H2 norm and bound."""
    schedule = load_schedule(schedule_path)
    model, point = _looper_linear_model(schedule, looper, at)
    c = design_controller(controller, model)
    figures = design_figures(model, c)
    report = {
        "controller": c.name,
        "looper": looper,
        "operating_point": point,
        "gamma": figures.gamma,
        **({"gamma_undefined": figures.gamma_undefined} if figures.gamma is None else {}),
        "gamma_opt": c.gamma_opt,
        "max_abs_K": figures.max_abs_K,
        "spectral_radius_delay_1": figures.spectral_radius_delay_1,
        "control_period_s": figures.period_s,
        "K": c.K.tolist(),
        "poles": [[float(z.real), float(z.imag)] for z in figures.poles],
    }
    report.update({k: c.details[k] for k in MIXED_DESIGN_FIGURES if k in c.details})
    report["units"] = {
        "K": "rows (T_u_ref kN*m, V_R_ref cm/s) per state in the paper's units",
        "poles": "[real, imaginary] in 1/s",
        "gamma": "||T_zw||_inf on the paper's z (eq 24 weights), Hamiltonian bisection, for every controller",
    }
    return report


def plant_synthesis_report(schedule_path, controller: str, speed_cascade: bool = False, period_s: float = 1e-3) -> dict:
    """A plant-wide design of every looper on the coupled mill at its trim (``synth`` without ``--looper``), and
    the same coupled norm and delay check for the isolated designs of its family put together."""
    if not is_plant_wide(controller):
        raise SynthesisError(f"controller: '{controller}' designs one looper; give --looper, or a plant- name")
    p = to_params(load_schedule(schedule_path))
    coupled = coupled_model(p, trim_mill(p), speed_cascade)
    controllers = design_loopers(p, ControllerSet(label=controller, default=controller), cascade=speed_cascade)
    synthesis = design_plant(coupled, str(criterion_of([controller])))
    isolated = [design_looper(p, n, controller.removeprefix(PLANT_PREFIX)) for n in p.looper_numbers]
    m = coupled.model
    poles = np.linalg.eigvals(m.A + m.B @ synthesis.K)
    poles = poles[np.lexsort((poles.imag, poles.real))]
    return {
        "controller": controller,
        "operating_point": "trim",
        "speed_cascade": speed_cascade,
        "gamma": synthesis.gamma,
        "gamma_opt": synthesis.gamma_opt,
        "gamma_isolated_designs": coupled_gamma(coupled, coupled.gain([c.K for c in isolated])),
        "spectral_radius_delay_1": sampled_plant_loop(coupled, controllers, period_s, 1).spectral_radius,
        "spectral_radius_delay_1_isolated_designs": sampled_plant_loop(coupled, isolated, period_s, 1).spectral_radius,
        "synthesis_s": synthesis.synthesis_s,
        "max_abs_K": float(np.max(np.abs(synthesis.K))),
        **synthesis.details,
        "loopers": {str(n): {"K": c.K.tolist()} for n, c in zip(p.looper_numbers, controllers)},
        "poles": [[float(z.real), float(z.imag)] for z in poles],
        "units": {
            "K": "per looper, rows (T_u_ref kN*m, V_R_ref cm/s) by its states [q, theta, omega, p, sigma, T_u, V_R] "
            "in the paper's units",
            "poles": "1/s",
            "synthesis_s": "s",
        },
    }


def simulate_report(scenario_path, controllers: list[str] | None = None, progress=None):
    """The ``simulate --json`` report and, per controller set, the first seed's run (for plots);
    ``progress(fraction)`` hears of the runs as they go."""
    path = Path(scenario_path)
    scenario = load_scenario(path)
    if controllers:
        scenario = parse_scenario({**scenario.model_dump(mode="json"), "controllers": list(controllers)})
    schedule = load_schedule(resolve_schedule_path(scenario, path))
    report = compare_controllers(
        scenario, schedule, keep_results=True, coil_schedules=load_coil_schedules(scenario, path), progress=progress
    )
    runs = {label: results[0] for label, results in report.pop("_runs").items()}
    return report, runs


def isolated_looper_kpis(scenario_path, controller: str) -> dict[str, dict]:
    """The scenario's disturbances on each looper's isolated segment alone (the paper's plant) under
    ``controller``: that looper's KPIs, by looper number."""
    path = Path(scenario_path)
    scenario = load_scenario(path)
    schedule = load_schedule(resolve_schedule_path(scenario, path))
    kpis = {}
    for n in to_params(schedule).looper_numbers:
        alone = scenario.model_copy(update={"looper": n, "controllers": [controller]})
        kpis[str(n)] = compare_controllers(alone, schedule)["results"][controller]["loopers"][str(n)]
    return kpis


def steady_state_indices(scenario_path, result) -> dict[str, float]:
    """Per looper, the H-infinity index no controller with integral action avoids under the disturbances of
    ``result`` (a run of the scenario): ``millsim.control.coupled.steady_state_index`` with their mean and rms
    over the KPI window."""
    path = Path(scenario_path)
    scenario = load_scenario(path)
    p = to_params(load_schedule(resolve_schedule_path(scenario, path)))
    coupled = coupled_model(p, trim_mill(p), scenario.speed_cascade)
    w = result.w_paper[result.t_s >= scenario.window_start_s() - 1e-12]  # (samples, loopers, [w_omega, w_xi])
    rms = np.sqrt(np.mean(np.sum(w**2, axis=2), axis=0))
    floors = steady_state_index(coupled, w.mean(axis=0).ravel(), rms, PAPER_C, PAPER_H)
    return {str(n): float(f) for n, f in zip(p.looper_numbers, floors)}


def trim_table_rows(schedule_path):
    """Per-stand and per-looper rows of the trimmed mill, in boundary units."""
    schedule = load_schedule(schedule_path)
    p = to_params(schedule)
    op = trim_mill(p)
    entry = entry_thickness_per_stand(p)
    stands = [
        {
            "stand": name,
            "entry_thickness_mm": entry[i] / MM,
            "exit_thickness_mm": p.stands.exit_thickness_m[i] / MM,
            "reduction_pct": 100 * (1 - p.stands.exit_thickness_m[i] / entry[i]),
            "deformation_resistance_mpa": p.stands.deformation_resistance_pa[i] / MPA,
            "roll_speed_m_s": op.roll_speed_m_s[i],
            "strip_exit_speed_m_s": op.strip_exit_speed_m_s[i],
            "forward_slip": op.forward_slip[i],
            "backward_slip": op.backward_slip[i],
        }
        for i, name in enumerate(p.stands.names)
    ]
    loopers = [
        {
            "looper": n,
            "between": f"{p.stands.names[j]}-{p.stands.names[j + 1]}",
            "theta_ref_deg": p.loopers.theta_ref_rad[j] / DEG,
            "sigma_ref_mpa": p.loopers.sigma_ref_pa[j] / MPA,
            "torque_knm": op.torque_nm[j] / KNM,
        }
        for j, n in enumerate(p.looper_numbers)
    ]
    return schedule.name, stands, loopers
