"""What a worker says about a run that went wrong: one line, naming what and where."""

import math

from millsim.errors import ScenarioError
from services.regress.worker import crash_reason, kpi_health


def test_a_nan_kpi_fails_the_run_naming_the_looper():
    kpis = {
        "loopers": {
            "1": {"sigma_rms_mpa": 0.1, "settling_time_s": None},
            "2": {"sigma_rms_mpa": math.nan, "settling_time_s": 1.0},
        }
    }
    assert kpi_health(kpis) == ("nan", "KPI sigma_rms_mpa of looper 2 is nan")
    kpis["loopers"]["2"]["sigma_rms_mpa"] = 0.2
    assert kpi_health(kpis) == ("ok", "")


def test_crash_reason_is_one_line_with_the_type_and_the_place():
    try:
        {}["missing"]
    except KeyError as exc:
        reason = crash_reason(exc)
    assert reason.startswith("crashed: KeyError: 'missing' (at regress/test_worker.py:")
    assert "\n" not in reason
    try:
        raise ValueError("first line\nsecond line")
    except ValueError as exc:
        assert "second line" not in crash_reason(exc)
    assert (
        crash_reason(ScenarioError("events.0 (setpoint): looper 9 is not a looper of this mill"))
        == "events.0 (setpoint): looper 9 is not a looper of this mill"
    )
