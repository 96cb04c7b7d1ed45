"""The compiled kernel against its readable references: the numpy plant rhs and the numpy controllers
(millsim.control.mill_controller, eqs 24-26), one mill or many side by side."""

import numpy as np
import pytest

from millsim.control.mill_controller import MillController
from millsim.physics.mill import layout_of, rhs
from millsim.physics.trim import isolated_looper, trim_mill
from millsim.runner import design_loopers
from millsim.scenario import ControllerSet
from millsim.schedule import load_schedule, to_params
from millsim.sim import kernel, slots
from millsim.sim.engine import Simulation
from millsim.sim.tables import pack_plant
from millsim.units import DEG
from tests.conftest import SCHEDULES


def _random_columns(p, n_members, rng):
    """States, inputs and disturbances around the trim, one column per member."""
    op = trim_mill(p)
    lay = layout_of(p)
    x = op.x[:, None] * (1 + 0.05 * rng.standard_normal((op.x.size, n_members)))
    x[lay.omega] = 0.1 * rng.standard_normal((lay.n_loopers, n_members))
    u = op.u[:, None] * (1 + 0.02 * rng.standard_normal((op.u.size, n_members)))
    d = np.zeros((lay.n_disturbances, n_members))
    d[lay.w_omega] = 200 * rng.standard_normal((lay.n_loopers, n_members))
    d[lay.w_xi] = 0.01 * rng.standard_normal((lay.n_loopers, n_members))
    d[lay.e_t] = 100 * rng.standard_normal((lay.n_loopers, n_members))
    d[lay.e_v] = 0.01 * rng.standard_normal((lay.n_stands, n_members))
    d[lay.delta_h] = 1e-5 * rng.standard_normal((lay.n_stands, n_members))
    d[lay.delta_k] = 5e6 * rng.standard_normal((lay.n_stands, n_members))
    return x, u, d


@pytest.mark.parametrize("schedule", ["paper-table2.yaml", "thin.yaml", "medium.yaml"])
@pytest.mark.parametrize("n_members", [1, 13])
def test_fast_rhs_matches_the_reference_for_every_member(schedule, n_members):
    p = to_params(load_schedule(SCHEDULES / schedule))
    x, u, d = _random_columns(p, n_members, np.random.default_rng(7))
    fast = np.empty_like(x)
    kernel.plant_rhs(x, u, d, pack_plant(p), fast)  # 13 members: chunks of several, the last one part-filled
    for b in range(n_members):
        ref = rhs(0.0, x[:, b], u[:, b], d[:, b], p)
        np.testing.assert_allclose(fast[:, b], ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))


def test_fast_rhs_of_the_isolated_looper(paper_params):
    p = isolated_looper(paper_params, 4)
    x, u, d = _random_columns(p, 5, np.random.default_rng(8))
    fast = np.empty_like(x)
    kernel.plant_rhs(x, u, d, pack_plant(p), fast)
    for b in range(5):
        ref = rhs(0.0, x[:, b], u[:, b], d[:, b], p)
        np.testing.assert_allclose(fast[:, b], ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))


@pytest.mark.parametrize("delays", [(0,) * 6, (1,) * 6, (2, 0, 4, 1, 3, 1)], ids=["no-delay", "delay-1", "mixed"])
def test_controllers_match_their_numpy_reference(medium_params, delays):
    p = medium_params
    mixed = ControllerSet(label="mixed", default="ismc-hinf", loopers={2: "hinf", 4: "pid"})
    sim = Simulation(p, design_loopers(p, mixed), cascade=True)
    m = p.n_loopers
    sim.bank.torque_max[1] = sim.bank.torque_ff[1] + 50.0  # a clamp that bites
    sim.limit_speed_correction(p.looper_numbers[3], 0.002)
    sim.bank.delay_periods[:] = delays
    reference = MillController(sim.controllers, sim.bank)
    rng = np.random.default_rng(11)
    x = sim.op.x.copy()
    u, u0, u1, s = np.empty(2 * m + 1), np.empty((m, 2)), np.empty((m, 2)), np.empty((m, 2))
    for k in range(300):
        if k == 120:
            sim.lose_angle_sensor(p.looper_numbers[0])
        if k == 200:  # the feed-forward moves while commands wait in the queues
            sim.set_setpoint(p.looper_numbers[2], sigma_pa=sim.bank.sigma_ref[2] + 0.5e6)
        x = x + sim.op.x * 2e-4 * rng.standard_normal(x.size)
        kernel.control_step(x, sim.cs, sim.bank, 1e-3, u, u0, u1, s)
        expected = reference.step(x, 1e-3)
        for got, want in zip((u, u0, u1, s), (expected.u, expected.u0, expected.u1, expected.s)):
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * max(1.0, np.max(np.abs(want))))
    assert np.max(np.abs(s)) > 0.01  # the sliding surfaces moved off zero: the comparison is not trivial


def test_a_delayed_command_acts_that_many_periods_later(medium_params):
    """The references acting at period k + d are those computed at k, on the feed-forward of k + d."""
    p = medium_params
    controllers = design_loopers(p, ControllerSet(label="h", default="hinf"))
    m = p.n_loopers
    rng = np.random.default_rng(5)
    states = [trim_mill(p).x * (1 + 1e-3 * rng.standard_normal(5 * m + 1)) for _ in range(8)]
    outputs = {}
    for d in (0, 3):
        sim = Simulation(p, controllers, control_delay_periods=d)
        u, u0, u1, s = np.empty(2 * m + 1), np.empty((m, 2)), np.empty((m, 2)), np.empty((m, 2))
        outputs[d] = []
        for x in states:
            kernel.control_step(x, sim.cs, sim.bank, 1e-3, u, u0, u1, s)
            outputs[d].append((u.copy(), u0.copy()))
    ff = sim.op.u
    for k in range(8):
        u_now, u0_now = outputs[3][k]
        np.testing.assert_array_equal(u0_now, outputs[0][k][1])  # the controller computes what it would without delay
        want = outputs[0][k - 3][0] if k >= 3 else ff  # until the first command arrives, the trim acts
        np.testing.assert_allclose(u_now, want, rtol=1e-14, atol=0.0)
    assert np.ptp([outputs[0][k][0][0] for k in range(8)]) > 1.0  # the commands differ from period to period


def test_looper_state_is_the_controllers_view(medium_params):
    sim = Simulation(medium_params, design_loopers(medium_params, ControllerSet(label="h", default="hinf")))
    sim.x[2] += 2 * DEG
    sim.cs[2, slots.CS_Q] = 0.3
    xj = kernel.looper_state(sim.x, sim.cs, sim.bank, 2)
    assert xj[0] == 0.3 and xj[1] == pytest.approx((sim.x[2] - sim.bank.theta_ref[2]) / DEG)
