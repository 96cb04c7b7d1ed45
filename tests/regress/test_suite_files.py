"""The shipped suite: enough scenarios, every kind of disturbance and fault, modest durations, and a
baseline for every case. No simulation runs here."""

import json

import pytest

from millsim.errors import MillsimError
from services.regress.baselines import DEFAULT_TOLERANCES, baseline_path, load_baseline
from services.regress.suite import cases_of, load_suite
from tests.conftest import SCENARIOS, SCHEDULES
from tests.regress.conftest import isolated_doc, write_scenario

BASELINES = SCHEDULES / "baselines"


@pytest.fixture(scope="module")
def suite():
    return load_suite([SCENARIOS])


def _signals(scenario):
    return {(d.channel, d.signal.kind) for d in scenario.disturbances}


def _events(scenario):
    return {e.kind for e in scenario.events}


def test_suite_has_sixteen_loadable_scenarios_on_every_schedule(suite):
    assert len(suite) >= 16
    assert [e for e in suite if e.error] == []
    assert {e.scenario.schedule for e in suite} == {"paper-table2.yaml", "thin.yaml", "medium.yaml", "thick.yaml"}


def test_suite_covers_every_disturbance_and_fault(suite):
    scenarios = [e.scenario for e in suite]
    plant_wide = [s for s in scenarios if s.looper is None]
    assert any(not s.disturbances and not s.events for s in plant_wide), "nominal"
    paper = {
        ("w_xi_cm_s", "constant"),
        ("w_xi_cm_s", "sine"),
        ("w_omega_knm", "sine"),
        ("e_t_knm", "noise"),
        ("e_v_cm_s", "noise"),
    }
    assert any(paper <= _signals(s) and all(d.loopers == "all" for d in s.disturbances) for s in plant_wide)
    wanted_signals = {
        "eccentricity": ("exit_thickness_mm", "eccentricity"),
        "skid marks": ("deformation_resistance_mpa", "skid-marks"),
        "AGC gauge step": ("exit_thickness_mm", "ramp"),
        "set-up speed mismatch": ("e_v_cm_s", "constant"),
    }
    for what, signal in wanted_signals.items():
        assert any(signal in _signals(s) for s in plant_wide), what
    mismatch = wanted_signals["set-up speed mismatch"]
    speed = [d for s in plant_wide for d in s.disturbances if (d.channel, d.signal.kind) == mismatch]
    assert any(d.stands is not None for d in speed), "a speed mismatch acts on stands"
    for kind in ("setpoint", "coil-change", "asr-saturation", "tension-meter-bias", "angle-sensor-loss", "controller"):
        assert any(kind in _events(s) for s in plant_wide), kind


def test_plant_wide_scenarios_are_short_and_record_sparsely(suite):
    for e in suite:
        s = e.scenario
        if s.looper is None and e.name != "plantwide-paper":  # the 30 s run of the paper set is not ours to change
            assert s.duration_s <= 20.0 and s.record_every >= 10, e.name


def test_every_case_has_a_baseline_with_tolerances(suite):
    for e in suite:
        doc = load_baseline(BASELINES, e.name)
        assert doc is not None, f"no {baseline_path(BASELINES, e.name)}"
        assert set(doc["cases"]) == {c.key for c in cases_of(e)}, e.name
        assert set(doc["tolerances"]) <= set(DEFAULT_TOLERANCES) and doc["tolerances"], e.name
        loopers = [e.scenario.looper] if e.scenario.looper else list(range(1, 7))
        for case in doc["cases"].values():
            assert sorted(map(int, case["loopers"])) == loopers, e.name


def test_a_bad_file_is_an_entry_with_its_reason_and_the_rest_loads(suite_dir):
    write_scenario(suite_dir, isolated_doc("good"))
    write_scenario(suite_dir, "name: [unclosed\n", "garbage.yaml")
    write_scenario(suite_dir, {**isolated_doc("lost"), "schedule": "no-such-schedule.yaml"})
    write_scenario(suite_dir, isolated_doc("good"), "twin.yaml")
    entries = {e.path.name: e for e in load_suite([suite_dir])}
    assert entries["good.yaml"].error == ""
    assert "not valid YAML" in entries["garbage.yaml"].error
    assert "no-such-schedule.yaml" in entries["lost.yaml"].error and "not found" in entries["lost.yaml"].error
    assert "already used by" in entries["twin.yaml"].error
    assert all("\n" not in e.error for e in entries.values())


