"""Runs that share a batch give what they give alone: ``run_together`` against ``run_scenario``, bit for bit, and
``fold_together``'s KPIs against ``run_kpis`` of the same runs."""

from dataclasses import fields

import numpy as np
import pytest

from millsim.batch_runner import RunRequest, fold_together, run_together
from millsim.errors import ScenarioError
from millsim.health import strip_break_tension_pa
from millsim.kpi import run_kpis
from millsim.runner import build_mill, run_scenario
from millsim.scenario import load_scenario, parse_scenario
from millsim.schedule import load_schedule
from services.regress.worker import run_health
from tests.conftest import SCENARIOS, SCHEDULES

pytestmark = pytest.mark.slow


def _shortened(name: str, duration_s: float):
    scenario = load_scenario(SCENARIOS / f"{name}.yaml")
    events = [e for e in scenario.events if e.time_s <= duration_s]
    return scenario.model_copy(update={"duration_s": duration_s, "events": events})


def _requests():
    """Different scenarios, events, durations, controller sets and seeds on one mill: setpoint steps, an angle
    sensor lost (different events at different times, a shorter run), the paper's disturbances with two seeds."""
    schedule = load_schedule(SCHEDULES / "paper-table2.yaml")
    steps = _shortened("setpoint-steps-paper-table2", 5.5)
    sensor = _shortened("angle-sensor-loss-paper-table2", 4.2)  # shorter: it finishes while the others go on
    noise = _shortened("paper-disturbances-paper-table2", 5.5)
    chosen = [(steps, "hinf", 0), (steps, "ismc-h2hinf", 0), (sensor, "ismc-hinf", 0), (noise, "hinf", 0)]
    chosen.append((noise, "hinf", 1))
    return [
        RunRequest(s, schedule, next(c for c in s.controller_sets() if c.label == label), seed)
        for s, label, seed in chosen
    ]


def test_runs_together_equal_their_runs_alone():
    requests = _requests()
    together = run_together(requests)
    for r, got in zip(requests, together):
        want = run_scenario(r.scenario, r.schedule, r.controller_set, r.seed, r.options)
        for f in fields(want):
            if f.name == "engine_s":  # a timing, not a result
                continue
            a, b = getattr(got, f.name), getattr(want, f.name)
            if isinstance(b, np.ndarray):
                np.testing.assert_array_equal(a, b, err_msg=f"{r.scenario.name} {r.controller_set.label}: {f.name}")
            else:
                assert a == b, f.name
        assert want.ok and want.t_s.size == (420 if r.scenario.name.startswith("angle-sensor") else 550)
    assert len(together[0].events) == 2 and len(together[2].events) == 1  # each heard its own events only
    # the runs differ from each other: the comparison is not of one trajectory five times
    assert len({float(r.sigma_pa[-1, 3]) for r in together}) == len(requests)


def test_gauge_disturbances_give_the_same_runs_together_as_alone():
    """Roll eccentricity moves every stand's gauge each period: the gauge terms are recomputed for the whole chunk,
    and must come out the same whatever the chunk's width (they once differed in the last bit)."""
    scenario = _shortened("eccentricity-medium", 3.0)
    schedule = load_schedule(SCHEDULES / "medium.yaml")
    requests = [RunRequest(scenario, schedule, c, 0) for c in scenario.controller_sets()]
    for r, got in zip(requests, run_together(requests)):
        want = run_scenario(r.scenario, r.schedule, r.controller_set, r.seed)
        for name in ("theta_rad", "sigma_pa", "u0", "u1", "speed_ref_m_s"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


def test_runs_that_cannot_share_a_batch_are_refused():
    requests = _requests()
    other = requests[0].scenario.model_copy(update={"record_every": 1})
    with pytest.raises(ScenarioError, match=r"^runs\.1: record_every=1 differs from the first run's$"):
        run_together([requests[0], RunRequest(other, requests[0].schedule, requests[0].controller_set, 0)])


def test_folded_runs_have_the_kpis_and_traces_of_their_runs_alone():
    """Members of different KPI windows and lengths in one batch: each gets ``run_kpis``' figures (to rounding) and,
    where asked for, every stride-th sample of the result it has alone, bit for bit. The runs of one scenario are
    not side by side (their disturbances are gathered from one sampler into scattered lanes)."""
    requests = [_requests()[i] for i in (0, 3, 1, 4, 2)]
    keep = [True, False, True, False, False]
    folded = fold_together(requests, keep, 100)
    for r, got, kept in zip(requests, folded, keep):
        want = run_scenario(r.scenario, r.schedule, r.controller_set, r.seed, r.options)
        expected = run_kpis(want, r.scenario.window_start_s())
        for group in ("loopers", "stands"):
            for key, row in expected[group].items():
                for name, value in row.items():
                    mine = got.kpis[group][key][name]
                    assert (mine is value is None) or mine == pytest.approx(value, rel=1e-12, abs=1e-15), name
        assert (got.status, got.message, got.strip_break) == ("ok", "", "")
        assert (got.traces is not None) == kept
        if kept:
            stride = -(-want.t_s.size // 100)
            assert stride > 1 and got.traces.t_s.size <= 100
            for name in ("t_s", "theta_rad", "sigma_pa", "theta_ref_rad", "sigma_ref_pa"):
                np.testing.assert_array_equal(getattr(got.traces, name), getattr(want, name)[::stride], err_msg=name)


def test_a_folded_run_that_breaks_its_strip_says_so_as_the_regression_did():
    """The strip break the fold notices is the one ``run_health`` finds in the whole result, with its result kept."""
    schedule = load_schedule(SCHEDULES / "paper-table2.yaml")
    pull = {"channel": "w_xi_cm_s", "loopers": [4], "start_s": 0.5, "signal": {"kind": "constant", "value": -500.0}}
    doc = {"schedule": "paper-table2.yaml", "looper": 4, "duration_s": 1.5, "controllers": ["hinf"]}
    tears = parse_scenario({**doc, "name": "tears", "disturbances": [pull]})
    holds = parse_scenario(
        {**doc, "name": "holds", "disturbances": [{**pull, "signal": {"kind": "constant", "value": -0.4}}]}
    )
    requests = [RunRequest(s, schedule, s.controller_sets()[0], 0) for s in (tears, holds)]
    broke, held = fold_together(requests, [False, False], 100)
    alone = run_scenario(tears, schedule, tears.controller_sets()[0], 0)
    p = build_mill(tears, schedule)
    assert ("strip-break", broke.strip_break) == run_health(alone, strip_break_tension_pa(p))
    assert broke.traces is not None and held.traces is None and held.strip_break == ""
