"""The loopers of the mill are coupled through the slips, and the speed cascade keeps upstream loopers calm."""

from millsim.kpi import run_kpis
from millsim.runner import run_scenario
from millsim.scenario import parse_scenario
from millsim.schedule import load_schedule
from tests.conftest import SCHEDULES


def _run(looper, cascade):
    scenario = parse_scenario(
        {
            "name": "coupling",
            "schedule": "medium.yaml",
            "duration_s": 4.0,
            "controllers": ["hinf"],
            "speed_cascade": cascade,
            "disturbances": [
                {
                    "channel": "w_xi_cm_s",
                    "loopers": [looper],
                    "start_s": 0.5,
                    "signal": {"kind": "constant", "value": -1.0},
                }
            ],
        }
    )
    r = run_scenario(scenario, load_schedule(SCHEDULES / "medium.yaml"), scenario.controller_sets()[0])
    assert r.ok
    return run_kpis(r, 0.5)["loopers"]


def test_a_tension_disturbance_at_looper_3_moves_its_neighbours():
    k = _run(3, cascade=False)
    assert k["3"]["sigma_peak_mpa"] > 0.5
    for neighbour in ("2", "4"):
        assert k[neighbour]["sigma_peak_mpa"] > 0.05 * k["3"]["sigma_peak_mpa"], neighbour


def test_the_speed_cascade_shields_upstream_loopers():
    off, on = _run(4, cascade=False), _run(4, cascade=True)
    assert on["2"]["sigma_rms_mpa"] < off["2"]["sigma_rms_mpa"]
    assert on["2"]["theta_rms_deg"] < 0.5 * off["2"]["theta_rms_deg"]
