"""A sweep made concrete: its members' draws (a seeded Latin hypercube), schedules and noise seeds, checked first.

``plan_sweep`` refuses, before any run, what no member could run: unknown controllers, a scenario that
changes coil, fields the schedule does not have, and a range that makes the schedule invalid, found by
putting every corner of the hypercube through the schedule validation (``parse_schedule``, the same as a
schedule file gets). The constraints of the schedule model (positive fields, gauges, reductions, angle
ranges) are linear in the draws, so a hypercube whose corners pass has no member that fails them; the
trim and the geometry are checked per member as well, and a member that fails them fails alone, with
its reason.

Member ``i``'s draws are row ``i`` of the hypercube, a function of the sweep's seed and size only; its
noise seed a function of the sweep's seed and ``i`` only: the same on any executor, in any batch.
"""

import itertools
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from millsim.control.base import LooperController, check_controller_name
from millsim.errors import MillsimError, ScenarioError
from millsim.params import MillParams
from millsim.runner import build_mill, design_loopers, scenario_options
from millsim.scenario import ControllerSet, Scenario
from millsim.schedule import Schedule, parse_schedule
from millsim.sweep.definition import SweepDefinition
from millsim.sweep.perturb import Perturbation, latin_hypercube
from millsim.sweep.spec import Dimension, resolve

MAX_CORNER_DIMENSIONS = 12  # 4096 corners, about a second of validation
NOISE_STREAM = 2  # of one sweep seed, independent of the hypercube's (perturb.HYPERCUBE_STREAM)


@dataclass(frozen=True)
class SweepPlan:
    """What every worker needs to build any member: the scenario, the nominal schedule, the dimensions."""

    name: str
    scenario: Scenario
    schedule: Schedule
    dimensions: tuple[Dimension, ...]
    controllers: tuple[str, ...]
    samples: int
    seed: int
    feedforward: str
    rank_by: str

    @cached_property
    def perturbation(self) -> Perturbation:
        return Perturbation(self.schedule, self.dimensions)

    def unit_cube(self) -> np.ndarray:
        """The members' points of the Latin hypercube (samples, dimensions) in [0, 1)."""
        return latin_hypercube(self.samples, len(self.dimensions), self.seed)

    def draws(self) -> np.ndarray:
        """Every member's draw of every dimension (samples, dimensions): factors, offsets or values."""
        return self.perturbation.draws(self.unit_cube())

    def member_seed(self, member: int) -> int:
        """Member ``member``'s noise seed."""
        return int(np.random.SeedSequence([self.seed, NOISE_STREAM, member]).generate_state(1)[0])

    def member_schedule(self, draws: np.ndarray) -> Schedule:
        """The schedule a member with these draws rolls. Not validated again (``plan_sweep`` put every corner of
        the hypercube through the schedule validation); ``mill`` still trims it."""
        return self.perturbation.schedule_at(draws)

    def member_delay(self, draws: np.ndarray) -> int:
        """A member's computation delay: its draw, or the scenario's own."""
        return self.perturbation.delay_at(draws, self.scenario.control_delay_periods)

    def mill(self, schedule: Schedule) -> MillParams:
        """The plant a member on ``schedule`` runs (the whole mill, or the scenario's isolated looper)."""
        return build_mill(self.scenario, schedule)

    def designs(self) -> dict[str, list[LooperController]]:
        """Every controller, designed once at the nominal schedule, as a real controller would be."""
        p = self.mill(self.schedule)
        options = scenario_options(self.scenario)
        cascade = self.scenario.speed_cascade
        return {
            name: design_loopers(p, ControllerSet(label=name, default=name), options, cascade)
            for name in self.controllers
        }


def plan_sweep(
    definition: SweepDefinition,
    scenario: Scenario,
    schedule: Schedule,
    *,
    samples: int | None = None,
    controllers: list[str] | None = None,
    seed: int | None = None,
) -> SweepPlan:
    """The plan of ``definition`` on its scenario and schedule (overrides from the command line or a request),
    refused in one line, before any run, if any member could not run (module docstring)."""
    if scenario.coil_change_schedules():
        raise ScenarioError(f"scenario: {scenario.name} changes coil; a sweep perturbs the one schedule it rolls")
    names = controllers or definition.controllers or [c.label for c in scenario.controller_sets()]
    for i, name in enumerate(names):
        try:
            check_controller_name(name)
        except MillsimError as exc:
            raise ScenarioError(f"controllers.{i}: {exc}") from None
    checked = definition.model_copy(
        update={k: v for k, v in {"samples": samples, "seed": seed}.items() if v is not None}
    )
    checked = type(definition).model_validate(checked.model_dump())  # the overrides meet the model's ranges too
    plan = SweepPlan(
        definition.name,
        scenario,
        schedule,
        tuple(resolve(definition.variations(), schedule)),
        tuple(names),
        checked.samples,
        checked.seed,
        definition.feedforward,
        definition.rank_by,
    )
    check_corners(plan)
    return plan


def check_corners(plan: SweepPlan) -> None:
    """Refuse a plan whose hypercube has a corner the schedule validation refuses: first each dimension alone at
    both ends (the message names it), then every corner together."""
    on_schedule = [k for k, d in enumerate(plan.dimensions) if d.group != "scenario"]
    if len(on_schedule) > MAX_CORNER_DIMENSIONS:
        raise ScenarioError(
            f"vary: {len(on_schedule)} schedule dimensions have {2 ** len(on_schedule)} corners, more than the "
            f"{2**MAX_CORNER_DIMENSIONS} checked before a sweep runs; vary fewer entries on their own "
            "(stands.FIELD draws one value for every stand, stands.*.FIELD one per stand)"
        )
    # the others at their nominal draws, or where the schedule has them (NaN) if their draws are the values
    nominal = np.array([np.nan if d.nominal is None else d.nominal for d in plan.dimensions])
    for k in on_schedule:
        d = plan.dimensions[k]
        for end in (d.low, d.high):
            draws = nominal.copy()
            draws[k] = end
            _check_corner(plan, draws, f"vary: {d.column}={end:g}")
    for ends in itertools.product(*[(plan.dimensions[k].low, plan.dimensions[k].high) for k in on_schedule]):
        draws = nominal.copy()
        draws[on_schedule] = ends
        corner = ", ".join(f"{plan.dimensions[k].column}={x:g}" for k, x in zip(on_schedule, ends))
        _check_corner(plan, draws, f"vary: the corner {corner}")


def _check_corner(plan: SweepPlan, draws: np.ndarray, where: str) -> None:
    try:
        plan.mill(parse_schedule(plan.member_schedule(draws).model_dump()))
    except MillsimError as exc:
        raise ScenarioError(f"{where} makes the schedule invalid: {exc}") from None
