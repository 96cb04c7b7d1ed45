"""What a signal's time is (issue 11, item 7): a signal's clock reads the time since its ``start_s`` unless
its disturbance says ``time_origin: absolute``; the paper-fig5-absolute variant is section 5's formulas in
absolute time, checked sample by sample against those formulas."""

import numpy as np
import pytest

from millsim.errors import ScenarioError
from millsim.physics.trim import trim_mill
from millsim.runner import build_mill, compare_controllers
from millsim.scenario import load_scenario, parse_scenario
from millsim.schedule import load_schedule
from millsim.signals import DisturbanceTable
from millsim.units import CM_S, KNM
from tests.conftest import SCENARIOS, SCHEDULES

PERIOD_S = 1e-3


def _doc(**disturbance):
    sine = {"kind": "sine", "amplitude": 2.0, "frequency_rad_s": 3.0, "phase_rad": 0.5}
    return {
        "name": "clock",
        "schedule": "paper-table2.yaml",
        "looper": 4,
        "duration_s": 3.0,
        "controllers": ["hinf"],
        "disturbances": [{"channel": "w_xi_cm_s", "loopers": [4], "start_s": 1.0, "signal": sine, **disturbance}],
    }


def _w_xi_cm_s(scenario, seed=0):
    """The w_xi column of the disturbance table over the whole run, in cm/s, and the sample times."""
    p = build_mill(scenario, load_schedule(SCHEDULES / scenario.schedule))
    table = DisturbanceTable(scenario, p, trim_mill(p), seed)
    n = int(round(scenario.duration_s / PERIOD_S))
    return np.arange(n) * PERIOD_S, table.block(0, n)[:, table.layout.w_xi.start] / CM_S


@pytest.mark.parametrize(
    ("origin", "clock"), [(None, lambda t: t - 1.0), ("start", lambda t: t - 1.0), ("absolute", lambda t: t)]
)
def test_a_sine_reads_its_own_clock(origin, clock):
    scenario = parse_scenario(_doc(**({} if origin is None else {"time_origin": origin})))
    t, w = _w_xi_cm_s(scenario)
    on = t >= 1.0 - 1e-12
    assert np.all(w[~on] == 0.0)
    assert w[on] == pytest.approx(2.0 * np.sin(3.0 * clock(t[on]) + 0.5), abs=1e-12)


def test_an_unknown_time_origin_is_refused_in_one_line_naming_the_field():
    with pytest.raises(ScenarioError) as info:
        parse_scenario(_doc(time_origin="later"))
    message = str(info.value)
    assert "time_origin" in message and "\n" not in message


def test_paper_fig5_absolute_is_the_papers_formulas_in_absolute_time():
    scenario = load_scenario(SCENARIOS / "paper-fig5-absolute.yaml")
    p = build_mill(scenario, load_schedule(SCHEDULES / scenario.schedule))
    table = DisturbanceTable(scenario, p, trim_mill(p), 0)
    n = int(round(scenario.duration_s / PERIOD_S))
    t, d = np.arange(n) * PERIOD_S, table.block(0, n)
    on = t >= 1.0 - 1e-12
    w_xi = -0.4 - 0.4 * (np.sin(10 * t + 3) + np.sin(7 * t))  # section 5, cm/s
    w_omega = 0.2 * np.sin(20 * t)  # kN*m
    assert d[on, table.layout.w_xi.start] / CM_S == pytest.approx(w_xi[on], abs=1e-12)
    assert d[on, table.layout.w_omega.start] / KNM == pytest.approx(w_omega[on], abs=1e-12)
    # the noise is paper-fig5's, draw for draw: only the phases of the sines differ
    relative = load_scenario(SCENARIOS / "paper-fig5.yaml")
    noise = DisturbanceTable(relative, p, trim_mill(p), 0).block(0, n)
    for block in (table.layout.e_t, table.layout.e_v):
        assert np.array_equal(d[:, block], noise[:, block])


@pytest.mark.slow
def test_the_papers_phases_move_the_pids_tension_peak_as_an_independent_closed_loop_found():
    # /work/shared/control-notes.md: an independent closed loop gives the PID's sigma peak 0.390 MPa with the
    # paper's absolute phases (0.284 with clocks from t = 1 s), averaged over paper-fig5's 16 seeds
    peaks = {}
    for name in ("paper-fig5.yaml", "paper-fig5-absolute.yaml"):
        scenario = load_scenario(SCENARIOS / name).model_copy(update={"controllers": ["pid"]})
        report = compare_controllers(scenario, load_schedule(SCHEDULES / scenario.schedule))
        peaks[name] = report["results"]["pid"]["loopers"]["4"]["sigma_peak_mpa"]
    assert peaks["paper-fig5.yaml"] == pytest.approx(0.284, abs=0.001)
    assert peaks["paper-fig5-absolute.yaml"] == pytest.approx(0.390, abs=0.001)
