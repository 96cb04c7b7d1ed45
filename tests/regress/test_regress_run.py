"""``millsim regress`` end to end on real executors: broken scenarios, a worsened controller, and the same
KPIs from the local process pool and from a Dask LocalCluster on 127.0.0.1."""

import re
import shutil
import xml.etree.ElementTree as ET

import pytest

from services.cli import main
from services.regress.executors import LocalPool, loopback_cluster
from services.regress.run import regress
from tests.conftest import SCENARIOS, SCHEDULES
from tests.regress.conftest import (
    cases_by_key,
    isolated_doc,
    read_summary,
    regress_args,
    write_scenario,
)

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]


@pytest.fixture(scope="module")
def pool():
    """One process pool for the module: its two workers start (and load the kernels) once."""
    with LocalPool(2) as p:
        yield p


XI = lambda value: [
    {"channel": "w_xi_cm_s", "loopers": [4], "start_s": 0.5, "signal": {"kind": "constant", "value": value}}
]


def _broken_suite(suite_dir):
    write_scenario(suite_dir, isolated_doc("good", disturbances=XI(-0.4)))
    write_scenario(suite_dir, isolated_doc("slack", disturbances=XI(50.0)))  # the strip goes slack at once
    write_scenario(suite_dir, isolated_doc("tears", disturbances=XI(-500.0)))  # pulled past its flow stress
    write_scenario(
        suite_dir,
        isolated_doc("bad-setpoint", events=[{"kind": "setpoint", "time_s": 1.0, "looper": 4, "theta_deg": 80.0}]),
    )
    write_scenario(suite_dir, "name: [unclosed\n", "garbage.yaml")


def test_broken_scenarios_fail_with_their_reason_and_the_batch_completes(suite_dir, tmp_path, capsys, pool):
    _broken_suite(suite_dir)
    baselines, report = tmp_path / "baselines", tmp_path / "report"
    argv = ["regress", str(suite_dir), "--baselines", str(baselines), "--report", str(report), "--workers", "2"]
    with pytest.raises(SystemExit) as accepted:
        main([*argv, "--update-baselines"])
    assert accepted.value.code == 1  # the good run is accepted, but failed runs can never be
    assert sorted(p.name for p in baselines.iterdir()) == ["good.json"]
    assert regress(regress_args(*argv[1:]), pool) == 1
    out = capsys.readouterr().out
    summary = read_summary(report)
    status = {s["name"]: s["status"] for s in summary["scenarios"]}
    assert status == {"good": "pass", "slack": "error", "tears": "error", "bad-setpoint": "error", "garbage": "error"}
    cases = cases_by_key(summary)
    assert re.fullmatch(r"slack at t = 0\.5\d\d s", cases["slack", "hinf/seed-0"]["reason"])
    assert cases["slack", "hinf/seed-0"]["run_status"] == "slack"
    assert cases["tears", "hinf/seed-0"]["reason"].startswith("strip break: looper 4 tension")
    assert cases["bad-setpoint", "hinf/seed-0"]["reason"].startswith("events.0 (setpoint): looper 4: theta_deg=80")
    garbage = next(s for s in summary["scenarios"] if s["name"] == "garbage")
    assert "not valid YAML" in garbage["error"] and garbage["cases"] == []
    assert "ERROR slack hinf/seed-0: slack at t = 0.5" in out and "FAIL 1/5 scenarios" in out
    junit = ET.parse(report / "junit.xml").getroot()
    assert (junit.get("tests"), junit.get("failures"), junit.get("errors")) == ("5", "0", "4")
    errors = {
        tc.get("classname"): tc.find("error").get("message")
        for tc in junit.iter("testcase")
        if tc.find("error") is not None
    }
    assert errors["millsim.regress.tears"].startswith("strip break")
    html = (report / "index.html").read_text()
    assert html.index('id="summary"') < html.index('id="sc-good"')
    figures = re.findall(r'<figure class="traces"[^>]*>(<svg.*?</svg>)</figure>', html)
    assert len(figures) == 3  # every scenario that ran has its traces, the failed ones up to the failure
    for svg in figures:  # each a well-formed SVG with a trace per looper quantity and its reference
        root = ET.fromstring(svg)
        assert root.tag == "{http://www.w3.org/2000/svg}svg"
        assert len(root.findall("{http://www.w3.org/2000/svg}polyline")) == 4


def _copy_suite(names, suite_dir):
    for name in names:
        shutil.copy(SCENARIOS / f"{name}.yaml", suite_dir)


