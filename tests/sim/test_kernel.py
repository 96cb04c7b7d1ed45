"""The compiled kernel against readable references: the numpy plant rhs, numpy's sin/cos, and a plain
numpy implementation of the sampled controllers (eqs 24-26), one mill or many side by side."""

import numpy as np
import pytest

from millsim.physics.mill import layout_of, rhs
from millsim.physics.trim import isolated_looper, trim_mill
from millsim.runner import design_loopers
from millsim.scenario import ControllerSet
from millsim.schedule import load_schedule, to_params
from millsim.sim import kernel, slots
from millsim.sim.engine import Simulation, pack_plant
from millsim.units import CM_S, DEG, KNM, MPA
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


class NumpyControllers:
    """The sampled looper controllers written plainly: u = u0 + u1, u0 = K x (eq 24), the ISMC term of
    eqs (25)-(26) with the full 7-state integral, clamps and the speed cascade."""

    def __init__(self, bank, controllers):
        self.b, self.m = bank, len(controllers)
        m = self.m
        self.a_nom, self.b_nom = [c.A for c in controllers], [c.B for c in controllers]
        self.q, self.p, self.theta_est = np.zeros(m), np.zeros(m), np.zeros(m)
        self.r, self.x_prev = np.zeros((m, 7)), np.zeros((m, 7))
        self.u_nom, self.started = np.zeros((m, 2)), np.zeros(m, dtype=bool)

    def step(self, x, period):
        b, m = self.b, self.m
        u, u0, u1, s = np.empty(2 * m + 1), np.zeros((m, 2)), np.zeros((m, 2)), np.zeros((m, 2))
        rel = 0.0
        for j in range(m - 1, -1, -1):
            if not b.angle_lost[j]:
                self.theta_est[j] = x[j]
            xj = np.array(
                [
                    self.q[j],
                    (self.theta_est[j] - b.theta_ref[j]) / DEG,
                    x[m + j] / DEG,
                    self.p[j],
                    (x[2 * m + j] + b.sigma_bias[j] - b.sigma_ref[j]) / MPA,
                    (x[3 * m + j] - b.torque_ff[j]) / KNM,
                    (x[4 * m + j] - b.speed_ff[j]) / CM_S,
                ]
            )
            u0[j] = b.gain[j] @ xj
            if b.sliding[j]:
                if not self.started[j]:
                    self.r[j], self.started[j] = xj, True
                else:
                    self.r[j] += period * (
                        self.a_nom[j] @ (0.5 * (self.x_prev[j] + xj)) + self.b_nom[j] @ self.u_nom[j]
                    )
                s[j] = b.g_proj[j] @ (xj - self.r[j])
                u1[j] = -b.rho[j] * s[j] / (np.linalg.norm(s[j]) + b.epsilon[j])
            else:
                self.started[j] = False
            torque = np.clip(b.torque_ff[j] + (u0[j, 0] + u1[j, 0]) * KNM, b.torque_min[j], b.torque_max[j])
            corr = np.clip((u0[j, 1] + u1[j, 1]) * CM_S, -b.speed_corr_limit[j], b.speed_corr_limit[j])
            applied = corr / b.speed_ff[j] + (rel if b.cascade[0] else 0.0)
            rel = applied if b.cascade[0] else 0.0
            u[j], u[m + j] = torque, b.speed_ff[j] * (1.0 + applied)
            self.u_nom[j] = [(torque - b.torque_ff[j]) / KNM - u1[j, 0], b.speed_ff[j] * applied / CM_S - u1[j, 1]]
            self.x_prev[j] = xj
            self.q[j] += period * xj[1]
            self.p[j] += period * xj[4]
            self.theta_est[j] += period * x[m + j]
        u[2 * m] = b.speed_ff[m]
        return u, u0, u1, s


def test_controllers_match_a_plain_numpy_implementation(medium_params):
    p = medium_params
    mixed = ControllerSet(label="mixed", default="ismc-hinf", loopers={2: "hinf", 4: "pid"})
    sim = Simulation(p, design_loopers(p, mixed), cascade=True)
    m = p.n_loopers
    sim.bank.torque_max[1] = sim.bank.torque_ff[1] + 50.0  # a clamp that bites
    sim.limit_speed_correction(p.looper_numbers[3], 0.002)
    reference = NumpyControllers(sim.bank, sim.controllers)
    rng = np.random.default_rng(11)
    x = sim.op.x.copy()
    u, u0, u1, s = np.empty(2 * m + 1), np.empty((m, 2)), np.empty((m, 2)), np.empty((m, 2))
    for k in range(300):
        if k == 120:
            sim.lose_angle_sensor(p.looper_numbers[0])
        x = x + sim.op.x * 2e-4 * rng.standard_normal(x.size)
        kernel.control_step(x, sim.cs, sim.bank, 1e-3, u, u0, u1, s)
        expected = reference.step(x, 1e-3)
        for got, want in zip((u, u0, u1, s), expected):
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * max(1.0, np.max(np.abs(want))))
    assert np.max(np.abs(s)) > 0.01  # the sliding surfaces moved off zero: the comparison is not trivial


def test_looper_state_is_the_controllers_view(medium_params):
    sim = Simulation(medium_params, design_loopers(medium_params, ControllerSet(label="h", default="hinf")))
    sim.x[2] += 2 * DEG
    sim.cs[2, slots.CS_Q] = 0.3
    xj = kernel.looper_state(sim.x, sim.cs, sim.bank, 2)
    assert xj[0] == 0.3 and xj[1] == pytest.approx((sim.x[2] - sim.bank.theta_ref[2]) / DEG)
