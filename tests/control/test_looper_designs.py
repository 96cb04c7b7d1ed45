"""Every shipped design at every looper of every shipped schedule: stable with a period of delay, and the
mixed design ahead of the tuned PID on the paper's H-infinity criterion (issue 11, "What must hold"); and
the nonlinear engine with computation delay agreeing with the linear prediction of ``millsim.control.delay``.

The designs are made at each looper's own trim, as the engine makes them, and for the paper's looper also
at Table 2's printed speeds, where ``millsim synth`` makes them. Cold, the 25 operating points cost about
25 PID tunings (0.5-1.2 s each) and 100 LMI designs (0.1-0.5 s each) on a 2-core VM.
"""

import functools

import numpy as np
import pytest

from millsim.control.base import PAPER_C, PAPER_H, ControllerOptions, design_controller
from millsim.control.delay import spectral_radius_delayed
from millsim.control.hinf import closed_loop
from millsim.control.norms import hinf_norm
from millsim.control.pid import tune_pid
from millsim.control.pid_schemes import pid_gain_matrix, pid_start_gains
from millsim.physics.linearize import looper_model
from millsim.physics.trim import isolated_looper, printed_operating_point, trim_mill
from millsim.schedule import load_schedule, to_params
from millsim.sim import kernel
from millsim.sim.engine import Simulation
from millsim.units import CM_S, DEG, KNM, MPA
from tests.conftest import SCHEDULES

pytestmark = pytest.mark.slow

SHIPPED = ("paper-table2", "thin", "medium", "thick")
DESIGNS = ("pid", "hinf", "ismc-hinf", "h2hinf", "ismc-h2hinf")
BAND = ControllerOptions().pole_band_per_s
# where the PID's fixed start leaves a pole slower than the -1/3 1/s limit, so the tuning starts from doubled gains
PID_SLOW_START = [("paper-table2", 1), ("medium", 1), ("thick", 1)]


def _points(names=("pid",)):
    """(schedule, looper, operating point, design) cases."""
    where = [(schedule, looper, "trim") for schedule in SHIPPED for looper in range(1, 7)]
    for schedule, looper, at in where + [("paper-table2", 4, "printed")]:
        for name in names:
            suffix = "" if at == "trim" else f"-{at}"
            yield pytest.param(schedule, looper, at, name, id=f"{schedule}-{looper}{suffix}-{name}")


@functools.cache
def _segment(schedule_name, looper):
    return isolated_looper(to_params(load_schedule(SCHEDULES / f"{schedule_name}.yaml")), looper)


@functools.cache
def _model(schedule_name, looper, at):
    schedule = load_schedule(SCHEDULES / f"{schedule_name}.yaml")
    segment = _segment(schedule_name, looper)
    op = trim_mill(segment)
    x = op.x
    if at == "printed":
        printed = schedule.paper_operating_point
        x = printed_operating_point(segment, op, printed.upstream_roll_speed_m_s, printed.downstream_roll_speed_m_s)
    return looper_model(segment, x, op.u)


def _gamma(model, K):
    """``||T_zw||_inf`` on the paper's z under ``u = K x``, by the same routine for every controller."""
    loop = closed_loop(model.A, model.B, model.D, PAPER_C, PAPER_H, K)
    return hinf_norm(loop.A, loop.B, loop.C)


@pytest.mark.parametrize(("schedule", "looper", "at", "name"), list(_points()))
def test_mixed_design_beats_the_pid_criterion_inside_its_band(schedule, looper, at, name):
    model = _model(schedule, looper, at)
    mixed = design_controller("h2hinf", model)
    poles = np.linalg.eigvals(model.A + model.B @ mixed.K).real
    assert BAND[0] <= poles.min() and poles.max() <= BAND[1]
    assert spectral_radius_delayed(model, mixed, 1e-3, 1) < 1.0
    assert mixed.gamma == pytest.approx(_gamma(model, mixed.K), rel=1e-9)
    assert mixed.gamma < _gamma(model, design_controller(name, model).K)


@pytest.mark.parametrize(("schedule", "looper"), PID_SLOW_START)
def test_the_pid_tunes_where_its_fixed_start_is_too_slow(schedule, looper):
    model = _model(schedule, looper, "trim")
    start = np.linalg.eigvals(model.A + model.B @ pid_gain_matrix("pid", pid_start_gains(model.A, "pid")))
    assert -1.0 / 3.0 < start.real.max() < 0.0  # stable but too slow: halving the gains would slow it further
    tuning = tune_pid(model.A, model.B, "pid")
    poles = np.linalg.eigvals(model.A + model.B @ tuning.K)
    assert poles.real.min() >= -1000.0 and poles.real.max() <= -1.0 / 3.0
    assert max(tuning.robustness["ms_atr"], tuning.robustness["ms_asr"]) <= tuning.robustness["ms_limit"]


@pytest.mark.parametrize(("schedule", "looper", "at", "name"), list(_points(DESIGNS)))
def test_every_design_is_stable_with_one_period_of_delay(schedule, looper, at, name):
    model = _model(schedule, looper, at)
    assert spectral_radius_delayed(model, design_controller(name, model), 1e-3, 1) < 1.0


def _decay_after_a_pulse(segment, controller, delay_periods):
    """Run the isolated looper 3 s with ``delay_periods`` of computation delay, w_omega = 0.5 kN*m and
    w_xi = 0.4 cm/s from 0.1 to 0.3 s; the largest deviation |theta - theta_r| (deg) + |sigma - sigma_r| (MPa)
    over the last second over that over the second after the pulse, or inf if the strip went slack or the
    state diverged first."""
    sim = Simulation(segment, [controller], control_delay_periods=delay_periods)
    lay = sim.layout
    dist = np.zeros((3000, lay.n_disturbances))
    dist[100:300, lay.w_omega], dist[100:300, lay.w_xi] = 0.5 * KNM, 0.4 * CM_S
    block = sim.advance(dist)
    if sim.status != kernel.OK:
        return np.inf
    theta, sigma = block.x[:, lay.theta][:, 0], block.x[:, lay.sigma][:, 0]
    deviation = (
        np.abs(theta - segment.loopers.theta_ref_rad[0]) / DEG + np.abs(sigma - segment.loopers.sigma_ref_pa[0]) / MPA
    )
    assert deviation[300:1300].max() > 0.05  # the pulse moved the looper: a decay is not of a flat line
    return deviation[2000:].max() / deviation[300:1300].max()


def _trim_points(names):
    return [p for p in _points(names) if p.values[2] == "trim"]


@pytest.mark.parametrize("delay_periods", [1, 4])
@pytest.mark.parametrize(("schedule", "looper", "at", "name"), _trim_points(DESIGNS))
def test_the_nonlinear_run_with_delay_does_what_the_linear_loop_predicts(schedule, looper, at, name, delay_periods):
    """Stable by the spectral radius: the run decays (to under a fifth within 3 s); unstable: it grows until
    the strip goes slack or the state diverges. At one period every design must be stable."""
    model = _model(schedule, looper, at)
    controller = design_controller(name, model)
    stable = spectral_radius_delayed(model, controller, 1e-3, delay_periods) < 1.0
    ratio = _decay_after_a_pulse(_segment(schedule, looper), controller, delay_periods)
    assert (ratio < 0.2) if stable else (ratio > 5.0)
    assert stable or delay_periods > 1
