"""The compiled engine against things it did not write: the numpy reference rhs and scipy's solve_ivp."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from millsim.physics.mill import layout_of, rhs
from millsim.physics.trim import isolated_looper
from millsim.runner import build_mill, design_loopers
from millsim.scenario import load_scenario
from millsim.schedule import load_schedule
from millsim.signals import DisturbanceTable
from millsim.sim import kernel
from millsim.sim.engine import Simulation
from millsim.sim.reference import integrate_reference
from millsim.sim.tables import pack_plant
from millsim.units import DEG, MPA
from tests.conftest import SCENARIOS, SCHEDULES


def _fast_rhs(x, u, d, p):
    out = np.empty((x.size, 1))
    kernel.plant_rhs(x.reshape(-1, 1), u.reshape(-1, 1), d.reshape(-1, 1), pack_plant(p), out)
    return out[:, 0]


@pytest.mark.parametrize("schedule", ["paper-table2.yaml", "thin.yaml", "thick.yaml"])
def test_fast_rhs_matches_the_reference(schedule):
    from millsim.physics.trim import trim_mill
    from millsim.schedule import to_params

    p = to_params(load_schedule(SCHEDULES / schedule))
    op = trim_mill(p)
    lay = layout_of(p)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = op.x * (1 + 0.05 * rng.standard_normal(op.x.size))
        x[lay.omega] = 0.1 * rng.standard_normal(lay.n_loopers)
        u = op.u * (1 + 0.02 * rng.standard_normal(op.u.size))
        d = np.zeros(lay.n_disturbances)
        d[lay.w_omega] = 200 * rng.standard_normal(lay.n_loopers)
        d[lay.w_xi] = 0.01 * rng.standard_normal(lay.n_loopers)
        d[lay.delta_h] = 1e-5 * rng.standard_normal(lay.n_stands)
        d[lay.delta_k] = 5e6 * rng.standard_normal(lay.n_stands)
        ref = rhs(0.0, x, u, d, p)
        fast = _fast_rhs(x, u, d, p)
        assert np.allclose(fast, ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))


def _closed_loop(scenario_file, label, seconds, delay_periods=0):
    scenario = load_scenario(SCENARIOS / scenario_file)
    p = build_mill(scenario, load_schedule(SCHEDULES / scenario.schedule))
    cs = next(c for c in scenario.controller_sets() if c.label == label)
    controllers = design_loopers(p, cs)
    make = lambda: Simulation(p, controllers, period_s=scenario.control_period_s, control_delay_periods=delay_periods)
    dist = DisturbanceTable(scenario, p, make().op, scenario.seed).block(
        0, int(round(seconds / scenario.control_period_s))
    )
    return make, dist


def _compare_with_solve_ivp(make, dist):
    fast = make()
    block = fast.advance(dist)
    ref = make()
    states = integrate_reference(ref, dist)
    lay = fast.layout
    d_sigma = np.max(np.abs(block.x[:, lay.sigma] - states[:, lay.sigma])) / MPA
    d_theta = np.max(np.abs(block.x[:, lay.theta] - states[:, lay.theta])) / DEG
    return d_sigma, d_theta, block


@pytest.mark.slow
@pytest.mark.parametrize("delay_periods", [0, 1])
def test_single_looper_engine_matches_solve_ivp_over_10_s(delay_periods):
    make, dist = _closed_loop("paper-fig5.yaml", "ismc-hinf", 10.0, delay_periods)
    d_sigma, d_theta, block = _compare_with_solve_ivp(make, dist)
    assert d_sigma <= 1e-3 and d_theta <= 1e-3
    # the run was disturbed: the comparison is not of two flat lines
    assert np.ptp(block.x[:, 2]) / MPA > 0.5


@pytest.mark.slow
def test_coupled_engine_matches_solve_ivp_over_10_s():
    make, dist = _closed_loop("plantwide-paper.yaml", "ismc-hinf", 10.0)
    d_sigma, d_theta, _ = _compare_with_solve_ivp(make, dist)
    assert d_sigma <= 1e-3 and d_theta <= 1e-3


@pytest.mark.slow
def test_coupled_engine_with_one_period_of_delay_matches_solve_ivp():
    make, dist = _closed_loop("plantwide-paper.yaml", "ismc-hinf", 4.0, delay_periods=1)
    d_sigma, d_theta, block = _compare_with_solve_ivp(make, dist)
    assert d_sigma <= 1e-3 and d_theta <= 1e-3
    # the delay is in both: the same run without it differs by more than the tolerance
    undelayed, _ = _closed_loop("plantwide-paper.yaml", "ismc-hinf", 4.0)
    sigma = make().layout.sigma
    assert np.max(np.abs(undelayed().advance(dist).x - block.x)[:, sigma]) / MPA > 1e-2


def test_segment_is_the_papers_single_looper(paper_params):
    seg = isolated_looper(paper_params, 4)
    assert seg.n_stands == 2 and seg.looper_numbers == (4,)
    assert seg.entry_tension_pa == seg.exit_tension_pa == 8e6  # the neighbours' references, held


def test_the_reference_peer_starts_its_controllers_fresh_or_goes_on_with_its_own():
    from millsim.errors import MillsimError
    from millsim.sim.reference import reference_controller

    make, dist = _closed_loop("paper-fig5.yaml", "ismc-hinf", 0.2)
    ran = make()
    ran.advance(dist[:10])
    with pytest.raises(MillsimError, match="reference_controller: the simulation's controllers have run"):
        integrate_reference(ran, dist[10:20])
    whole, halves = make(), make()
    controller = reference_controller(halves)
    first = integrate_reference(halves, dist[:100], controller=controller)
    second = integrate_reference(halves, dist[100:], controller=controller)
    np.testing.assert_allclose(np.concatenate((first, second)), integrate_reference(whole, dist), rtol=1e-9)


def test_load_kernel_loads_the_specialisation_every_advance_runs():
    """In a fresh interpreter: after load_kernel the kernel has one compiled signature, and a run alone and a
    batch both advance on it (a second one would mean their first advance still paid a load or a compile)."""
    probe = """
import numpy as np
from millsim.sim import kernel
from millsim.sim.engine import load_kernel
from millsim.batch_runner import RunRequest, run_together
from millsim.runner import run_scenario
from millsim.scenario import ControllerSet, load_scenario
from millsim.schedule import load_schedule
load_kernel()
assert len(kernel.advance.signatures) == 1, kernel.advance.signatures
scenario = load_scenario("schedules/scenarios/paper-fig5.yaml").model_copy(update={"duration_s": 0.05})
schedule, pid = load_schedule("schedules/paper-table2.yaml"), ControllerSet(label="pid", default="pid")
run_scenario(scenario, schedule, pid, 0)
run_together([RunRequest(scenario, schedule, pid, seed) for seed in (0, 1)])
assert len(kernel.advance.signatures) == 1, kernel.advance.signatures
print("one")
"""
    root = Path(__file__).resolve().parents[2]
    command = [sys.executable, "-c", probe]
    out = subprocess.run(command, check=False, cwd=root, capture_output=True, text=True, timeout=300)  # asserted below
    assert out.returncode == 0 and out.stdout.strip() == "one", out.stderr[-2000:]
