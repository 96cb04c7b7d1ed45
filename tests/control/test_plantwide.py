"""Plant-wide designs on the coupled mill: the model they are made on, their structure, norms and delay margin."""

from dataclasses import replace

import numpy as np
import pytest

from millsim.control.base import PLANT_WIDE
from millsim.control.coupled import coupled_model, held_steady_state
from millsim.control.delay import sampled_plant_loop
from millsim.control.mill_controller import MillController
from millsim.control.plantwide import coupled_gamma, criterion_of, design_plant, plant_controllers
from millsim.errors import SynthesisError
from millsim.physics.linearize import looper_model, mill_model
from millsim.physics.mill import layout_of
from millsim.physics.trim import isolated_looper, trim_mill
from millsim.runner import design_looper, design_loopers
from millsim.scenario import ControllerSet
from millsim.schedule import load_schedule, to_params
from millsim.sim.engine import Simulation
from millsim.units import CM_S, DEG, MPA
from tests.conftest import SCHEDULES

PERIOD_S = 1e-3


@pytest.fixture(scope="module")
def medium(medium_params):
    return medium_params, trim_mill(medium_params)


def _mill(name):
    p = to_params(load_schedule(SCHEDULES / f"{name}.yaml"))
    return p, trim_mill(p)


def test_each_diagonal_block_is_that_loopers_isolated_model(medium):
    p, op = medium
    coupled = coupled_model(p, op)
    assert len(coupled.model.states) == 7 * 6 + 1 and coupled.model.states[-1] == "V_R_F7"
    for j, n in enumerate(p.looper_numbers):
        segment = isolated_looper(p, n)
        seg_op = trim_mill(segment)
        isolated = looper_model(segment, seg_op.x, seg_op.u)
        block = coupled.looper_block(j)
        for ours, theirs in ((block.A, isolated.A), (block.B, isolated.B), (block.D, isolated.D)):
            np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-12)
        assert block.states == isolated.states and block.units == isolated.units


def test_the_coupling_is_what_the_isolated_segment_holds_still(medium):
    p, op = medium
    coupled = coupled_model(p, op)
    A, states = coupled.model.A, coupled.model.states
    segment = isolated_looper(p, 1)
    seg_op = trim_mill(segment)
    full = mill_model(segment, seg_op.x, seg_op.u)  # the segment with its master stand F2
    # looper 1's tension moves with stand F2's speed, which looper 2 commands (the V_R of its block) ...
    downstream = A[states.index("sigma_1"), states.index("V_R_F2")]
    assert coupled.states_of(1)[6] == states.index("V_R_F2")
    assert downstream == pytest.approx(full.A[full.states.index("sigma_1"), full.states.index("V_R_F2")], rel=1e-9)
    # ... and with the neighbour's tension, through F2's slips
    assert A[states.index("sigma_1"), states.index("sigma_2")] != 0.0


@pytest.mark.parametrize("cascade", [False, True])
def test_the_command_map_is_what_the_controllers_send(medium, cascade):
    """``actuators`` against the numpy controllers of the kernel: looper 4 commands 1 cm/s; each stand's ASR
    reference moves by what the map says."""
    p, op = medium
    coupled = coupled_model(p, op, cascade)
    designs = [replace(c, K=np.zeros((2, 7))) for c in design_loopers(p, ControllerSet(label="h", default="hinf"))]
    designs[3].K[1, 1] = 1.0  # looper 4's speed command = its angle deviation in deg, in cm/s
    sim = Simulation(p, designs, cascade=cascade)
    x = op.x.copy()
    lay = layout_of(p)
    x[lay.theta][3] += 1.0 * DEG
    out = MillController(designs, sim.bank).step(x, PERIOD_S)
    moved_cm_s = (out.u[lay.speed_ref] - op.roll_speed_m_s) / CM_S
    expected = coupled.actuators[1::2, 2 * 3 + 1]  # each looper's own stand
    np.testing.assert_allclose(moved_cm_s[:-1], expected, rtol=1e-12, atol=1e-12)
    assert moved_cm_s[-1] == 0.0
    assert (np.count_nonzero(expected) == 4) == cascade  # with the cascade stands F1..F4 move, else F4 alone


@pytest.fixture(scope="module")
def medium_designs(medium):
    p, op = medium
    coupled = coupled_model(p, op)
    return coupled, {criterion: design_plant(coupled, criterion) for criterion in ("hinf", "h2hinf")}


@pytest.mark.parametrize("criterion", ["hinf", "h2hinf"])
def test_off_the_looper_blocks_the_gain_is_exactly_zero(medium_designs, criterion):
    coupled, designs = medium_designs
    K = designs[criterion].K
    mask = np.zeros_like(K, dtype=bool)
    for j in range(coupled.n_loopers):
        mask[np.ix_(coupled.inputs_of(j), coupled.states_of(j))] = True
    assert np.all(K[~mask] == 0.0)
    assert np.all(np.abs(K[mask]).reshape(coupled.n_loopers, -1).max(axis=1) > 0.0)  # every block works
    assert coupled_gamma(coupled, K) == pytest.approx(designs[criterion].gamma, rel=1e-9)


def test_each_loopers_command_depends_on_its_own_states_only(medium, medium_designs):
    """In the numpy twin of the kernel's controllers: move one looper's states, and only its command moves."""
    p, op = medium
    controllers = design_loopers(p, ControllerSet(label="p", default="plant-h2hinf"))
    sim = Simulation(p, controllers)
    lay = layout_of(p)
    at_trim = MillController(controllers, sim.bank).step(op.x, PERIOD_S).u0
    for j in range(p.n_loopers):
        x = op.x.copy()
        x[lay.theta][j] += 0.1 * DEG
        x[lay.sigma][j] += 0.1 * MPA
        x[lay.speed][j] *= 1.001
        moved = MillController(controllers, sim.bank).step(x, PERIOD_S).u0 - at_trim
        assert np.all(np.abs(moved[j]) > 0.0), j
        assert np.all(np.delete(moved, j, axis=0) == 0.0), j