def test_a_missing_folder_is_refused_in_one_line(tmp_path):
    with pytest.raises(MillsimError, match=r"^dirs: .*nowhere.* neither a scenario folder nor a scenario file$"):
        load_suite([tmp_path / "nowhere"])


def test_ismc_rho_reaches_only_the_cases_that_run_ismc(suite_dir):
    doc = isolated_doc("three", controllers=["pid", "hinf", "ismc-hinf"], seeds=[3, 4])
    entry = load_suite([write_scenario(suite_dir, doc)])[0]
    rho = {(c.controller_set.label, c.seed): c.options.rho for c in cases_of(entry, ismc_rho=0.0)}
    default = cases_of(entry)[0].options.rho
    assert default > 0
    assert rho == {
        ("pid", 3): default,
        ("pid", 4): default,
        ("hinf", 3): default,
        ("hinf", 4): default,
        ("ismc-hinf", 3): 0.0,
        ("ismc-hinf", 4): 0.0,
    }
    assert [c.keep_traces for c in cases_of(entry)] == [True, False] * 3


def test_no_baseline_file_is_left_without_its_scenario(suite):
    names = {e.name for e in suite}
    for path in BASELINES.glob("*.json"):
        doc = json.loads(path.read_text())
        assert doc["scenario"] == path.stem and path.stem in names, f"{path.name} has no scenario in the suite"


def test_ismc_rho_is_a_flag_of_millsim_regress_and_never_rewrites_baselines(tmp_path):
    from services.cli import build_parser
    from services.regress.run import regress

    args = build_parser().parse_args(["regress", str(tmp_path), "--ismc-rho", "0", "--update-baselines"])
    assert args.ismc_rho == 0.0
    with pytest.raises(MillsimError, match=r"^update_baselines: refused with --ismc-rho"):
        regress(args)


def test_the_designs_made_before_the_runs_are_the_ones_the_runs_use(suite_dir, monkeypatch):
    """A scenario's ``design`` section reaches the pre-designs, so the cases find their designs in the cache;
    two scenarios that differ only there need two designs, not one."""
    from millsim.runner import scenario_options
    from services.regress import worker
    from services.regress.batch import design_tasks

    docs = [isolated_doc(f"p{p:g}", controllers=["h2hinf"], design={"h2_weight_p": p}) for p in (10.0, 30.0)]
    entries = load_suite([write_scenario(suite_dir, doc) for doc in docs])
    cases = [cases_of(entry)[0] for entry in entries]
    tasks = [task for case in cases for task in design_tasks(case).values()]
    assert [t.options.h2_weight_p for t in tasks] == [10.0, 30.0]
    used = []
    monkeypatch.setattr(worker, "design_looper", lambda p, number, name, options, cascade: used.append(options))
    for case, task in zip(cases, tasks):
        assert worker.design_task(task).error == ""
        assert used[-1] == scenario_options(case.scenario, case.options)


def test_a_plant_wide_design_is_one_synthesis_task_for_all_its_loopers(suite):
    from services.regress.batch import design_tasks

    entry = next(e for e in suite if e.name == "plantwide-paper")
    tasks = {key: task for case in cases_of(entry) for key, task in design_tasks(case).items()}
    plant = [task.controller for key, task in tasks.items() if "plant" in key]
    assert sorted(plant) == ["plant-ismc-h2hinf", "plant-ismc-hinf"]  # one per criterion, not one per looper
    assert len(tasks) == 6 + 6 + 2  # every looper's isolated ismc-hinf and ismc-h2hinf, the two plant-wide
    thin = next(e for e in suite if e.name == "plantwide-thin")
    assert all(key[4] is True for case in cases_of(thin) for key in design_tasks(case) if "plant" in key)  # cascade
