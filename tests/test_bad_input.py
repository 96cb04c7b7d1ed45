"""Bad schedules and scenarios are refused with one line naming the field and the reason, on every path."""

import copy
import subprocess
import sys

import pytest
import yaml

from millsim.errors import MillsimError, ScheduleError
from millsim.schedule import parse_schedule
from tests.conftest import SCENARIOS, SCHEDULES

PAPER = yaml.safe_load((SCHEDULES / "paper-table2.yaml").read_text())


def _mutated(edit):
    doc = copy.deepcopy(PAPER)
    edit(doc)
    return doc


def _drop_width(d):
    del d["strip"]["width_mm"]


def _thicker_pass(d):
    d["stands"][3]["exit_thickness_mm"] = 9.5  # F4 entry is F3's 9.08 mm


def _big_reduction(d):
    d["stands"][0]["exit_thickness_mm"] = 10.0  # 32 -> 10 mm is 69 %


def _unreachable_looper(d):
    d["loopers"][2] = {"pivot_depth_m": 0.9}  # roll far below the pass line


def _nan_field(d):
    d["stands"][1]["work_roll_radius_m"] = float("nan")


def _negative_field(d):
    d["loopers"][4] = {"inertia_kg_m2": -3.0}


def _no_balance(d):
    d["stand_defaults"]["max_roll_speed_m_s"] = 10.0  # F6 and F7 need more


def _angle_out_of_range(d):
    d["loopers"][1] = {"theta_ref_deg": 50.0}


CASES = {
    "missing field": (_drop_width, ["width_mm", "missing"]),
    "pass not thinner": (_thicker_pass, ["stand F4", "exit_thickness_mm", "not thinner"]),
    "reduction above 60 %": (_big_reduction, ["stand F1", "exit_thickness_mm", "60 %"]),
    "looper cannot touch the strip": (_unreachable_looper, ["looper 3", "cannot touch the strip"]),
    "non-finite number": (_nan_field, ["stand F2", "work_roll_radius_m", "finite"]),
    "negative field": (_negative_field, ["looper 5", "inertia_kg_m2", "greater than or equal to 0.1"]),
    "mass flow cannot balance": (_no_balance, ["stand F6", "max_roll_speed_m_s"]),
    "setpoint outside angle range": (_angle_out_of_range, ["looper 2", "theta_ref_deg", "angle range"]),
}


def _assert_one_line(text, words):
    lines = [ln for ln in text.strip().splitlines() if ln]
    assert len(lines) == 1, text
    assert "Traceback" not in text
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.mark.parametrize("case", CASES)
def test_python_api_refuses(case):
    edit, words = CASES[case]
    with pytest.raises(ScheduleError) as exc:
        parse_schedule(_mutated(edit))
    _assert_one_line(str(exc.value), words)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "services.cli", *args], capture_output=True, text=True, check=False)


@pytest.mark.parametrize(
    "case",
    [
        "missing field",
        "pass not thinner",
        "non-finite number",
        "mass flow cannot balance",
        "looper cannot touch the strip",
        "setpoint outside angle range",
    ],
)
def test_schedule_check_and_simulate_refuse(case, tmp_path):
    edit, words = CASES[case]
    bad = tmp_path / "bad.yaml"
    doc = _mutated(edit)
    bad.write_text(yaml.safe_dump(doc).replace(".nan", ".nan"))
    scenario = yaml.safe_load((SCENARIOS / "matched-bias.yaml").read_text())
    scenario["schedule"] = str(bad)
    (tmp_path / "scenario.yaml").write_text(yaml.safe_dump(scenario))
    for args in (["schedule", "check", str(bad)], ["simulate", str(tmp_path / "scenario.yaml"), "--json"]):
        out = _cli(*args)
        assert out.returncode == 2, out
        assert out.stdout == ""
        _assert_one_line(out.stderr, words)


def test_unknown_controller_is_refused():
    out = _cli("simulate", str(SCENARIOS / "matched-bias.yaml"), "--controllers", "lqr", "--json")
    assert out.returncode == 2
    _assert_one_line(out.stderr, ["controller", "lqr", "ismc-hinf"])


def test_unreadable_schedule_file_is_one_line(tmp_path):
    out = _cli("schedule", "check", str(tmp_path / "nope.yaml"))
    assert out.returncode == 2
    _assert_one_line(out.stderr, ["cannot read"])


def test_errors_share_one_family():
    with pytest.raises(MillsimError):
        parse_schedule(_mutated(_drop_width))


def test_an_unknown_looper_is_refused_with_the_same_line_by_every_door(paper_params):
    from millsim.errors import UnknownLooper
    from millsim.physics.trim import isolated_looper, trim_mill
    from millsim.runner import check_events, design_looper
    from millsim.scenario import parse_scenario
    from millsim.setpoint import apply_setpoint
    from millsim.signals import DisturbanceTable
    from millsim.sim.engine import Simulation

    line = "looper: 9 is not a looper of this mill (1..6)"
    scenario = parse_scenario(
        {
            "name": "x",
            "schedule": "paper-table2.yaml",
            "duration_s": 1.0,
            "controllers": ["hinf"],
            "events": [{"kind": "setpoint", "time_s": 0.5, "looper": 9, "theta_deg": 21}],
            "disturbances": [
                {"channel": "w_xi_cm_s", "loopers": [9], "start_s": 0.2, "signal": {"kind": "constant", "value": 1}}
            ],
        }
    )
    doors = {
        "setpoint": lambda: apply_setpoint(paper_params, 9, theta_rad=0.35),
        "segment": lambda: isolated_looper(paper_params, 9),
    }
    for door, call in doors.items():
        with pytest.raises(UnknownLooper) as exc:
            call()
        assert str(exc.value) == line, door
    with pytest.raises(
        MillsimError, match=r"^events\.0 \(setpoint\): looper: 9 is not a looper of this mill \(1\.\.6\)$"
    ):
        check_events(scenario, paper_params)
    with pytest.raises(UnknownLooper, match=r"^disturbances\.0\.loopers: 9 is not a looper of this mill \(1\.\.6\)$"):
        DisturbanceTable(scenario, paper_params, trim_mill(paper_params), 0)
    # a segment names its own loopers, not the mill's first ones
    segment = Simulation(isolated_looper(paper_params, 4), [design_looper(paper_params, 4, "hinf")])
    with pytest.raises(UnknownLooper, match=r"^looper: 5 is not a looper of this mill \(4\.\.4\)$"):
        segment.switch_controller(5, segment.controllers[0])