@pytest.mark.parametrize("family", ["hinf", "h2hinf"])
def test_the_plant_wide_coupled_norm_is_below_the_isolated_designs(medium, medium_designs, family):
    p, _ = medium
    coupled, designs = medium_designs
    isolated = [design_looper(p, n, family) for n in p.looper_numbers]
    assert designs[family].gamma < coupled_gamma(coupled, coupled.gain([c.K for c in isolated]))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("schedule", "cascade"),
    [("paper-table2", False), ("thin", False), ("medium", False), ("thick", False), ("medium", True)],
)
def test_every_plant_wide_design_is_stable_with_one_period_of_delay(schedule, cascade):
    p, op = _mill(schedule)
    coupled = coupled_model(p, op, cascade)
    for name in PLANT_WIDE:
        controllers = list(plant_controllers(coupled, [name] * p.n_loopers).values())
        loop = sampled_plant_loop(coupled, controllers, PERIOD_S, 1)
        assert loop.spectral_radius < 1.0, name
        assert len(loop.states) == loop.Phi.shape[0]


def test_without_delay_the_coupled_loop_is_the_engine_linearised(medium):
    """The generalised sampled loop against the nonlinear engine: six sliding loopers with the speed cascade,
    whose surfaces see the downstream loopers' commands passed upstream."""
    p, op = medium
    controllers = design_loopers(p, ControllerSet(label="m", default="ismc-h2hinf"), cascade=True)
    coupled = coupled_model(p, op, speed_cascade=True)
    lay = layout_of(p)
    amplitude = 1e-3  # deg, MPa: small enough for the engine's nonlinearity to stay below 1e-4 of it
    sim = Simulation(p, controllers, period_s=PERIOD_S, cascade=True)
    sim.x = op.x + np.concatenate(
        [np.full(6, amplitude * DEG), np.zeros(6), np.full(6, amplitude * MPA), np.zeros(6 + 7)]
    )
    block = sim.advance(np.zeros((300, lay.n_disturbances)))
    engine = np.hstack(
        [(block.x[:, lay.theta] - op.x[lay.theta]) / DEG, (block.x[:, lay.sigma] - op.x[lay.sigma]) / MPA]
    )

    loop = sampled_plant_loop(coupled, controllers, PERIOD_S, 0)
    names = loop.states
    z = np.zeros(len(names))
    x0 = np.zeros(len(coupled.model.states))
    for n in p.looper_numbers:
        for state in ("theta", "sigma"):
            x0[coupled.model.states.index(f"{state}_{n}")] = amplitude
            z[names.index(f"{state}_{n}")] = amplitude
    for j, c in enumerate(controllers):  # r_{-1} and G A x_{-1} such that the surface starts at s = 0
        G = np.linalg.pinv(c.B)
        xj = x0[coupled.states_of(j)]
        for k, channel in enumerate(coupled.inputs_of(j)):
            z[names.index(f"r{channel}[k-1]")] = (G @ xj)[k]
            z[names.index(f"GAx{channel}[k-1]")] = -(G @ c.A @ xj)[k]
    watched = [names.index(f"{s}_{n}") for s in ("theta", "sigma") for n in p.looper_numbers]
    linear = []
    for _ in range(300):
        linear.append(z[watched])
        z = loop.Phi @ z
    scale = np.max(np.abs(engine))
    assert np.max(np.abs(engine - np.array(linear))) < 2e-4 * scale


def test_the_held_steady_state_carries_every_downstream_gap_to_the_first_stands(medium):
    p, op = medium
    coupled = coupled_model(p, op)
    w = np.tile([0.0, -0.4], p.n_loopers)  # the paper's mean w_xi on every gap
    held = held_steady_state(coupled, w)
    m = coupled.model
    np.testing.assert_allclose(m.A @ held.x + m.B @ held.u + m.D @ w, 0.0, atol=1e-12)
    speeds = held.x[[coupled.states_of(j)[6] for j in range(p.n_loopers)]]
    assert speeds[0] > 2.5 * speeds[-1] > 0.0  # F1 moves for six gaps, F6 for its own


def test_plant_wide_names_of_two_criteria_cannot_share_a_mill(medium):
    p, _ = medium
    with pytest.raises(SynthesisError, match=r"different criteria \(plant-h2hinf, plant-ismc-hinf\)"):
        design_loopers(p, ControllerSet(label="x", default="plant-ismc-hinf", loopers={3: "plant-h2hinf"}))
    assert criterion_of(["plant-hinf", "plant-ismc-hinf", "pid"]) == "hinf"
    assert criterion_of(["hinf", "ismc-h2hinf"]) is None


def test_a_looper_under_a_plant_wide_name_gets_its_block_of_the_whole_design(medium, medium_designs):
    p, _ = medium
    coupled, designs = medium_designs
    alone = design_looper(p, 3, "plant-ismc-h2hinf")
    K = designs["h2hinf"].K
    np.testing.assert_array_equal(alone.K, K[np.ix_(coupled.inputs_of(2), coupled.states_of(2))])
    assert alone.sliding and alone.name == "plant-ismc-h2hinf"
    np.testing.assert_array_equal(alone.A, coupled.looper_block(2).A)  # its surface's nominal model
    mixed = design_loopers(p, ControllerSet(label="x", default="hinf", loopers={3: "plant-h2hinf"}))
    np.testing.assert_array_equal(mixed[2].K, alone.K)
    assert [c.name for c in mixed].count("hinf") == 5
