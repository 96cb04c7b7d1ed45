"""Sweeps end to end: a member's KPIs are those of its run alone, the same in any group and on any executor (the
local pool and a 2-worker Dask LocalCluster), the summary has the shape the issue asks for, and bad specs are
refused in one line before anything starts."""

import csv
import json
import multiprocessing
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from millsim.kpi import run_kpis
from millsim.physics.trim import trim_mill
from millsim.runner import BLOCK_PERIODS, assemble_result
from millsim.scenario import load_scenario
from millsim.schedule import load_schedule
from millsim.signals import DisturbanceTable
from millsim.sim.engine import Simulation
from millsim.sweep.definition import parse_sweep
from millsim.sweep.members import MemberGroup, run_group
from millsim.sweep.plan import plan_sweep
from services.cli import build_parser, main
from services.regress.executors import DaskCluster, InProcess, LocalPool, loopback_cluster
from services.sweep.command import sweep_command
from services.sweep.run import run_sweep
from tests.conftest import ROOT, SCENARIOS, SCHEDULES

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

VARY = ["stands.deformation_resistance_mpa=±20%", "strip.youngs_modulus_mpa=±30%", "control_delay_periods=0..1"]


def _plan(samples=12, controllers=("hinf", "ismc-h2hinf"), duration_s=2.0, feedforward="nominal"):
    scenario = load_scenario(SCENARIOS / "paper-fig5.yaml").model_copy(update={"duration_s": duration_s})
    definition = parse_sweep(
        {
            "name": "t",
            "scenario": "paper-fig5",
            "vary": VARY,
            "samples": samples,
            "controllers": list(controllers),
            "feedforward": feedforward,
        }
    )
    return plan_sweep(definition, scenario, load_schedule(SCHEDULES / "paper-table2.yaml"))


def _alone(plan, designs, member: int, name: str) -> dict:
    """Member ``member`` under ``name`` as a run of its own: a Simulation of its plant, fed its disturbances."""
    draws = plan.draws()[member]
    p = plan.mill(plan.member_schedule(draws))
    setup = plan.mill(plan.schedule) if plan.feedforward == "nominal" else None
    sc = plan.scenario
    sim = Simulation(
        p, designs[name], cascade=sc.speed_cascade, control_delay_periods=plan.member_delay(draws), setup_params=setup
    )
    table = DisturbanceTable(sc, p, trim_mill(p), plan.member_seed(member))
    n_total = int(round(sc.duration_s / sc.control_period_s))
    blocks, dists = [], []
    for k0 in range(0, n_total, BLOCK_PERIODS):
        dist = table.block(k0, min(n_total, k0 + BLOCK_PERIODS))
        blocks.append(sim.advance(dist))
        dists.append(dist[blocks[-1].k - k0])
    return run_kpis(assemble_result(sim, blocks, dists, []), sc.window_start_s())


@pytest.mark.parametrize("feedforward", ["nominal", "member"])
def test_a_members_kpis_are_those_of_its_run_alone(feedforward):
    plan = _plan(samples=6, feedforward=feedforward)
    designs = plan.designs()
    outcomes = run_group(MemberGroup(plan, designs, tuple(range(6)), plan.draws())).outcomes
    assert [(o.member, o.controller) for o in outcomes] == [(m, c) for m in range(6) for c in plan.controllers]
    assert {plan.member_delay(row) for row in plan.draws()} == {0, 1}  # some members run with a period of delay
    for o in outcomes[:4] + outcomes[-2:]:
        want = _alone(plan, designs, o.member, o.controller)
        for number, row in want["loopers"].items():
            for kpi, value in row.items():
                got = o.kpis["loopers"][number][kpi]
                assert got == pytest.approx(value, rel=1e-9, abs=1e-12) if value is not None else got is None, kpi
    # the members differ: the comparison is not of one run twelve times
    assert len({o.kpis["loopers"]["4"]["sigma_peak_mpa"] for o in outcomes}) == len(outcomes)


def test_a_member_is_the_same_in_any_group():
    plan = _plan()
    designs, draws = plan.designs(), plan.draws()
    together = run_group(MemberGroup(plan, designs, tuple(range(plan.samples)), draws)).outcomes
    alone = run_group(MemberGroup(plan, designs, (7,), draws[7:8])).outcomes
    assert alone == [o for o in together if o.member == 7]


@pytest.fixture(scope="module")
def cluster():
    with loopback_cluster(2) as c:
        yield c


def test_pool_and_cluster_give_identical_member_kpis(cluster):
    plan = _plan(samples=16)
    with LocalPool(2) as pool:
        by_pool = run_sweep(plan, pool)
    with DaskCluster(cluster.scheduler_address) as dask:
        by_dask = run_sweep(plan, dask)
    here = run_sweep(plan, InProcess())
    assert by_pool.outcomes == by_dask.outcomes == here.outcomes
    assert by_pool.executor.startswith("local process pool") and by_dask.executor.startswith(
        "Dask cluster tcp://127.0.0.1"
    )
    assert len(by_pool.outcomes) == 32 and all(o.ok for o in by_pool.outcomes)


