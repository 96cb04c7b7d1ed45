"""What a sweep command or request names, found and checked before anything runs.

``millsim sweep TARGET`` and ``POST /sweeps`` take a sweep definition (a file, or a shipped one of
``schedules/sweeps/`` by name) or a scenario with the variations given beside it; overrides (samples,
controllers, seed, variations) replace the definition's fields and meet the same model. The result is a
checked ``SweepPlan`` (``millsim.sweep.plan.plan_sweep``), refused in one line naming the field otherwise.
"""

from collections.abc import Callable
from pathlib import Path

from millsim.documents import read_yaml
from millsim.errors import ScenarioError
from millsim.scenario import Scenario, load_scenario, parse_scenario, resolve_schedule_path
from millsim.schedule import Schedule, load_schedule
from millsim.sweep.definition import SweepDefinition, is_sweep_document, parse_sweep
from millsim.sweep.plan import SweepPlan, plan_sweep
from services.shipped import SCENARIOS_DIR, SCHEDULES_DIR, SWEEPS_DIR, find_shipped

OVERRIDES = ("vary", "samples", "controllers", "seed", "feedforward")


def with_overrides(doc: dict, overrides: dict) -> SweepDefinition:
    """The definition ``doc`` with the given overrides (None: keep the definition's), validated as one."""
    return parse_sweep({**doc, **{k: v for k, v in overrides.items() if k in OVERRIDES and v is not None}})


def sweep_from_target(target: str, overrides: dict) -> tuple[SweepDefinition, Scenario, Path]:
    """A definition file or shipped name, or a scenario file or shipped name with ``overrides["vary"]``: the
    definition, its scenario and the scenario's file."""
    path = Path(target)
    if not path.is_file():
        path = find_shipped(SWEEPS_DIR, target) or find_shipped(SCENARIOS_DIR, target) or path
    doc = read_yaml(path, "sweep", ScenarioError)
    if is_sweep_document(doc):
        definition = with_overrides(doc, overrides)
        scenario_path = scenario_file(definition.scenario, path.parent)
        return definition, load_scenario(scenario_path), scenario_path
    scenario = parse_scenario(doc)
    if not overrides.get("vary"):
        raise ScenarioError(f"vary: {target} is a scenario; give what varies (--vary FIELD=SPEC, e.g. ±20%)")
    defaults = {"name": scenario.name, "scenario": str(path), "samples": 100}
    return with_overrides(defaults, overrides), scenario, path


def scenario_file(name: str, near: Path | None = None) -> Path:
    """A sweep's scenario: a file next to the definition or in ``scenarios/`` beside it, else a shipped one."""
    stem = name.removesuffix(".yaml").removesuffix(".yml")
    candidates = [] if near is None else [near / name, near.parent / "scenarios" / f"{stem}.yaml"]
    for c in candidates:
        if c.is_file():
            return c
    found = find_shipped(SCENARIOS_DIR, name)
    if found is None:
        raise ScenarioError(f"scenario: '{name}' is neither next to the sweep nor a shipped scenario")
    return found


def plan_from_target(target: str, overrides: dict) -> SweepPlan:
    """The checked plan of ``millsim sweep TARGET`` with its flags."""
    definition, scenario, scenario_path = sweep_from_target(target, overrides)
    schedule = load_schedule(resolve_schedule_path(scenario, scenario_path.resolve(), SCHEDULES_DIR))
    return plan_sweep(definition, scenario, schedule)


def plan_from_request(
    sweep, overrides: dict, schedule_ref: str | None, resolve_schedule: Callable[[str], tuple]
) -> tuple[SweepPlan, dict]:
    """The checked plan of a ``POST /sweeps`` body and the definition as run (for the record): ``sweep`` a shipped
    name or an inline definition whose scenario is a shipped one; ``resolve_schedule(ref)`` gives ``(schedule,
    document, id)`` for a stored id or a shipped file name."""
    if isinstance(sweep, str):
        path = find_shipped(SWEEPS_DIR, sweep)
        if path is None:
            known = ", ".join(sorted(p.stem for p in SWEEPS_DIR.glob("*.yaml")))
            raise ScenarioError(f"sweep: '{sweep}' is not a sweep in {SWEEPS_DIR.name}/ ({known})")
        sweep = read_yaml(path, "sweep", ScenarioError)
    definition = with_overrides(sweep, overrides)
    scenario_path = find_shipped(SCENARIOS_DIR, definition.scenario)
    if scenario_path is None:
        raise ScenarioError(f"scenario: '{definition.scenario}' is not a shipped scenario")
    scenario = load_scenario(scenario_path)
    schedule: Schedule = resolve_schedule(schedule_ref or scenario.schedule)[0]
    return plan_sweep(definition, scenario, schedule), definition.model_dump(mode="json")
