"""The recorded table of mixed designs is shown only while the code still gives its default and PID rows, and the
live mill's controller follows the delay-check rule (services/docs/mixed_designs.py, control_sections.py)."""

import copy
import json
from pathlib import Path

import pytest

from services.docs.control_sections import best_delay_safe
from services.docs.measurements import read_measurement
from services.docs.mixed_designs import DEFAULT_ROW, require_current_recording
from services.docs.regions import DocsError

ROOT = Path(__file__).resolve().parents[2]
SCHEDULES = ROOT / "schedules"


@pytest.fixture(scope="module")
def recording():
    return read_measurement(ROOT, "mixed-designs")


def _never_simulated():
    raise AssertionError("the check should have stopped before it needed the scenario runs")


def test_a_recording_made_with_other_defaults_is_refused(recording):
    doc = copy.deepcopy(recording)
    doc["figures"]["rows"][DEFAULT_ROW]["options"]["gamma_max_factor"] = 3.0
    with pytest.raises(DocsError, match=r"mixed-designs\.json .*its defaults are not ControllerOptions'"):
        require_current_recording(doc, SCHEDULES, _never_simulated)


@pytest.mark.slow
def test_a_recording_whose_default_design_the_code_no_longer_gives_is_refused(recording):
    doc = copy.deepcopy(recording)
    doc["figures"]["rows"][DEFAULT_ROW]["gamma"] *= 1.01
    with pytest.raises(DocsError, match=r"default gamma .* the code gives"):
        require_current_recording(doc, SCHEDULES, _never_simulated)


def test_a_recording_whose_kpis_the_code_no_longer_gives_is_refused(recording, monkeypatch):
    import services.docs.mixed_designs as module

    # the linear figures as recorded, so only the KPIs are compared: with themselves, one of them moved by 10 %
    default = recording["figures"]["rows"][DEFAULT_ROW]
    monkeypatch.setattr(module, "paper_synthesis", lambda schedules, name: default)
    reports = {
        scenario: {"results": {c: {"loopers": {"4": dict(row[scenario])}} for c, row in pairs}}
        for scenario in default["kpis"]
        for pairs in [[("ismc-h2hinf", default["kpis"]), ("pid", recording["figures"]["rows"]["pid"]["kpis"])]]
    }
    require_current_recording(recording, SCHEDULES, lambda: reports)
    reports["paper-fig5"]["results"]["pid"]["loopers"]["4"]["sigma_peak_mpa"] *= 1.1
    with pytest.raises(DocsError, match=r"pid sigma_peak_mpa on paper-fig5"):
        require_current_recording(recording, SCHEDULES, lambda: reports)


def test_the_live_controller_rule_wants_delay_safety_everywhere_then_the_pid_beaten_then_the_mean():
    row = lambda name, passes, worst, mean: {"name": name, "passes": passes, "worst_ratio": worst, "mean_ratio": mean}
    rows = [
        row("fast", False, 0.1, 0.05),  # unstable with a period of delay somewhere
        row("mixed", True, 0.9, 0.3),
        row("lopsided", True, 1.2, 0.1),  # worse than the PID on one deviation
        row("sliding", True, 0.95, 0.2),
    ]
    assert best_delay_safe(rows) == "sliding"
    with pytest.raises(DocsError, match="no shipped design"):
        best_delay_safe(rows[:1])


def test_the_recording_says_where_and_how_it_was_made(recording):
    assert recording["command"] == "benchmarks/mixed_designs.py --record"
    assert set(recording["machine"]) >= {"cpu", "nproc", "cvxpy", "clarabel"}
    rows = recording["figures"]["rows"]
    assert json.dumps(rows[DEFAULT_ROW]["options"]) and rows[DEFAULT_ROW]["worst_ratio_to_pid"] < 1.0


def test_plantwide_paper_shows_the_live_mills_controller_first():
    from millsim.scenario import load_scenario
    from services.settings import LIVE_CONTROLLER, Settings

    scenario = load_scenario(SCHEDULES / "scenarios" / "plantwide-paper.yaml")
    assert scenario.controller_sets()[0].default == LIVE_CONTROLLER == Settings().controller
