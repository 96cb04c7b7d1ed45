"""One group of sweep members on one BatchSimulation, each reduced to its KPIs as the blocks arrive.

A group is some members under every controller of the plan: member ``i`` rolls its own plant (its
schedule from its draws) with its own noise seed under each controller, so the controllers meet the same
members. Its disturbances are sampled once per block and shared by its lanes. Nothing of the records
outlives a block: each is folded into a ``KpiAccumulator`` and its buffer given back to the engine, so a
group's memory does not depend on how long it runs, and a sweep's not on how many groups it has.
"""

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from millsim.batch_runner import drive_batch
from millsim.control.base import LooperController
from millsim.errors import MillsimError
from millsim.kpi_stream import KpiAccumulator
from millsim.params import MillParams
from millsim.physics.trim import trim_mill
from millsim.runner import apply_event, design_looper, event_period, scenario_options
from millsim.scenario import Event
from millsim.signals import DisturbanceBatch, DisturbanceTable
from millsim.sim import kernel
from millsim.sim.batch import BatchMember, BatchSimulation, LaneBlock
from millsim.sim.engine import STATUS_NAMES
from millsim.sweep.plan import SweepPlan

# periods per advance: the records of a group's block stay in the cache until they are folded (a 2-stand lane
# records 120 bytes a period: 200 periods of 100 lanes are 2.4 MB)
BLOCK_PERIODS = 200
DISTURBANCE_PERIODS_AHEAD = 1000  # sampled at once: a fifth of the numpy steps, 2.3 MB for 36 members of a looper


@dataclass(frozen=True)
class MemberGroup:
    """What a worker runs: members ``members`` of ``plan`` with their ``draws`` (one row each), under
    ``designs`` (every controller of the plan, designed at the nominal schedule)."""

    plan: SweepPlan
    designs: dict[str, list[LooperController]]
    members: tuple[int, ...]
    draws: np.ndarray


@dataclass(frozen=True)
class MemberOutcome:
    """One member under one controller: ``status`` ok, slack, diverged, strip-break, angle-range or schedule
    (its schedule could not be rolled); ``kpis`` as ``run_kpis`` gives them, for the members that are ok."""

    member: int
    controller: str
    status: str
    reason: str
    kpis: dict | None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass(frozen=True)
class GroupOutcome:
    """A group's outcomes (member by member, controllers in the plan's order), the simulated member-seconds,
    and where its wall time went: the engine's advances, sampling the disturbances, folding the KPIs."""

    outcomes: list[MemberOutcome]
    member_seconds: float
    wall_s: float
    engine_s: float
    disturbances_s: float
    reduction_s: float


@dataclass(frozen=True)
class GroupLanes:
    """A group made into the engine's lanes: one per member and controller (``lane_member``: member and
    controller), each member's disturbance table, the outcomes of members whose schedule failed, and the
    nominal mill (the set-up model's, and the one a controller event's design is made at)."""

    lanes: list[BatchMember]
    tables: list[DisturbanceTable]
    lane_member: list[tuple[int, str]]
    outcomes: dict[tuple[int, str], MemberOutcome]
    nominal: MillParams

    def disturbances(self) -> DisturbanceBatch:
        """The members' disturbances, block by block, a column per table: a member's lanes are given the same
        table, so ``BatchSimulation`` reads them from its one column."""
        return DisturbanceBatch(self.tables, DISTURBANCE_PERIODS_AHEAD)


