"""The coil-change event: the run continues on the next schedule, at its trim, on one unbroken clock."""

import json

import numpy as np
import pytest

from millsim.errors import ScenarioError
from millsim.runner import check_events, run_scenario
from millsim.scenario import parse_scenario
from millsim.schedule import load_schedule, to_params
from millsim.units import MPA
from tests.conftest import SCHEDULES

pytestmark = pytest.mark.slow

NOISE = [
    {"channel": "e_v_cm_s", "loopers": "all", "start_s": 0.2, "signal": {"kind": "noise", "low": -0.5, "high": 0.5}}
]


def _scenario(events, duration_s=2.0, record_every=5):
    return parse_scenario(
        {
            "name": "coils",
            "schedule": "thin.yaml",
            "duration_s": duration_s,
            "record_every": record_every,
            "controllers": ["hinf"],
            "disturbances": NOISE,
            "events": events,
        }
    )


def test_run_continues_on_the_next_coil_at_its_trim():
    thin, medium = (load_schedule(SCHEDULES / f"{n}.yaml") for n in ("thin", "medium"))
    scenario = _scenario([{"kind": "coil-change", "time_s": 1.0, "schedule": "medium.yaml"}])
    r = run_scenario(scenario, thin, scenario.controller_sets()[0], coil_schedules={"medium.yaml": medium})
    assert r.ok, r.message
    assert np.allclose(np.diff(r.t_s), 0.005) and r.t_s[0] == 0.0 and r.t_s[-1] == pytest.approx(1.995)
    before, after = r.t_s < 1.0, r.t_s >= 1.0
    thin_refs, medium_refs = (to_params(s).loopers.sigma_ref_pa for s in (thin, medium))
    assert not np.allclose(thin_refs, medium_refs)
    assert np.allclose(r.sigma_ref_pa[before], thin_refs) and np.allclose(r.sigma_ref_pa[after], medium_refs)
    first = np.flatnonzero(after)[0]
    # the next coil starts at its own trim: the tensions are at the new references, not carried over
    assert np.allclose(r.sigma_pa[first], medium_refs, atol=1e-6 * MPA)
    assert np.abs(r.sigma_pa[-1] - medium_refs).max() < 1.0 * MPA  # and the noise keeps acting after the change
    assert np.abs(r.sigma_pa[-1] - medium_refs).max() > 1e-4 * MPA
    assert [e["kind"] for e in r.events] == ["coil-change"] and r.events[0]["t_s"] == pytest.approx(1.0)


def test_coil_change_without_its_schedule_is_refused_in_one_line():
    thin = load_schedule(SCHEDULES / "thin.yaml")
    scenario = _scenario(
        [
            {"kind": "setpoint", "time_s": 0.5, "looper": 2, "theta_deg": 22.0},
            {"kind": "coil-change", "time_s": 1.0, "schedule": "medium.yaml"},
        ]
    )
    with pytest.raises(ScenarioError, match=r"^events\.1 \(coil-change\): schedule 'medium.yaml' was not given"):
        run_scenario(scenario, thin, scenario.controller_sets()[0])


def test_events_after_a_coil_change_are_checked_against_the_next_mill():
    thin, thick = (load_schedule(SCHEDULES / f"{n}.yaml") for n in ("thin", "thick"))
    # 50 MPa on looper 2 is admissible on the thin mill (limit 60.8 MPa) but not on the thick one (45 MPa)
    setpoint = {"kind": "setpoint", "time_s": 1.0, "looper": 2, "sigma_mpa": 50.0}
    check_events(_scenario([setpoint]), to_params(thin))
    scenario = _scenario([{"kind": "coil-change", "time_s": 0.5, "schedule": "thick.yaml"}, setpoint])
    with pytest.raises(ScenarioError, match=r"^events\.1 \(setpoint\): looper 2: sigma_mpa=50 is outside \(0, 45"):
        check_events(scenario, to_params(thin), {"thick.yaml": thick})


def test_simulate_finds_the_coil_schedules_next_to_the_scenario(tmp_path):
    import subprocess
    import sys

    import yaml

    doc = {
        "name": "coils",
        "schedule": str(SCHEDULES / "thin.yaml"),
        "duration_s": 1.0,
        "record_every": 10,
        "controllers": ["hinf"],
        "disturbances": NOISE,
        "events": [{"kind": "coil-change", "time_s": 0.5, "schedule": str(SCHEDULES / "medium.yaml")}],
    }
    (tmp_path / "coils.yaml").write_text(yaml.safe_dump(doc))
    out = subprocess.run(
        [sys.executable, "-m", "services.cli", "simulate", str(tmp_path / "coils.yaml"), "--json"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert set(json.loads(out.stdout)["results"]["hinf"]["loopers"]) == {str(n) for n in range(1, 7)}
