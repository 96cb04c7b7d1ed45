"""A scenario's ``design`` section sets the mixed design's options for its runs; bad values are refused in one line."""

import numpy as np
import pytest
import yaml

from millsim.errors import ScenarioError
from millsim.runner import design_looper, run_scenario, scenario_options
from millsim.scenario import parse_scenario
from millsim.schedule import load_schedule
from tests.conftest import SCENARIOS, SCHEDULES

MATCHED = yaml.safe_load((SCENARIOS / "matched-bias.yaml").read_text())


def _scenario(design, duration_s=2.0):
    return parse_scenario({**MATCHED, "duration_s": duration_s, "controllers": ["ismc-h2hinf"], "design": design})


def _real_parts_of_poles(controller):
    return np.linalg.eigvals(controller.A + controller.B @ controller.K).real


def test_the_design_section_reaches_the_synthesis(paper_params):
    narrow = scenario_options(_scenario({"pole_band_per_s": [-100.0, -2.0], "h2_weight_p": 10.0}))
    assert narrow.pole_band_per_s == (-100.0, -2.0) and narrow.h2_weight_p == 10.0
    assert narrow.gamma_max_factor == scenario_options(_scenario({})).gamma_max_factor  # the rest keeps defaults
    poles = _real_parts_of_poles(design_looper(paper_params, 4, "h2hinf", narrow))
    assert poles.min() >= -100.0 and poles.max() <= -2.0
    assert _real_parts_of_poles(design_looper(paper_params, 4, "h2hinf")).min() < -100.0  # so it changed the design


def test_a_run_uses_the_scenarios_design():
    schedule = load_schedule(SCHEDULES / "paper-table2.yaml")
    default, narrow = (_scenario(d) for d in ({}, {"pole_band_per_s": [-100.0, -2.0]}))
    runs = [run_scenario(s, schedule, s.controller_sets()[0]) for s in (default, narrow)]
    assert all(r.ok for r in runs)
    assert np.max(np.abs(runs[0].theta_rad - runs[1].theta_rad)) > 1e-6


@pytest.mark.parametrize(
    ("design", "words"),
    [
        ({"pole_band_per_s": [-0.5, -300.0]}, ["design.pole_band_per_s", "re_min < re_max < 0"]),
        ({"gamma_max_factor": 0.5}, ["design.gamma_max_factor", "greater than 1"]),
        ({"h2_weight_sigma": -1.0}, ["design.h2_weight_sigma", "greater than or equal to 0"]),
        ({"rho": 2.0}, ["design.rho", "unknown field"]),
    ],
)
def test_bad_design_options_are_refused_in_one_line(design, words):
    with pytest.raises(ScenarioError) as info:
        _scenario(design)
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word in message


def test_shipped_scenarios_keep_the_defaults():
    for path in sorted(SCENARIOS.glob("*.yaml")):
        assert parse_scenario(yaml.safe_load(path.read_text())).design.overrides() == {}, path.name
