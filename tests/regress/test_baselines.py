"""Baseline comparison: lower-is-better KPIs against a tolerance of max(abs, rel * |baseline|)."""

import json

import pytest

from millsim.errors import MillsimError
from services.regress.baselines import (
    compare_case,
    load_baseline,
    updated_baseline,
    write_baseline,
)
from services.regress.results import CaseResult

TOL = {"sigma_rms_mpa": {"rel": 0.05, "abs": 0.01}, "settling_time_s": {"rel": 0.1, "abs": 0.05}}


def result(key="hinf/seed-0", status="ok", reason="", **kpis):
    row = {"sigma_rms_mpa": 1.0, "settling_time_s": 2.0, "u1_rms": 0.0, **kpis}
    return CaseResult(
        "s",
        key,
        key.split("/")[0],
        0,
        status,
        reason,
        {"loopers": {"1": row}} if status == "ok" else None,
        None,
        0.1,
        "here:1",
    )


def baseline(sigma=1.0, settling=2.0, key="hinf/seed-0", tolerances=TOL):
    return {
        "scenario": "s",
        "tolerances": tolerances,
        "cases": {key: {"loopers": {"1": {"sigma_rms_mpa": sigma, "settling_time_s": settling, "u1_rms": 0.0}}}},
    }


@pytest.mark.parametrize(
    "value, verdict, status",
    [
        (1.049, "ok", "pass"),  # inside 5 %
        (1.051, "regressed", "fail"),  # just outside
        (0.94, "improved", "pass"),  # better by more than the tolerance: passes, flagged
    ],
)
def test_relative_tolerance(value, verdict, status):
    v = compare_case(result(sigma_rms_mpa=value), baseline())
    d = next(d for d in v.deltas if d.kpi == "sigma_rms_mpa")
    assert (d.verdict, v.status) == (verdict, status)
    assert d.limit == pytest.approx(0.05)


def test_absolute_floor_near_zero():
    base = baseline(sigma=0.0)
    assert compare_case(result(sigma_rms_mpa=0.009), base).status == "pass"
    v = compare_case(result(sigma_rms_mpa=0.011), base)
    assert v.status == "fail" and v.regressions[0].change_pct is None
    assert "looper 1 sigma_rms_mpa 0 -> 0.011" in v.reason


def test_no_longer_settling_is_a_regression_and_settling_now_an_improvement():
    v = compare_case(result(settling_time_s=None), baseline())
    assert v.status == "fail" and v.regressions[0].kpi == "settling_time_s"
    assert "2 -> null" in v.reason
    v = compare_case(result(settling_time_s=3.0), baseline(settling=None))
    assert v.status == "pass" and v.improvements[0].kpi == "settling_time_s"


def test_ungated_kpis_are_not_compared():
    v = compare_case(result(u1_rms=100.0), baseline())
    assert v.status == "pass" and {d.kpi for d in v.deltas} == set(TOL)


def test_failed_run_is_an_error_and_unknown_case_is_new():
    assert compare_case(result(status="slack", reason="slack at t = 1.000 s"), baseline()).status == "error"
    v = compare_case(result(key="pid/seed-0"), baseline())
    assert v.status == "new" and "--update-baselines" in v.reason
    assert compare_case(result(), None).status == "new"


def test_update_keeps_hand_edited_tolerances_and_the_last_good_entry(tmp_path):
    old = baseline(tolerances={"sigma_rms_mpa": {"rel": 0.2, "abs": 0.0}})
    old["cases"]["gone/seed-0"] = old["cases"]["hinf/seed-0"]
    crashed = result(key="hinf/seed-0", status="crashed", reason="boom")
    doc = updated_baseline("s", [crashed, result(key="ismc-hinf/seed-0", sigma_rms_mpa=0.123456789)], old)
    assert doc["tolerances"] == {"sigma_rms_mpa": {"rel": 0.2, "abs": 0.0}}
    assert doc["cases"]["hinf/seed-0"] == old["cases"]["hinf/seed-0"]  # a crash is never accepted
    assert doc["cases"]["ismc-hinf/seed-0"]["loopers"]["1"]["sigma_rms_mpa"] == 0.123457
    assert "gone/seed-0" not in doc["cases"]  # the suite no longer runs it
    path = write_baseline(tmp_path, doc)
    assert load_baseline(tmp_path, "s") == json.loads(path.read_text()) == doc


@pytest.mark.parametrize(
    "text, field",
    [
        ("{not json", "cannot read"),
        ('{"cases": []}', "cases: expected a mapping"),
        ('{"cases": {}, "tolerances": {"sigma_rms_mpa": 0.1}}', "tolerances.sigma_rms_mpa: expected"),
        ('{"cases": {}, "tolerances": {"sigma_rms_mpa": {"rel": -1}}}', "tolerances.sigma_rms_mpa: expected"),
    ],
)
def test_malformed_baseline_is_one_line_naming_the_field(tmp_path, text, field):
    (tmp_path / "s.json").write_text(text)
    with pytest.raises(MillsimError) as err:
        load_baseline(tmp_path, "s")
    assert field in str(err.value) and "\n" not in str(err.value)
