"""The sampled, delayed looper loop: against the engine it models and against shared/control-notes.md."""

from dataclasses import replace

import numpy as np
import pytest

from millsim.control.base import ControllerOptions, design_controller
from millsim.control.delay import SampledLoop, sampled_loop, spectral_radius_delayed
from millsim.errors import SynthesisError
from millsim.physics.linearize import looper_model
from millsim.physics.mill import layout_of
from millsim.physics.trim import isolated_looper, trim_mill
from millsim.sim.engine import Simulation
from millsim.units import DEG, KNM, MPA

PERIOD_S = 1e-3


@pytest.fixture(scope="module")
def paper_looper(paper_params):
    """Looper 4 of Table 2 alone, at its trim (as the engine runs it), and its 7-state model."""
    segment = isolated_looper(paper_params, 4)
    op = trim_mill(segment)
    return segment, op, looper_model(segment, op.x, op.u)


# measured on main at 8cfc74a by a different implementation (shared/control-notes.md, "Delay")
@pytest.mark.parametrize(("name", "expected"), [("pid", 0.9958), ("hinf", 0.9995)])
def test_one_period_of_delay_matches_the_control_notes(paper_looper, name, expected):
    model = paper_looper[2]
    assert spectral_radius_delayed(model, design_controller(name, model), PERIOD_S, 1) == pytest.approx(
        expected, abs=1e-4
    )


def test_poles_near_minus_900_are_destabilised_by_one_period(paper_looper):
    # the control-notes' "mixed, <= 2 gamma*" design class: poles allowed to -1000 1/s
    model = paper_looper[2]
    fast = design_controller("h2hinf", model, replace(ControllerOptions(), pole_band_per_s=(-1000.0, -0.5)))
    assert np.min(np.linalg.eigvals(model.A + model.B @ fast.K).real) < -800.0
    assert spectral_radius_delayed(model, fast, PERIOD_S, 0) < 1.0
    assert spectral_radius_delayed(model, fast, PERIOD_S, 1) > 1.002


def _engine_deviation(segment, op, controller, dx, n_periods):
    """theta and sigma deviations (deg, MPa) of the nonlinear engine started at ``op.x + dx``, no disturbance."""
    lay = layout_of(segment)
    sim = Simulation(segment, [controller], period_s=PERIOD_S)
    sim.x = op.x + dx
    block = sim.advance(np.zeros((n_periods, lay.n_disturbances)))
    theta, sigma = block.x[:, lay.theta][:, 0], block.x[:, lay.sigma][:, 0]
    return np.column_stack([(theta - op.x[lay.theta][0]) / DEG, (sigma - op.x[lay.sigma][0]) / MPA])


def _linear_deviation(loop, controller, x0, n_periods):
    """theta and sigma of ``z_{k+1} = Phi z_k`` from the augmented state ``x0`` (paper units), the sliding
    surface started at s = 0 as the kernel starts it."""
    names = loop.states
    z = np.zeros(len(names))
    for i, name in enumerate(("q", "theta", "omega", "p", "sigma", "T_u", "V_R")):
        if name in names:
            z[names.index(name)] = x0[i]
    if controller.sliding:  # r_{-1}, G A x_{-1}, K x_{-1} such that r_0 = G x_0
        G = np.linalg.pinv(controller.B)
        for c in range(2):
            z[names.index(f"r{c}[k-1]")] = (G @ x0)[c]
            z[names.index(f"GAx{c}[k-1]")] = -(G @ controller.A @ x0)[c]
    out = []
    for _ in range(n_periods):
        out.append([z[names.index("theta")], z[names.index("sigma")]])
        z = loop.Phi @ z
    return np.array(out)


@pytest.mark.parametrize("name", ["pid", "hinf", "ismc-h2hinf"])
def test_without_delay_it_is_the_engine_linearised(paper_looper, name):
    segment, op, model = paper_looper
    controller = design_controller(name, model)
    lay = layout_of(segment)
    amplitude = 1e-3  # deg, MPa, kN*m: small enough that the engine's nonlinearity is below 1e-4 of it
    dx = np.zeros_like(op.x)
    dx[lay.theta], dx[lay.sigma], dx[lay.torque] = amplitude * DEG, amplitude * MPA, amplitude * KNM
    x0 = amplitude * np.array([0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0])
    engine = _engine_deviation(segment, op, controller, dx, 300)
    same = _linear_deviation(sampled_loop(model, controller, PERIOD_S, 0), controller, x0, 300)
    late = _linear_deviation(sampled_loop(model, controller, PERIOD_S, 1), controller, x0, 300)
    scale = np.max(np.abs(engine))
    assert np.max(np.abs(engine - same)) < 2e-4 * scale
    assert np.max(np.abs(engine - late)) > 1e-3 * scale  # and a period of delay is a different loop


def test_an_integrator_the_controller_does_not_read_is_no_loop_mode(paper_looper):
    # pid-angle-only has no tension integral: p would add an eigenvalue of exactly 1
    model = paper_looper[2]
    controller = design_controller("pid-angle-only", model)
    assert not np.any(controller.K[:, 3])
    loop = sampled_loop(model, controller, PERIOD_S, 1)
    assert "p" not in loop.states and "q" in loop.states
    assert loop.spectral_radius < 1.0


def test_the_loop_has_a_state_per_delayed_command_and_sliding_memory(paper_looper):
    model = paper_looper[2]
    plain = sampled_loop(model, design_controller("h2hinf", model), PERIOD_S, 2)
    sliding = sampled_loop(model, design_controller("ismc-h2hinf", model), PERIOD_S, 2)
    assert isinstance(plain, SampledLoop)
    assert plain.Phi.shape == (7 + 2 * 2,) * 2  # plant, q, p, two delayed commands of 2
    assert sliding.Phi.shape == (7 + 2 * 2 + 2 * 3 + 2 + 2,) * 2  # + nominal parts, surface, G A x
    assert len(sliding.states) == sliding.Phi.shape[0]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"period_s": 0.0}, "period_s"), ({"delay_periods": -1}, "delay_periods"), ({"delay_periods": 1.5}, "delay")],
)
def test_bad_arguments_are_refused(paper_looper, kwargs, match):
    model = paper_looper[2]
    with pytest.raises(SynthesisError, match=match):
        sampled_loop(model, design_controller("pid", model), **kwargs)