def test_the_json_summary_and_the_report(tmp_path, capsys):
    argv = ["sweep", "paper-looper-k-e", "--samples", "8", "--controllers", "pid", "hinf", "--seed", "3"]
    argv += ["--json", "--report", str(tmp_path)]
    summary = sweep_command(build_parser().parse_args(argv), InProcess())
    printed = json.loads(capsys.readouterr().out)
    assert printed == summary and printed["samples"] == 8
    for name in ("pid", "hinf"):
        c = printed["controllers"][name]
        assert c["failed_fraction"] == 0.0
        for kpi in ("theta_rms_deg", "sigma_peak_mpa", "hinf_index", "settling_time_s"):
            d = c["loopers"]["4"][kpi]
            assert set(d) >= {"median", "p95", "max"}
        d = c["loopers"]["4"]["sigma_rms_mpa"]
        assert 0 < d["median"] <= d["p95"] <= d["max"]
        worst = c["worst_members"]
        assert len(worst) == 5 and set(worst[0]["parameters"]) == {
            "stands.deformation_resistance_mpa.factor",
            "strip.youngs_modulus_mpa.factor",
        }
        peaks = [w["loopers"]["4"]["sigma_peak_mpa"] for w in worst]  # ranked by sigma_peak_mpa, the default
        assert peaks == sorted(peaks, reverse=True) and peaks[0] == c["loopers"]["4"]["sigma_peak_mpa"]["max"]
    assert json.loads((tmp_path / "summary.json").read_text()) == {k: v for k, v in printed.items() if k != "report"}
    with (tmp_path / "members.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 16 and {r["controller"] for r in rows} == {"pid", "hinf"}
    assert float(rows[0]["looper4.sigma_rms_mpa"]) > 0
    html = (tmp_path / "index.html").read_text()
    figures = dict(re.findall(r'<figure class="sweep" id="([a-z-]+)">(<svg.*?</svg>)</figure>', html))
    assert list(figures) == ["distributions", "kpi-vs-parameters"]  # no failure region: nothing failed
    assert "No member failed" in html
    scatter = ET.fromstring(figures["kpi-vs-parameters"])
    for name in ("pid", "hinf"):  # a panel per KPI and parameter, each with a point per member
        paths = [p for p in scatter.iter("{http://www.w3.org/2000/svg}path") if p.get("data-series") == name]
        assert [p.get("d").count("M") for p in paths] == [8] * 4 * 2


def test_a_commands_forked_pool_gives_the_member_kpis_of_this_process(tmp_path):
    argv = ["sweep", "paper-looper-k-e", "--samples", "8", "--controllers", "pid", "hinf", "--seed", "3", "--json"]
    command = [sys.executable, "-m", "services.cli", *argv, "--workers", "2", "--report", str(tmp_path / "pool")]
    done = subprocess.run(command, check=False, capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["executor"] == "local process pool, 2 forked workers"
    sweep_command(build_parser().parse_args([*argv, "--report", str(tmp_path / "here")]), InProcess())
    members = [(tmp_path / d / "members.csv").read_text() for d in ("pool", "here")]
    assert members[0] == members[1] and members[0].count("\n") == 17


@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (["--vary", "stands.foo_mpa=±20%"], "vary.0: stands.foo_mpa: foo_mpa is not a numeric field of the stand"),
        (
            ["--vary", "stands.exit_thickness_mm=±40%"],
            "vary: stands.exit_thickness_mm.factor=0.6 makes the schedule invalid",
        ),
        (["--vary", "strip.youngs_modulus_mpa=30%"], "vary.0: strip.youngs_modulus_mpa: '30%' is not ±P%, ±X or a..b"),
        (["--vary", VARY[0], "--samples", "0"], "samples: Input should be greater than or equal to 1"),
        (["--vary", VARY[0], "--samples", "100000000"], "samples: Input should be less than or equal to 100000"),
        (["--vary", VARY[0], "--controllers", "hinf", "nope"], "controllers.1: controller: unknown name 'nope'"),
        ([], "vary: paper-fig5 is a scenario; give what varies"),
    ],
)
def test_bad_specs_are_refused_in_one_line_before_anything_starts(argv, line, capsys):
    before = set(multiprocessing.active_children())
    with pytest.raises(SystemExit) as exit_:
        main(["sweep", "paper-fig5", *argv])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"millsim: error: {line}") and err.count("\n") == 1, err
    assert set(multiprocessing.active_children()) == before  # no pool was started


def test_a_definition_file_and_its_scenario_next_to_it(tmp_path, capsys):
    (tmp_path / "scenarios").mkdir()
    scenario = load_scenario(SCENARIOS / "matched-bias.yaml").model_dump(mode="json")
    scenario.update({"name": "short-bias", "duration_s": 1.5, "schedule": str(SCHEDULES / "paper-table2.yaml")})
    (tmp_path / "scenarios" / "short-bias.yaml").write_text(json.dumps(scenario))
    sweeps = tmp_path / "sweeps"
    sweeps.mkdir()
    doc = {"name": "mine", "scenario": "short-bias", "vary": ["loopers.inertia_kg_m2=±15%"], "samples": 3}
    (sweeps / "mine.yaml").write_text(json.dumps(doc))
    summary = sweep_command(build_parser().parse_args(["sweep", str(sweeps / "mine.yaml"), "--json"]), InProcess())
    assert summary["scenario"] == "short-bias" and list(summary["controllers"]) == [
        "pid",
        "hinf",
        "ismc-hinf",
        "h2hinf",
        "ismc-h2hinf",
    ]
    assert np.isclose(summary["dimensions"][0]["low"], 0.85)
    capsys.readouterr()
