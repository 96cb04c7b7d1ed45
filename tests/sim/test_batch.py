"""The batch mode: members advanced together give the trajectories they would have alone."""

import ctypes

import numpy as np
import pytest

from millsim.errors import MillsimError, ScenarioError
from millsim.physics.trim import isolated_looper, trim_mill
from millsim.runner import build_mill, design_loopers
from millsim.scenario import ControllerSet, load_scenario
from millsim.schedule import load_schedule, to_params
from millsim.setpoint import apply_setpoint
from millsim.signals import DisturbanceTable
from millsim.sim import kernel
from millsim.sim.batch import BatchMember, BatchSimulation
from millsim.sim.engine import Simulation
from millsim.sweep.perturb import perturbed_schedules
from millsim.units import MPA
from tests.conftest import SCENARIOS, SCHEDULES

FIELDS = ("k", "x", "u", "u0", "u1", "s", "theta_ref", "sigma_ref", "speed_ff", "torque_ff")


@pytest.fixture(scope="module")
def plantwide():
    scenario = load_scenario(SCENARIOS / "plantwide-paper.yaml")
    p = build_mill(scenario, load_schedule(SCHEDULES / scenario.schedule))
    designs = {
        name: design_loopers(p, ControllerSet(label=name, default=name, loopers=over))
        for name, over in (("ismc-hinf", {}), ("hinf", {3: "pid"}))
    }
    return scenario, p, designs


def _members(scenario, p, designs):
    """Five runs: different seeds, different controller sets, one with the speed cascade."""
    op = trim_mill(p)
    spec = [
        (1, "ismc-hinf", False),
        (2, "hinf", False),
        (3, "ismc-hinf", True),
        (4, "hinf", True),
        (5, "ismc-hinf", False),
    ]
    return [
        BatchMember(p, designs[name], DisturbanceTable(scenario, p, op, seed), cascade) for seed, name, cascade in spec
    ]


def _alone(member: BatchMember, record_every: int) -> Simulation:
    return Simulation(member.params, member.controllers, cascade=member.cascade, record_every=record_every)


def _assert_same_block(got, want):
    for name in FIELDS:
        a, b = getattr(got, name), getattr(want, name)
        assert a.shape == b.shape, name
        scale = np.max(np.abs(b)) if b.size else 0.0
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale, err_msg=name)


def _events(sim: Simulation, p) -> None:
    """The same events for a member and for its run alone."""
    sim.set_setpoint(p.looper_numbers[2], sigma_pa=sim.bank.sigma_ref[2] + 1.0 * MPA)
    sim.lose_angle_sensor(p.looper_numbers[4])


def test_batch_members_match_their_runs_alone(plantwide):
    scenario, p, designs = plantwide
    members = _members(scenario, p, designs)
    batch = BatchSimulation(members, record_every=3)
    first = batch.advance(1100)  # disturbances start at 1 s: both blocks see them
    _events(batch.members[1], p)
    second = batch.advance(301)
    for b, member in enumerate(members):
        sim = _alone(member, 3)
        _assert_same_block(first[b], sim.advance(member.disturbances.block(0, 1100)))
        if b == 1:
            _events(sim, p)
        _assert_same_block(second[b], sim.advance(member.disturbances.block(1100, 1401)))
        np.testing.assert_allclose(batch.members[b].x, sim.x, rtol=1e-12)
        assert batch.members[b].k == sim.k == 1401
    # the members differ from each other: the comparison is not of one trajectory five times
    assert np.ptp([blk.x[-1, 12] for blk in second]) > 0.01 * MPA