def group_lanes(group: MemberGroup) -> GroupLanes:
    """Every member of ``group`` on its own plant and noise seed, under every controller of the plan."""
    plan, scenario = group.plan, group.plan.scenario
    out = GroupLanes([], [], [], {}, plan.mill(plan.schedule))
    setup = out.nominal if plan.feedforward == "nominal" else None
    for member, draws in zip(group.members, group.draws):
        try:
            p = plan.mill(plan.member_schedule(draws))
            op = trim_mill(p)
        except MillsimError as exc:
            for name in plan.controllers:
                out.outcomes[member, name] = MemberOutcome(member, name, "schedule", str(exc), None)
            continue
        like = out.tables[0] if out.tables else None  # its mill-independent signals, shared
        out.tables.append(DisturbanceTable(scenario, p, op, plan.member_seed(member), like))
        delay = plan.member_delay(draws)
        for name in plan.controllers:
            lane = BatchMember(p, group.designs[name], out.tables[-1], scenario.speed_cascade, delay, setup, op)
            out.lanes.append(lane)
            out.lane_member.append((member, name))
    return out


def run_group(group: MemberGroup, progress: Callable[[float], None] | None = None) -> GroupOutcome:
    """Run every member of ``group`` under every controller; ``progress(fraction)`` after each block."""
    t0 = time.perf_counter()
    plan, scenario = group.plan, group.plan.scenario
    built = group_lanes(group)
    timing = {"engine": 0.0, "disturbances": 0.0, "reduction": 0.0}
    n_total = int(round(scenario.duration_s / scenario.control_period_s))
    if built.lanes:
        _run_lanes(group, built, timing, progress, n_total)
    ordered = [built.outcomes[m, name] for m in group.members for name in plan.controllers]
    wall = time.perf_counter() - t0
    member_s = len(built.lanes) * scenario.duration_s
    return GroupOutcome(ordered, member_s, wall, timing["engine"], timing["disturbances"], timing["reduction"])


def _run_lanes(group: MemberGroup, built: GroupLanes, timing, progress, n_total) -> None:
    scenario, lanes, nominal = group.plan.scenario, built.lanes, built.nominal
    batch = BatchSimulation(
        lanes, period_s=scenario.control_period_s, substeps=scenario.substeps, record_every=scenario.record_every
    )
    acc = KpiAccumulator([m.params for m in lanes], scenario.window_start_s())
    banks = [sim.bank for sim in batch.members]
    options = scenario_options(scenario)
    sampler = built.disturbances()

    def disturbances(k0: int, k1: int) -> np.ndarray:
        start = time.perf_counter()
        dist = sampler.block(k0, k1)
        timing["disturbances"] += time.perf_counter() - start
        return dist

    def fold(k0: int, dist: np.ndarray, block: LaneBlock) -> None:
        start = time.perf_counter()
        acc.add(block, dist, k0, batch.period_s, banks)
        timing["reduction"] += time.perf_counter() - start
        if progress is not None:
            progress(batch.k / n_total)

    def apply(b: int, event: Event) -> None:
        sim = batch.members[b]
        if event.kind == "controller":  # designed at the nominal schedule, as the sweep's own controllers
            sim.switch_controller(event.looper, design_looper(nominal, event.looper, event.controller, options))
        else:
            apply_event(sim, event, options)
        acc.references_changed()

    events = sorted(scenario.events, key=lambda e: e.time_s)
    periods = [event_period(e, scenario) for e in events]
    start = time.perf_counter()
    drive_batch(
        batch,
        disturbances,
        [events] * len(lanes),
        [n_total] * len(lanes),
        [periods] * len(lanes),
        fold,
        apply,
        True,
        BLOCK_PERIODS,
    )
    timing["engine"] += time.perf_counter() - start - timing["disturbances"] - timing["reduction"]
    for b, (sim, (member, name)) in enumerate(zip(batch.members, built.lane_member)):
        built.outcomes[member, name] = _outcome(sim, acc, b, member, name)


def _outcome(sim, acc: KpiAccumulator, b: int, member: int, name: str) -> MemberOutcome:
    if sim.status != kernel.OK:
        status = STATUS_NAMES[sim.status]
        return MemberOutcome(member, name, status, f"{status} at t = {sim.t_s:.3f} s", None)
    kind, reason = acc.failure(b)
    return MemberOutcome(member, name, kind, reason, acc.kpis(b) if kind == "ok" else None)
