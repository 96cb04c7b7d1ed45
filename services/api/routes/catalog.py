"""``/scenarios`` and ``/controllers``: what a run or a controller switch may name, from the shipped scenario
files and the controller registry."""

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool

from millsim.control.base import CONTROLLERS
from millsim.scenario import load_scenario, resolve_schedule_path
from millsim.schedule import load_schedule
from services.api.schemas import ScenarioPublic
from services.shipped import SCENARIOS_DIR

router = APIRouter(tags=["catalog"])


@router.get("/scenarios", response_model=list[ScenarioPublic])
async def list_scenarios():
    """The shipped scenarios (``schedules/scenarios/``), read now: a file edited in a checkout shows at once."""
    return await run_in_threadpool(shipped_scenarios)


@router.get("/controllers", response_model=list[str])
async def list_controllers():
    """The names ``PUT /mill/loopers/{n}/controller``, coil changes and runs accept (the registry's)."""
    return list(CONTROLLERS)


def shipped_scenarios() -> list[dict]:
    return [scenario_public(path) for path in sorted(SCENARIOS_DIR.glob("*.yaml"))]


def scenario_public(path) -> dict:
    """A scenario file's name, description, the loopers it acts on and its controller sets."""
    scenario = load_scenario(path)
    schedule = load_schedule(resolve_schedule_path(scenario, path))
    loopers = [scenario.looper] if scenario.looper is not None else list(range(1, len(schedule.stands)))
    return {
        "name": path.stem,
        "description": scenario.description,
        "schedule": scenario.schedule,
        "loopers": loopers,
        "controllers": [c.label for c in scenario.controller_sets()],
        "duration_s": scenario.duration_s,
    }