def test_members_that_share_a_disturbance_source_read_its_one_column(plantwide):
    scenario, p, designs = plantwide
    op = trim_mill(p)
    shared, own = DisturbanceTable(scenario, p, op, 7), DisturbanceTable(scenario, p, op, 8)
    members = [BatchMember(p, designs[name], table) for name, table in (("hinf", shared), ("ismc-hinf", own))]
    members.append(BatchMember(p, designs["ismc-hinf"], shared))  # a second controller on the first's plant
    batch = BatchSimulation(members)
    assert batch.tables == [shared, own] and batch.columns.tolist() == [0, 1, 0]
    blocks = batch.advance(1200)
    for b, member in enumerate(members):
        _assert_same_block(blocks[b], _alone(member, 1).advance(member.disturbances.block(0, 1200)))
    with pytest.raises(ScenarioError, match=r"^dist: shape \(10, \d+, 3\) is not .* a column per disturbance source"):
        batch.advance_with(np.zeros((10, batch.layout.n_disturbances, 3)))


def test_members_of_several_chunks_and_a_spare_lane_match_their_runs_alone(plantwide):
    scenario, p, designs = plantwide
    op = trim_mill(p)
    members = [
        BatchMember(p, designs["ismc-hinf" if seed % 2 else "hinf"], DisturbanceTable(scenario, p, op, seed))
        for seed in range(1, 14)
    ]
    batch = BatchSimulation(members)
    assert batch.arrays.x.shape[0] * batch.arrays.width > len(members)  # two chunks, one spare lane
    blocks = batch.advance(1200)
    for b, member in enumerate(members):
        _assert_same_block(blocks[b], _alone(member, 1).advance(member.disturbances.block(0, 1200)))


def _address(block) -> int:
    """Where the record buffer behind a Block starts."""
    return block.x.base.__array_interface__["data"][0]


def _exported_without_a_reference(array: np.ndarray) -> memoryview:
    """A buffer-protocol export of ``array``'s memory that holds no Python reference to it, as C code that
    keeps a pointer does."""
    from_memory = ctypes.pythonapi.PyMemoryView_FromMemory
    from_memory.restype, from_memory.argtypes = ctypes.py_object, (ctypes.c_void_p, ctypes.c_ssize_t, ctypes.c_int)
    return from_memory(array.ctypes.data, array.nbytes, 0x100)  # PyBUF_READ


def test_records_not_given_back_are_never_written_again(plantwide):
    scenario, p, designs = plantwide
    batch = BatchSimulation(_members(scenario, p, designs)[:3])
    first = batch.advance(200)
    pointer = first[0].x.ctypes.data  # a ctypes pointer: no reference
    export = _exported_without_a_reference(first[1].u)  # a buffer export: no reference either
    address = _address(first[0])
    del first  # nothing Python can count holds the records now, but the pointer and the export are in use
    second = batch.advance(200)
    # fresh memory: what the pointer and the export see is not written (nor read here: it is theirs to keep alive)
    assert _address(second[0]) != address and pointer != second[0].x.ctypes.data
    del export


def test_records_given_back_are_written_again(plantwide):
    scenario, p, designs = plantwide
    members = _members(scenario, p, designs)[:3]
    batch = BatchSimulation(members)
    first = batch.advance(200)
    address = _address(first[0])
    del first
    batch.release_records()
    second = batch.advance(200)
    assert _address(second[0]) == address  # written again, not freshly mapped
    alone = _alone(members[0], 1)
    alone.advance(members[0].disturbances.block(0, 200))
    _assert_same_block(second[0], alone.advance(members[0].disturbances.block(200, 400)))


def test_a_release_while_blocks_or_views_are_alive_is_refused(plantwide):
    scenario, p, designs = plantwide
    batch = BatchSimulation(_members(scenario, p, designs)[:3])
    first = batch.advance(200)
    with pytest.raises(MillsimError, match=r"release_records: \d+ references to the last records are alive"):
        batch.release_records()
    column = first[1].u[:, 2]  # of the Blocks only a view of one input is kept
    column_then = column.copy()
    del first
    with pytest.raises(MillsimError, match="release_records"):
        batch.release_records()
    second = batch.advance(200)
    assert np.array_equal(column, column_then) and not np.shares_memory(column, second[1].u)
    del column, second
    batch.release_records()  # nothing alive now