def test_worsened_ismc_fails_where_it_matters_and_names_the_loopers(suite_dir, tmp_path, pool):
    """rho = 0 switches the sliding-mode term off: the matched speed errors of F2 and F5 come through, and under
    matched disturbances alone both sliding designs fail."""
    _copy_suite(["speed-mismatch-medium", "nominal-medium", "matched-bias"], suite_dir)
    common = [str(suite_dir), "--baselines", str(SCHEDULES / "baselines")]
    assert regress(regress_args(*common, "--report", str(tmp_path / "as-is")), pool) == 0  # the baselines hold
    assert regress(regress_args(*common, "--report", str(tmp_path / "worse"), ismc_rho=0.0), pool) == 1
    summary = read_summary(tmp_path / "worse")
    assert summary["ismc_rho"] == 0.0
    status = {k: c["status"] for k, c in cases_by_key(summary).items()}
    # the mixed design's deviations under the speed mismatch are below that baseline's absolute floors (0.005 deg,
    # 0.005 MPa rms) with or without its sliding term: there the suite cannot see rho = 0
    assert status == {
        ("speed-mismatch-medium", "hinf/seed-0"): "pass",
        ("speed-mismatch-medium", "ismc-hinf/seed-0"): "fail",
        ("speed-mismatch-medium", "h2hinf/seed-0"): "pass",
        ("speed-mismatch-medium", "ismc-h2hinf/seed-0"): "pass",
        ("nominal-medium", "hinf/seed-0"): "pass",
        ("nominal-medium", "ismc-hinf/seed-0"): "pass",
        ("nominal-medium", "h2hinf/seed-0"): "pass",
        ("nominal-medium", "ismc-h2hinf/seed-0"): "pass",
        # matched-bias gates its deviations to 0.0002 deg and MPa rms: there the mixed design's ISMC is seen
        **{("matched-bias", f"{name}/seed-0"): "pass" for name in ("pid", "hinf", "h2hinf")},
        ("matched-bias", "ismc-hinf/seed-0"): "fail",
        ("matched-bias", "ismc-h2hinf/seed-0"): "fail",
    }
    regressions = cases_by_key(summary)["speed-mismatch-medium", "ismc-hinf/seed-0"]["regressions"]
    worse_sigma = {d["looper"] for d in regressions if d["kpi"] == "sigma_rms_mpa"}
    assert {"2", "5"} <= worse_sigma
    sigma_5 = next(d for d in regressions if d["kpi"] == "sigma_rms_mpa" and d["looper"] == "5")
    assert sigma_5["change_pct"] > 50
    html = (tmp_path / "worse" / "index.html").read_text()
    assert "Regressed KPIs" in html and "ISMC rho overridden: 0.0" in html


@pytest.fixture(scope="module")
def cluster():
    """Two single-threaded worker processes on 127.0.0.1, the shape of the deployed Dask cluster."""
    with loopback_cluster(2) as c:
        yield c


def test_pool_and_cluster_give_identical_kpis(suite_dir, tmp_path, pool, cluster):
    _copy_suite(["matched-noise-thin", "agc-step-thin"], suite_dir)
    common = [str(suite_dir), "--baselines", str(SCHEDULES / "baselines")]
    assert regress(regress_args(*common, "--report", str(tmp_path / "pool")), pool) == 0
    assert regress(regress_args(*common, "--report", str(tmp_path / "dask"), "--dask", cluster.scheduler_address)) == 0
    by_pool, by_dask = read_summary(tmp_path / "pool"), read_summary(tmp_path / "dask")
    assert by_pool["executor"].startswith("local process pool")
    assert by_dask["executor"].startswith("Dask cluster tcp://127.0.0.1")
    kpis = lambda s: {k: c["kpis"] for k, c in cases_by_key(s).items()}
    assert kpis(by_pool) == kpis(by_dask)
    noise = kpis(by_pool)
    assert noise["matched-noise-thin", "hinf/seed-0"] != noise["matched-noise-thin", "hinf/seed-1"]  # seeds matter
    cluster_pids = {str(nanny.pid) for nanny in cluster.workers.values()}
    ran_on = {c["worker"].rsplit(":", 1)[1] for c in cases_by_key(by_dask).values()}
    assert ran_on and ran_on <= cluster_pids  # the runs really ran in the cluster's worker processes


def _kernel_signatures(_) -> int:
    from millsim.sim import kernel

    return len(kernel.advance.signatures)


def test_pool_workers_run_their_preloads_as_they_start():
    """``module:function`` preloads are called: the kernel is loaded before any task advances a run (its engine
    time is then the engine's alone); a plain module name is only imported."""
    with LocalPool(1, preload=("services.regress.worker", "millsim.sim.engine:load_kernel")) as loaded:
        assert loaded.submit(_kernel_signatures, None).result() == 1
    with LocalPool(1, preload=("services.regress.worker",)) as imported:
        assert imported.submit(_kernel_signatures, None).result() == 0
