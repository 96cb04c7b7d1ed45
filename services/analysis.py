"""What the analysis commands compute, as JSON-ready dicts; the CLI and the REST API both call these."""

from pathlib import Path

import numpy as np

from millsim.control.base import design_controller
from millsim.errors import ScheduleError
from millsim.params import entry_thickness_per_stand
from millsim.physics.linearize import looper_model, mill_model
from millsim.physics.trim import isolated_looper, printed_operating_point, trim_mill
from millsim.runner import compare_controllers
from millsim.scenario import load_coil_schedules, load_scenario, parse_scenario, resolve_schedule_path
from millsim.schedule import Schedule, load_schedule, to_params
from millsim.units import DEG, KNM, MM, MPA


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
    schedule = load_schedule(schedule_path)
    model, point = _looper_linear_model(schedule, looper, at)
    c = design_controller(controller, model)
    poles = np.linalg.eigvals(model.A + model.B @ c.K)
    poles = poles[np.lexsort((poles.imag, poles.real))]
    return {
        "controller": c.name,
        "looper": looper,
        "operating_point": point,
        "gamma_opt": c.gamma_opt,
        "gamma": c.gamma,
        "K": c.K.tolist(),
        "poles": [[float(z.real), float(z.imag)] for z in poles],
        "units": {"K": "rows (T_u_ref kN*m, V_R_ref cm/s) per state in the paper's units"},
    }


def simulate_report(scenario_path, controllers: list[str] | None = None):
    """The ``simulate --json`` report and, per controller set, the first seed's run (for plots)."""
    path = Path(scenario_path)
    scenario = load_scenario(path)
    if controllers:
        scenario = parse_scenario({**scenario.model_dump(mode="json"), "controllers": list(controllers)})
    schedule = load_schedule(resolve_schedule_path(scenario, path))
    report = compare_controllers(
        scenario, schedule, keep_results=True, coil_schedules=load_coil_schedules(scenario, path)
    )
    runs = {label: results[0] for label, results in report.pop("_runs").items()}
    return report, runs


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