def test_a_release_if_unused_keeps_a_buffer_still_referred_to(plantwide):
    # as when a Dask worker's profiler holds a snapshot of the frame that reduced the block
    scenario, p, designs = plantwide
    batch = BatchSimulation(_members(scenario, p, designs)[:3])
    column = batch.advance(200)[1].u[:, 2]
    column_then = column.copy()
    batch.release_records(if_unused=True)  # not refused: kept, never written again
    second = batch.advance(200)
    assert np.array_equal(column, column_then) and not np.shares_memory(column, second[1].u)
    address = _address(second[0])
    del second
    batch.release_records(if_unused=True)  # nothing alive now: given back
    assert _address(batch.advance(200)[0]) == address


def test_a_run_alone_gives_its_records_back_too(plantwide):
    scenario, p, designs = plantwide
    member = _members(scenario, p, designs)[0]
    sim = _alone(member, 1)
    address = _address(sim.advance(member.disturbances.block(0, 100)))
    sim.release_records()
    assert _address(sim.advance(member.disturbances.block(100, 200))) == address
    batch = BatchSimulation([member])
    with pytest.raises(MillsimError, match="member of a batch"):
        batch.members[0].release_records()


def test_a_diverging_member_stops_alone(plantwide):
    scenario, p, designs = plantwide
    members = _members(scenario, p, designs)[:3]
    batch = BatchSimulation(members)
    lay = batch.layout
    dist = np.stack([m.disturbances.block(0, 400) for m in members], axis=-1)
    dist[200:, lay.w_xi, 1] = 5.0  # 5 m/s of mass-flow mismatch: the strip of member 1 tears
    blocks = batch.advance_with(dist)
    broken = batch.members[1]
    assert broken.status in (kernel.SLACK, kernel.DIVERGED) and 200 < broken.k < 400
    assert blocks[1].k[-1] == broken.k - 1 and batch.running.tolist() == [True, False, True]
    frozen = broken.x.copy()
    batch.advance(50)
    assert broken.k == blocks[1].k[-1] + 1 and np.array_equal(broken.x, frozen)
    for b in (0, 2):
        sim = _alone(members[b], 1)
        _assert_same_block(blocks[b], sim.advance(dist[:, :, b]))
        assert sim.status == kernel.OK and batch.members[b].k == 450


def test_a_member_is_advanced_by_its_batch_only(plantwide):
    scenario, p, designs = plantwide
    batch = BatchSimulation(_members(scenario, p, designs)[:2])
    with pytest.raises(MillsimError, match="member of a batch"):
        batch.members[0].advance(np.zeros((5, batch.layout.n_disturbances)))


def test_members_must_share_the_mill_layout(plantwide):
    scenario, p, designs = plantwide
    segment = isolated_looper(p, 3)
    other = BatchMember(
        segment,
        design_loopers(segment, scenario.controller_sets()[0]),
        DisturbanceTable(scenario, segment, trim_mill(segment), 1),
    )
    with pytest.raises(
        ScenarioError, match=r"^members\.1\.params: stands F3, F4 and loopers \(3,\), not the stands F1, "
    ) as err:
        BatchSimulation([_members(scenario, p, designs)[0], other])
    assert "\n" not in str(err.value)


# a robustness sweep's draws: deformation resistance per stand, Young's modulus, looper inertia, ATR and ASR time
# constants, strip width (millsim.sweep.perturb, the one way millsim perturbs a plant)
PERTURBED = [
    "stands.*.deformation_resistance_mpa=±20%",
    "stands.*.asr_time_constant_s=±50%",
    "loopers.*.inertia_kg_m2=±15%",
    "loopers.*.atr_time_constant_s=±50%",
    "strip.youngs_modulus_mpa=±30%",
    "strip.width_mm=±10%",
]


