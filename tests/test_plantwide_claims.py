"""Issue 14 on plantwide-paper: isolated and plant-wide designs side by side, through the commands a user runs."""

import json
import subprocess
import sys

import pytest

from services.analysis import isolated_looper_kpis, simulate_report, steady_state_indices
from tests.conftest import SCENARIOS, SCHEDULES

PLANTWIDE = SCENARIOS / "plantwide-paper.yaml"


@pytest.fixture(scope="module")
def side_by_side():
    """The issue's command: the six isolated ismc-hinf designs and the plant-wide ones, in one run."""
    out = subprocess.run(
        [sys.executable, "-m", "services.cli", "simulate", str(PLANTWIDE), "--json"]
        + ["--controllers", "ismc-hinf", "plant-ismc-hinf", "plant-ismc-h2hinf"],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)["results"]


@pytest.mark.slow
def test_both_designs_run_side_by_side(side_by_side):
    assert set(side_by_side) == {"ismc-hinf", "plant-ismc-hinf", "plant-ismc-h2hinf"}
    assert all(r["status"] == "ok" and len(r["loopers"]) == 6 for r in side_by_side.values())


@pytest.mark.slow
def test_the_plant_wide_mixed_design_calms_looper_1_and_no_looper_gets_worse(side_by_side):
    today, plant = side_by_side["ismc-hinf"]["loopers"], side_by_side["plant-ismc-h2hinf"]["loopers"]
    assert today["1"]["theta_peak_deg"] > 4.0  # the swing issue 14 was filed for
    assert plant["1"]["theta_peak_deg"] < 1.5
    for n in today:
        for kpi in ("theta_rms_deg", "sigma_rms_mpa"):
            assert plant[n][kpi] <= today[n][kpi], (n, kpi)


@pytest.mark.slow
def test_no_integral_controller_beats_the_steady_state_part_of_the_index(side_by_side):
    """Why "index at most 1.25x alone" cannot hold at the first loopers: their steady-state part alone is above
    it, and every design's measured index is above its steady-state part."""
    _, runs = simulate_report(PLANTWIDE, ["ismc-hinf"])
    floor = steady_state_indices(PLANTWIDE, runs["ismc-hinf"])
    alone = isolated_looper_kpis(PLANTWIDE, "ismc-hinf")
    assert floor["1"] > 1.25 * alone["1"]["hinf_index"]
    assert floor["6"] < alone["6"]["hinf_index"]  # the last looper has no gap downstream to carry
    for label, result in side_by_side.items():
        for n, kpis in result["loopers"].items():
            assert kpis["hinf_index"] > floor[n], (label, n)


@pytest.mark.slow
def test_synth_without_looper_reports_the_coupled_design():
    out = subprocess.run(
        [sys.executable, "-m", "services.cli", "synth", str(SCHEDULES / "medium.yaml")]
        + ["--controller", "plant-h2hinf", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    report = json.loads(out.stdout)
    assert report["gamma"] < report["gamma_isolated_designs"]
    assert report["spectral_radius_delay_1"] < 1.0 and report["synthesis_s"] > 0.0
    assert sorted(report["loopers"], key=int) == ["1", "2", "3", "4", "5", "6"]
    assert all(len(entry["K"]) == 2 and len(entry["K"][0]) == 7 for entry in report["loopers"].values())
    assert len(report["poles"]) == 43 and max(pole[0] for pole in report["poles"]) < 0.0
    assert report["h2_norm"] <= report["h2_bound"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--controller", "plant-hinf", "--looper", "4"], "plant-wide design of every looper"),
        (["--controller", "hinf"], "'hinf' designs one looper; give --looper"),
        (["--controller", "hinf", "--looper", "4", "--speed-cascade"], "--speed-cascade: only a plant-wide"),
    ],
)
def test_synth_refuses_a_looper_design_without_looper_and_the_reverse(args, message):
    out = subprocess.run(
        [sys.executable, "-m", "services.cli", "synth", str(SCHEDULES / "medium.yaml"), *args],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 2
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1
