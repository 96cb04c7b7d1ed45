"""A sweep's tally with made-up KPIs, no member run: for the report's figures, whose content must follow from
numbers a test chose."""

import numpy as np

from millsim.scenario import load_scenario
from millsim.schedule import load_schedule
from millsim.sweep.definition import parse_sweep
from millsim.sweep.members import MemberOutcome
from millsim.sweep.plan import plan_sweep
from millsim.sweep.summary import SweepTally
from tests.conftest import SCENARIOS, SCHEDULES

VARY = ["stands.deformation_resistance_mpa=±20%", "strip.youngs_modulus_mpa=±30%", "control_delay_periods=0..1"]
KPIS = ("theta_rms_deg", "theta_peak_deg", "sigma_rms_mpa", "sigma_peak_mpa")


def failing_corner(u: np.ndarray) -> np.ndarray:
    """The members that fail under a failing controller: high deformation resistance, low Young's modulus."""
    return (u[:, 0] > 0.6) & (u[:, 1] < 0.5)


def synthetic_tally(samples=40, controllers=("pid", "hinf", "ismc-h2hinf"), failing=("hinf",)) -> SweepTally:
    """Members whose KPIs rise with their index (looper 4 worse than looper 2, each controller on its own scale),
    so no two members' points coincide; under ``failing`` the members of ``failing_corner`` diverged."""
    definition = parse_sweep(
        {"name": "t", "scenario": "paper-fig5", "vary": VARY, "samples": samples, "controllers": list(controllers)}
    )
    scenario = load_scenario(SCENARIOS / "paper-fig5.yaml")
    plan = plan_sweep(definition, scenario, load_schedule(SCHEDULES / "paper-table2.yaml"))
    corner = failing_corner(plan.unit_cube())
    tally = SweepTally(plan, plan.draws())
    outcomes = []
    for m in range(samples):
        for c, name in enumerate(controllers):
            if name in failing and corner[m]:
                outcomes.append(MemberOutcome(m, name, "diverged", "diverged at t = 1 s", None))
                continue
            level = (1 + c) * (1 + m / samples)
            loopers = {
                n: {kpi: scale * level * (1 + k) for k, kpi in enumerate(KPIS)} for n, scale in (("2", 0.5), ("4", 1.0))
            }
            outcomes.append(MemberOutcome(m, name, "ok", "", {"loopers": loopers}))
    tally.add(outcomes)
    return tally