def _perturbed_mills(n_members: int, seed: int) -> list:
    """The medium mill (plantwide-paper's) with its schedule parameters off, as a robustness sweep draws them."""
    return [
        to_params(s) for s in perturbed_schedules(load_schedule(SCHEDULES / "medium.yaml"), PERTURBED, n_members, seed)
    ]


def _sweep_members(scenario, p, designs, n_members):
    """Members on perturbed plants, all under the controllers designed at the nominal ``p``; every third
    one with the nominal set-up model's feed-forward, some with computation delay, some with the cascade."""
    members = []
    for b, q in enumerate(_perturbed_mills(n_members, 21)):
        members.append(
            BatchMember(
                q,
                designs["ismc-hinf" if b % 2 else "hinf"],
                DisturbanceTable(scenario, q, trim_mill(q), b + 1),
                cascade=b % 4 == 1,
                control_delay_periods=b % 3,
                setup_params=p if b % 3 == 0 else None,
            )
        )
    return members


def _alone_as(member: BatchMember) -> Simulation:
    return Simulation(
        member.params,
        member.controllers,
        cascade=member.cascade,
        control_delay_periods=member.control_delay_periods,
        setup_params=member.setup_params,
    )


def test_members_with_their_own_plants_match_their_runs_alone(plantwide):
    scenario, p, designs = plantwide
    members = _sweep_members(scenario, p, designs, 13)  # two chunks, the second part-filled
    batch = BatchSimulation(members)
    first = batch.advance(1200)
    batch.members[4].set_setpoint(p.looper_numbers[1], sigma_pa=batch.members[4].bank.sigma_ref[1] + 0.5 * MPA)
    second = batch.advance(300)
    for b, member in enumerate(members):
        sim = _alone_as(member)
        for got, (k0, k1) in ((first[b], (0, 1200)), (second[b], (1200, 1500))):
            if b == 4 and k0 == 1200:
                sim.set_setpoint(p.looper_numbers[1], sigma_pa=sim.bank.sigma_ref[1] + 0.5 * MPA)
            want = sim.advance(member.disturbances.block(k0, k1))
            for name in FIELDS:
                np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=f"member {b}: {name}")
        assert sim.status == kernel.OK
    # the plants differ, and so do the runs: the comparison is not of one mill thirteen times
    assert len({blk.x[0, -1] for blk in first}) == len(members)  # the trimmed F7 speeds
    assert np.ptp([blk.x[-1, 12] for blk in second]) > 0.01 * MPA


def test_a_set_up_model_that_does_not_know_the_plant_gives_its_own_feedforward(plantwide):
    _, p, designs = plantwide
    true = _perturbed_mills(1, 3)[0]
    told = Simulation(true, designs["hinf"], setup_params=p)
    knows = Simulation(true, designs["hinf"])
    assert np.array_equal(told.x, trim_mill(true).x) and np.array_equal(knows.x, told.x)  # both start at the trim
    np.testing.assert_array_equal(told.bank.torque_ff, trim_mill(p).torque_nm)
    np.testing.assert_array_equal(knows.bank.torque_ff, trim_mill(true).torque_nm)
    assert np.max(np.abs(told.bank.torque_ff - knows.bank.torque_ff)) > 1.0  # N*m: the two differ
    told.set_setpoint(p.looper_numbers[2], theta_rad=told.bank.theta_ref[2] + 0.02)
    moved = trim_mill(apply_setpoint(p, p.looper_numbers[2], theta_rad=told.bank.theta_ref[2]))
    np.testing.assert_array_equal(told.bank.speed_ff, moved.roll_speed_m_s)  # the set-up model re-trims itself
    assert np.array_equal(Simulation(true, designs["hinf"], setup_params=true).bank.table, knows.bank.table)


def test_a_set_up_model_of_another_mill_is_refused(plantwide):
    _, p, designs = plantwide
    with pytest.raises(ScenarioError, match=r"^setup_params: stands F2, F3 and loopers \(2,\), not the stands F1"):
        Simulation(p, designs["hinf"], setup_params=isolated_looper(p, 2))
