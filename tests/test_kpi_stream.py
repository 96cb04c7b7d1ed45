"""The streaming KPIs equal ``millsim.kpi.run_kpis`` of the same runs, and notice strip breaks and angle excursions."""

import math

import pytest

from millsim.batch_runner import RunRequest, TogetherRuns
from millsim.kpi import run_kpis
from millsim.kpi_stream import KpiAccumulator
from millsim.runner import run_scenario
from millsim.scenario import load_scenario, parse_scenario
from millsim.schedule import load_schedule
from tests.conftest import SCENARIOS, SCHEDULES

pytestmark = pytest.mark.slow


def _streamed(requests: list[RunRequest]) -> tuple[KpiAccumulator, TogetherRuns]:
    runs = TogetherRuns.of(requests)
    batch = runs.batch
    acc = KpiAccumulator([sim.params for sim in batch.members], requests[0].scenario.window_start_s())
    banks = [sim.bank for sim in batch.members]
    runs.drive(
        lambda k0, dist, lanes: acc.add(lanes, dist, k0, batch.period_s, banks), lambda b: acc.references_changed()
    )
    return acc, runs


def _assert_same_kpis(got: dict, want: dict, where: str) -> None:
    assert got.keys() == want.keys()
    for group in ("loopers", "stands"):
        assert got[group].keys() == want[group].keys()
        for key, row in want[group].items():
            for name, value in row.items():
                mine = got[group][key][name]
                if value is None or mine is None:
                    assert mine is value is None, f"{where} {group} {key} {name}: {mine} vs {value}"
                else:
                    assert mine == pytest.approx(value, rel=1e-9, abs=1e-12), f"{where} {group} {key} {name}"


def _check(requests: list[RunRequest]) -> KpiAccumulator:
    acc, _ = _streamed(requests)
    for b, r in enumerate(requests):
        result = run_scenario(r.scenario, r.schedule, r.controller_set, r.seed, r.options)
        _assert_same_kpis(acc.kpis(b), run_kpis(result, r.scenario.window_start_s()), f"{r.controller_set.label}/{b}")
    return acc


def test_equal_to_run_kpis_on_the_paper_looper():
    """Every period recorded, noise seeds, the KPI window from the first disturbance, sliding and PID designs."""
    scenario = load_scenario(SCENARIOS / "paper-fig5.yaml").model_copy(update={"duration_s": 3.0})
    schedule = load_schedule(SCHEDULES / "paper-table2.yaml")
    sets = {c.label: c for c in scenario.controller_sets()}
    requests = [RunRequest(scenario, schedule, sets[name], seed) for name in sets for seed in (0, 5)]
    acc = _check(requests)
    pid, hinf = acc.kpis(0)["loopers"]["4"], acc.kpis(2)["loopers"]["4"]
    assert 0 < pid["settling_time_s"] < 2 and hinf["settling_time_s"] is None  # one settles, one never does


def test_equal_to_run_kpis_on_the_mill_with_setpoint_steps():
    """Records every tenth period, the window from 2 s, references that step between blocks, settling times."""
    doc = load_scenario(SCENARIOS / "setpoint-steps-paper-table2.yaml").model_dump(mode="json")
    scenario = parse_scenario({**doc, "duration_s": 7.0, "events": doc["events"][:2]})
    schedule = load_schedule(SCHEDULES / "paper-table2.yaml")
    requests = [RunRequest(scenario, schedule, c, 0) for c in scenario.controller_sets()]
    acc = _check(requests)
    settled = [acc.kpis(b)["loopers"]["2"]["settling_time_s"] for b in range(len(requests))]
    assert all(s is not None and 0 < s < 5 for s in settled)  # looper 2 stepped at 2 s and settled
    assert acc.failure(0) == ("ok", "")


def _pushed(channel: str, value: float, duration_s: float = 1.5):
    """The paper's looper under a constant disturbance from 0.5 s."""
    return parse_scenario(
        {
            "name": "pulled",
            "schedule": "paper-table2.yaml",
            "looper": 4,
            "duration_s": duration_s,
            "controllers": ["hinf"],
            "disturbances": [
                {"channel": channel, "loopers": [4], "start_s": 0.5, "signal": {"kind": "constant", "value": value}}
            ],
        }
    )


def test_a_strip_break_and_an_angle_out_of_range_are_noticed():
    schedule = load_schedule(SCHEDULES / "paper-table2.yaml")
    tears, swings, holds = _pushed("w_xi_cm_s", -500.0), _pushed("w_omega_knm", 35.0), _pushed("w_xi_cm_s", -0.4)
    requests = [RunRequest(s, schedule, s.controller_sets()[0], 0) for s in (tears, swings, holds)]
    acc, runs = _streamed(requests)
    kind, reason = acc.failure(0)
    assert kind == "strip-break" and reason.startswith("strip break: looper 4 tension")
    kind, reason = acc.failure(1)
    assert kind == "angle-range" and "outside its range (5, 45) deg" in reason, reason
    t = float(reason.split("t = ")[1].split(" s")[0])
    assert 0.5 < t < 1.5 and not math.isnan(t)
    assert acc.failure(2) == ("ok", "")
    assert all(sim.status == 0 for sim in runs.batch.members[1:])  # the engine itself saw nothing wrong there
