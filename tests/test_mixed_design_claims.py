"""Issue 11's bar for the mixed H2/H-infinity + ISMC design in the nonlinear engine: at or below the tuned PID
on every deviation KPI of looper 4, under the paper's disturbances and under matched disturbances alone."""

import pytest

from millsim.runner import compare_controllers
from millsim.scenario import load_scenario
from millsim.schedule import load_schedule
from tests.conftest import SCENARIOS, SCHEDULES

DEVIATIONS = ("theta_rms_deg", "theta_peak_deg", "sigma_rms_mpa", "sigma_peak_mpa")


def _looper4(name, controllers):
    scenario = load_scenario(SCENARIOS / name).model_copy(update={"controllers": list(controllers)})
    results = compare_controllers(scenario, load_schedule(SCHEDULES / scenario.schedule))["results"]
    assert all(r["status"] == "ok" for r in results.values())
    return {label: r["loopers"]["4"] for label, r in results.items()}


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["paper-fig5.yaml", "matched-bias.yaml"])
def test_ismc_h2hinf_is_at_or_below_the_pid_on_every_deviation(scenario):
    r = _looper4(scenario, ["pid", "ismc-h2hinf"])
    for kpi in DEVIATIONS:
        assert r["ismc-h2hinf"][kpi] <= r["pid"][kpi], kpi


@pytest.mark.slow
def test_the_sliding_term_is_what_removes_matched_disturbances():
    # same K: only the ISMC term differs, and matched disturbances are what it is for (eq 17)
    r = _looper4("matched-bias.yaml", ["h2hinf", "ismc-h2hinf"])
    for kpi in DEVIATIONS:
        assert r["ismc-h2hinf"][kpi] <= 0.7 * r["h2hinf"][kpi], kpi
    assert r["ismc-h2hinf"]["u1_rms"] > 0.01 and r["h2hinf"]["u1_rms"] == 0.0
