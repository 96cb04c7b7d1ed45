"""The claims of section 5 that must hold in our simulation, with H-infinity as the reference controller."""

import pytest

from millsim.runner import compare_controllers
from millsim.scenario import load_scenario
from millsim.schedule import load_schedule
from tests.conftest import SCENARIOS, SCHEDULES

DEVIATIONS = ("theta_rms_deg", "theta_peak_deg", "sigma_rms_mpa", "sigma_peak_mpa")


def _report(name):
    scenario = load_scenario(SCENARIOS / name)
    scenario = scenario.model_copy(update={"controllers": ["hinf", "ismc-hinf"]})
    return compare_controllers(scenario, load_schedule(SCHEDULES / scenario.schedule))["results"]


@pytest.mark.slow
def test_ismc_halves_the_matched_disturbance_response():
    r = _report("matched-bias.yaml")
    hinf, ismc = r["hinf"]["loopers"]["4"], r["ismc-hinf"]["loopers"]["4"]
    assert ismc["sigma_rms_mpa"] <= 0.5 * hinf["sigma_rms_mpa"]
    assert ismc["theta_rms_deg"] <= 0.5 * hinf["theta_rms_deg"]


@pytest.mark.slow
def test_ismc_is_not_worse_than_hinf_under_the_paper_disturbances():
    r = _report("paper-fig5.yaml")
    hinf, ismc = r["hinf"]["loopers"]["4"], r["ismc-hinf"]["loopers"]["4"]
    assert len(r["hinf"]["seeds"]) == 16
    for kpi in DEVIATIONS:
        assert ismc[kpi] <= 1.05 * hinf[kpi], kpi
    # the sliding term is active: it is not H-infinity twice
    assert ismc["u1_rms"] > 0.01 and hinf["u1_rms"] == 0.0
