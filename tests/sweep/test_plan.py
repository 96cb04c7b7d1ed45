"""Sweep plans: variations resolved against schedules, the seeded hypercube, member schedules, refusals up front."""

import numpy as np
import pytest

from millsim.errors import ScenarioError
from millsim.physics.trim import trim_mill
from millsim.scenario import load_scenario
from millsim.schedule import load_schedule, stand_resistances_pa, to_params
from millsim.signals import DisturbanceBatch, DisturbanceTable
from millsim.sweep.definition import parse_sweep
from millsim.sweep.plan import plan_sweep
from tests.conftest import SCENARIOS, SCHEDULES


def _plan(vary, scenario="paper-fig5", schedule="paper-table2", **extra):
    doc = {"name": "t", "scenario": scenario, "vary": list(vary), "samples": 20, **extra}
    sc = load_scenario(SCENARIOS / f"{scenario}.yaml")
    return plan_sweep(parse_sweep(doc), sc, load_schedule(SCHEDULES / f"{schedule}.yaml"))


def test_scopes_resolve_to_dimensions():
    plan = _plan(
        [
            "stands.deformation_resistance_mpa=±20%",
            "loopers.*.inertia_kg_m2=+-15%",
            "stands.F4.asr_time_constant_s=0.02..0.06",
            "loopers.4.theta_ref_deg=±2",
            "strip.youngs_modulus_mpa=±30%",
            "control_delay_periods=0..2",
        ]
    )
    labels = [d.column for d in plan.dimensions]
    assert labels == [
        "stands.deformation_resistance_mpa.factor",
        *[f"loopers.{n}.inertia_kg_m2.factor" for n in range(1, 7)],
        "stands.F4.asr_time_constant_s",
        "loopers.4.theta_ref_deg.offset",
        "strip.youngs_modulus_mpa.factor",
        "control_delay_periods",
    ]
    assert plan.dimensions[0].targets == tuple(range(7)) and plan.dimensions[7].targets == (3,)
    draws = plan.draws()
    assert draws.shape == (20, len(labels))
    assert set(np.unique(draws[:, -1])) == {0.0, 1.0, 2.0}  # whole periods, every one drawn
    assert draws[:, 0].min() >= 0.8 and draws[:, 0].max() <= 1.2


def test_the_hypercube_is_latin_and_reproducible():
    plan = _plan(["stands.deformation_resistance_mpa=±20%", "strip.youngs_modulus_mpa=±30%"])
    u = plan.unit_cube()
    for d in range(u.shape[1]):  # one member in each of the N strata of every dimension
        assert sorted(np.floor(u[:, d] * plan.samples).astype(int)) == list(range(plan.samples))
    np.testing.assert_array_equal(
        u, _plan(["stands.deformation_resistance_mpa=±20%", "strip.youngs_modulus_mpa=±30%"]).unit_cube()
    )
    other = _plan(["stands.deformation_resistance_mpa=±20%", "strip.youngs_modulus_mpa=±30%"], seed=1)
    assert not np.array_equal(u, other.unit_cube())
    seeds = [plan.member_seed(i) for i in range(plan.samples)]
    assert len(set(seeds)) == plan.samples and seeds != [other.member_seed(i) for i in range(plan.samples)]


def test_member_schedules_move_what_the_draws_say():
    plan = _plan(["stands.F4.deformation_resistance_mpa=±20%", "loopers.4.inertia_kg_m2=100..200"])
    member = plan.member_schedule(np.array([1.1, 150.0]))
    assert member.stands[3].deformation_resistance_mpa == pytest.approx(275.0)
    assert member.stands[2].deformation_resistance_mpa == 250.0 and member.loopers[3].inertia_kg_m2 == 150.0
    assert plan.schedule.stands[3].deformation_resistance_mpa == 250.0  # the nominal is untouched


def test_a_temperature_stand_varies_its_resistance_from_the_flow_stress_model():
    plan = _plan(["stands.deformation_resistance_mpa=±20%"], scenario="plantwide-paper", schedule="medium")
    nominal = stand_resistances_pa(plan.schedule)
    member = plan.member_schedule(np.array([0.9]))
    assert all(s.temperature_c is None for s in member.stands)
    np.testing.assert_allclose(to_params(member).stands.deformation_resistance_pa, 0.9 * nominal, rtol=1e-12)


