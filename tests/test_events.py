"""Scenario events: setpoint steps are tracked, controller switches are bumpless, faults degrade gracefully."""

import json
import subprocess
import sys

import numpy as np

from millsim.control import cache
from millsim.kpi import run_kpis
from millsim.runner import run_scenario
from millsim.scenario import parse_scenario
from millsim.schedule import load_schedule
from millsim.units import DEG, MPA
from tests.conftest import SCHEDULES


def _run(events, controllers=("hinf",), duration=6.0, looper=None, disturbances=()):
    doc = {
        "name": "events",
        "schedule": "paper-table2.yaml",
        "duration_s": duration,
        "controllers": list(controllers),
        "events": events,
        "disturbances": list(disturbances),
    }
    if looper:
        doc["looper"] = looper
    scenario = parse_scenario(doc)
    return run_scenario(scenario, load_schedule(SCHEDULES / "paper-table2.yaml"), scenario.controller_sets()[0])


def test_setpoint_step_is_tracked():
    r = _run([{"kind": "setpoint", "time_s": 1.0, "looper": 4, "theta_deg": 22.0, "sigma_mpa": 9.0}], looper=4)
    assert r.ok
    assert abs(r.theta_rad[-1, 0] / DEG - 22.0) < 0.05
    assert abs(r.sigma_pa[-1, 0] / MPA - 9.0) < 0.05
    assert r.theta_ref_rad[0, 0] / DEG == 20.0 and r.theta_ref_rad[-1, 0] / DEG == 22.0


def test_controller_switch_is_bumpless():
    r = _run(
        [
            {"kind": "setpoint", "time_s": 0.5, "looper": 4, "sigma_mpa": 8.5},
            {"kind": "controller", "time_s": 1.0, "looper": 4, "controller": "pid"},
        ],
        looper=4,
        duration=3.0,
    )
    assert r.ok and r.controllers[4] == "pid"
    k = int(np.argmin(np.abs(r.t_s - 1.0)))
    u = r.u0[:, 0] + r.u1[:, 0]
    jump = np.abs(u[k] - u[k - 1])
    typical = np.median(np.abs(np.diff(u[k - 200 : k], axis=0)), axis=0) + 1e-6
    assert np.all(jump < 50 * typical + 0.05), (jump, typical)


def test_angle_sensor_loss_degrades_gracefully():
    """The controller dead-reckons the angle from the looper speed; under the paper's w_xi it stays bounded."""
    w_xi = [
        {
            "channel": "w_xi_cm_s",
            "loopers": "all",
            "start_s": 0.5,
            "signal": {"kind": "sine", "amplitude": 0.4, "frequency_rad_s": 7.0},
        }
    ]
    healthy = run_kpis(_run([], ("ismc-hinf",), disturbances=w_xi), 1.0)["loopers"]["3"]
    r = _run([{"kind": "angle-sensor-loss", "time_s": 1.0, "looper": 3}], ("ismc-hinf",), disturbances=w_xi)
    assert r.ok
    faulty = run_kpis(r, 1.0)["loopers"]["3"]
    assert faulty["theta_peak_deg"] < 3 * healthy["theta_peak_deg"] + 0.5
    assert faulty["sigma_peak_mpa"] < 3 * healthy["sigma_peak_mpa"] + 0.5


def test_designs_are_cached_by_content(paper_params):
    from millsim.runner import design_looper

    first = design_looper(paper_params, 2, "hinf")
    assert design_looper(paper_params, 2, "hinf") is first
    cache._MEMORY.clear()
    again = design_looper(paper_params, 2, "hinf")
    assert again is not first and np.array_equal(again.K, first.K)  # from the disk cache


def test_linearize_without_looper_gives_the_coupled_mill():
    out = subprocess.run(
        [sys.executable, "-m", "services.cli", "linearize", str(SCHEDULES / "medium.yaml"), "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    model = json.loads(out.stdout)
    assert len(model["states"]) == 6 * 6 + 7 == len(model["A"])
    assert "sigma_3" in model["states"] and "V_R_F7" in model["states"]
    assert model["units"]["sigma_3"] == "MPa"
