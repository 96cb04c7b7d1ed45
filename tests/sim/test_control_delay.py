"""The computation delay option, by every door: scenarios, the engine and the live mill's settings refuse
what the kernel cannot queue with one line, and a scenario's delay reaches the run."""

import numpy as np
import pytest
import yaml

from millsim.errors import ScenarioError
from millsim.runner import run_scenario
from millsim.scenario import load_scenario, parse_scenario
from millsim.schedule import load_schedule
from millsim.sim.engine import Simulation
from millsim.sim.slots import MAX_DELAY_PERIODS
from services.settings import SettingsError, load_settings
from tests.conftest import SCENARIOS, SCHEDULES

BAD = [-1, MAX_DELAY_PERIODS + 1, 1.5, True, "one"]


def _scenario_doc(**fields):
    doc = yaml.safe_load((SCENARIOS / "matched-bias.yaml").read_text())
    return {**doc, **fields}


@pytest.mark.parametrize("value", BAD)
def test_a_scenario_refuses_a_delay_the_kernel_cannot_queue(value):
    with pytest.raises(ScenarioError, match=r"^control_delay_periods: ") as err:
        parse_scenario(_scenario_doc(control_delay_periods=value))
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("value", BAD)
def test_the_engine_refuses_it_too(paper_params, value):
    from millsim.physics.trim import isolated_looper
    from millsim.runner import design_loopers
    from millsim.scenario import ControllerSet

    p = isolated_looper(paper_params, 4)
    controllers = design_loopers(p, ControllerSet(label="h", default="hinf"))
    with pytest.raises(ScenarioError, match=rf"^control_delay_periods: .* from 0 to {MAX_DELAY_PERIODS}$"):
        Simulation(p, controllers, control_delay_periods=value)


@pytest.mark.parametrize("value", [-1, MAX_DELAY_PERIODS + 1])
def test_the_live_settings_refuse_it_in_one_line(value):
    with pytest.raises(SettingsError, match=rf"^setting control_delay_periods={value}: ") as err:
        load_settings(control_delay_periods=value)
    assert "\n" not in str(err.value)
    assert load_settings(control_delay_periods=MAX_DELAY_PERIODS).control_delay_periods == MAX_DELAY_PERIODS


def test_a_scenarios_delay_reaches_its_run():
    scenario = load_scenario(SCENARIOS / "matched-bias.yaml").model_copy(update={"duration_s": 2.0})
    schedule = load_schedule(SCHEDULES / scenario.schedule)
    controller_set = next(c for c in scenario.controller_sets() if c.label == "ismc-hinf")
    runs = {
        d: run_scenario(scenario.model_copy(update={"control_delay_periods": d}), schedule, controller_set)
        for d in (0, 2)
    }
    torque = {d: r.torque_ref_nm[:, 0] for d, r in runs.items()}
    # the same commands are computed from nearly the same states; the delayed ones act two periods later
    k = np.argmax(np.abs(np.diff(torque[0])) > 1.0)
    assert k > 0 and torque[2][k + 2] - torque[2][k + 1] == pytest.approx(torque[0][k] - torque[0][k - 1], rel=0.05)
    assert not np.allclose(torque[0], torque[2])


@pytest.mark.parametrize(("name", "delay"), [("ismc-hinf", 2), ("ismc-h2hinf", 1), ("h2hinf", 3), ("pid", 1)])
def test_a_small_deviation_follows_the_linear_sampled_loop_of_the_delay_analysis(paper_params, name, delay):
    """The engine with delay, from a small angle offset, against ``millsim.control.delay.sampled_loop`` iterated
    (which says what u_nom the ISMC integrates): the same trajectory to linearisation and RK4 error."""
    from millsim.control.base import design_controller
    from millsim.control.delay import sampled_loop
    from millsim.physics.linearize import looper_model
    from millsim.physics.trim import isolated_looper, trim_mill
    from millsim.units import DEG

    p = isolated_looper(paper_params, 4)
    op = trim_mill(p)
    model = looper_model(p, op.x, op.u)
    controller = design_controller(name, model)
    loop = sampled_loop(model, controller, 1e-3, delay)
    offset_deg, n = 1e-3, 400
    sim = Simulation(p, [controller], control_delay_periods=delay)
    sim.x[sim.layout.theta] += offset_deg * DEG
    engine = (sim.advance(np.zeros((n, sim.layout.n_disturbances))).x[:, sim.layout.theta][:, 0] - op.x[0]) / DEG
    z = np.zeros(loop.Phi.shape[0])
    z[loop.states.index("theta")] = offset_deg
    if controller.sliding:  # the surface starts at s = 0, as the kernel starts it: r_0 = G x_0
        G = np.linalg.pinv(controller.B)
        x0 = np.zeros(7)
        x0[1] = offset_deg
        r0 = G @ x0 - 0.5e-3 * (G @ controller.A @ x0)
        for c in range(2):
            z[loop.states.index(f"r{c}[k-1]")] = r0[c]
    linear = []
    for _ in range(n):
        linear.append(z[loop.states.index("theta")])
        z = loop.Phi @ z
    assert np.ptp(linear) > 0.5 * offset_deg  # the loop moved the looper: the comparison is not of constants
    # 1e-8 deg here; an ISMC integrating the command computed instead of the one that acted is off by 3e-6
    np.testing.assert_allclose(engine, linear, rtol=0, atol=1e-4 * offset_deg)