@pytest.mark.parametrize(
    ("vary", "message"),
    [
        (["stands.foo_mpa=±20%"], r"^vary\.0: stands\.foo_mpa: foo_mpa is not a numeric field of the stand \("),
        (["stands.F9.deformation_resistance_mpa=±20%"], r"^vary\.0: stands\.F9: no such stand \(F1, F2"),
        (["loopers.7.inertia_kg_m2=±20%"], r"^vary\.0: loopers\.7: no such looper \(1, 2"),
        (
            ["stands.F1.temperature_c=±20"],
            r"^vary\.0: stands\.F1\.temperature_c: stand F1 gives deformation_resistance_mpa",
        ),
        (["control_delay_periods=0..9"], r"^vary\.0: control_delay_periods: give whole periods a\.\.b within 0\.\.4"),
        (
            ["stands.deformation_resistance_mpa=±20%", "stands.F3.deformation_resistance_mpa=±5%"],
            r"^vary\.1: stands\.F3\.deformation_resistance_mpa is varied by vary\.0 already$",
        ),
        (
            ["stands.exit_thickness_mm=±40%"],
            r"^vary: stands\.exit_thickness_mm\.factor=0\.6 makes the schedule invalid: stand F1: "
            r"exit_thickness_mm=12 is a reduction of 62\.5 %, above the 60 % limit$",
        ),
        (
            ["loopers.theta_ref_deg=10..50"],
            r"^vary: loopers\.theta_ref_deg=50 makes the schedule invalid: looper 1: theta_ref_deg=50 is outside",
        ),
    ],
)
def test_bad_variations_are_refused_in_one_line(vary, message):
    with pytest.raises(ScenarioError, match=message) as err:
        _plan(vary)
    assert "\n" not in str(err.value)


def test_a_corner_of_two_fields_together_is_checked():
    """Each range alone is valid; together their upper ends are not (F7's speed limit): only a corner finds it."""
    vary = ["exit_speed_m_s=5..16", "stands.F7.max_roll_speed_m_s=13..30"]
    with pytest.raises(
        ScenarioError,
        match=r"^vary: the corner exit_speed_m_s=16, stands\.F7\.max_roll_speed_m_s=13 makes the schedule invalid: "
        r"stand F7: roll",
    ):
        _plan(vary, scenario="nominal-paper-table2")


def test_bad_sweep_fields_are_refused():
    with pytest.raises(ScenarioError, match=r"^controllers\.1: controller: unknown name 'hinf2'"):
        _plan(["strip.youngs_modulus_mpa=±30%"], controllers=["hinf", "hinf2"])
    with pytest.raises(ScenarioError, match=r"^samples: Input should be less than or equal to 100000$"):
        _plan(["strip.youngs_modulus_mpa=±30%"], samples=10**9)
    with pytest.raises(ScenarioError, match=r"^scenario: coil-change-thin-medium changes coil"):
        _plan(["strip.youngs_modulus_mpa=±30%"], scenario="coil-change-thin-medium", schedule="thin")


def test_a_disturbance_batch_gives_each_table_its_block_to_the_bit():
    scenario = load_scenario(SCENARIOS / "eccentricity-medium.yaml")  # at each mill's own roll speeds
    plan = _plan(["stands.deformation_resistance_mpa=±20%"], scenario="eccentricity-medium", schedule="medium")
    mills = [to_params(plan.member_schedule(row)) for row in plan.draws()[:4]]
    tables = [DisturbanceTable(scenario, p, trim_mill(p), seed) for seed, p in enumerate(mills)]
    paper = load_scenario(SCENARIOS / "paper-fig5.yaml")
    noisy = [DisturbanceTable(paper, p, trim_mill(p), seed) for seed, p in enumerate([plan.mill(plan.schedule)] * 3)]
    spans = ((0, 700), (900, 2100), (5000, 5001), *((k, k + 200) for k in range(5001, 6400, 200)))
    for group in (tables, noisy):
        for batch in (DisturbanceBatch(group), DisturbanceBatch(group, ahead=1000)):  # blocks sampled ahead, too
            for k0, k1 in spans:
                got = batch.block(k0, k1)
                assert got.shape[2] == len(group)
                for b, table in enumerate(group):
                    np.testing.assert_array_equal(got[:, :, b], table.block(k0, k1))
        assert np.ptp(batch.block(1000, 3000), axis=2).max() > 0  # the members' disturbances differ (speeds, seeds)
    with pytest.raises(ScenarioError, match=r"^tables\.1: not a table of the first one's scenario"):
        DisturbanceBatch([tables[0], noisy[0]])


def test_a_table_made_like_another_shares_its_signals_and_gives_its_own_blocks():
    paper = load_scenario(SCENARIOS / "paper-fig5.yaml")
    plan = _plan(["stands.deformation_resistance_mpa=±20%"])
    first, second = (plan.mill(plan.member_schedule(row)) for row in plan.draws()[:2])
    like = DisturbanceTable(paper, first, trim_mill(first), 3)
    made = DisturbanceTable(paper, second, trim_mill(second), 4, like)
    alone = DisturbanceTable(paper, second, trim_mill(second), 4)
    np.testing.assert_array_equal(made.block(0, 3000), alone.block(0, 3000))
    shared = [a is b for a, b in zip(made.channels, like.channels)]
    assert shared == [ch.kind != "noise" for ch in like.channels] and any(shared) and not all(shared)
    other = load_scenario(SCENARIOS / "eccentricity-medium.yaml")
    with pytest.raises(ScenarioError, match=r"^like: not a table of this scenario on a mill of this layout$"):
        DisturbanceTable(paper, second, trim_mill(second), 4, DisturbanceTable(other, first, trim_mill(first), 3))
