"""Runs of scenarios on one BatchSimulation: the nightly regression's cases that share a mill, and sweep members.

``drive_batch`` steps a batch through its members' scenario events, as ``run_scenario`` steps one
simulation: up to each event in blocks of ``BLOCK_PERIODS``, the event applied to the members it belongs
to, a member that stopped (slack, diverged) hearing of no further event. ``run_together`` runs several
``RunRequest`` s that way and gives each its ``SimResult``, the one ``run_scenario`` gives it alone: a
member's trajectory in a batch is its trajectory alone (``tests/sim/test_batch.py``), and block boundaries
change nothing (``tests/test_batch_runner.py`` compares the KPIs). ``fold_together`` runs them the same way but
keeps no result: each run's KPIs and strip break are folded as the blocks arrive (``millsim.kpi_stream``), and
traces are taken from the records only for the runs that want them (what the nightly regression needs).
"""

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from millsim.control.base import ControllerOptions
from millsim.errors import ScenarioError
from millsim.health import strip_break_reason
from millsim.kpi_stream import BREAK_J, BREAK_T, BREAK_VALUE, KpiAccumulator
from millsim.params import MillParams
from millsim.physics.trim import OperatingPoint, trim_mill
from millsim.runner import (
    BLOCK_PERIODS,
    DEFAULT_OPTIONS,
    apply_event,
    assemble_result,
    build_mill,
    check_events,
    design_loopers,
    event_period,
    scenario_options,
)
from millsim.scenario import ControllerSet, Event, Scenario
from millsim.schedule import Schedule, hashed_once
from millsim.signals import DisturbanceBatch, DisturbanceTable
from millsim.sim import kernel
from millsim.sim.batch import BatchMember, BatchSimulation, LaneBlock
from millsim.sim.engine import STATUS_NAMES, Block, member_block
from millsim.sim.result import SimResult

Disturbances = Callable[[int, int], np.ndarray]  # (k0, k1) -> (k1 - k0, n_disturbances, len(batch.tables)), SI
OnAdvance = Callable[[int, np.ndarray, LaneBlock], None]  # (k0, dist, lanes) after every advance
ApplyEvent = Callable[[int, Event], None]  # (member, event) at the event's period


@dataclass(frozen=True)
class RunRequest:
    """What ``run_scenario`` takes: a scenario on a schedule under one controller set, with one noise seed."""

    scenario: Scenario
    schedule: Schedule
    controller_set: ControllerSet
    seed: int
    options: ControllerOptions = DEFAULT_OPTIONS


def drive_batch(
    batch: BatchSimulation,
    disturbances: Disturbances,
    events: Sequence[Sequence[Event]],
    n_totals: Sequence[int],
    event_periods: Sequence[Sequence[int]],
    on_advance: OnAdvance,
    apply_event: ApplyEvent,
    release_records: bool = False,
    block_periods: int = BLOCK_PERIODS,
) -> None:
    """Advance member ``b`` of ``batch`` to period ``n_totals[b]`` (then ``finish`` it), meeting ``events[b]`` (in
    time order) at ``event_periods[b]``, in blocks of at most ``block_periods`` that end at every member's events
    and ends.

    ``release_records``: ``on_advance`` keeps nothing of the records, so each advance's buffer goes back to the
    engine once it has returned (``BatchSimulation.release_records``) and the next advance writes into it."""
    stops = sorted({k for periods in event_periods for k in periods} | set(n_totals))
    due = [list(zip(periods, evs)) for periods, evs in zip(event_periods, events)]
    for k_stop in stops:
        while batch.k < k_stop and batch.running.any():
            k0 = batch.k
            dist = disturbances(k0, min(k_stop, k0 + block_periods))
            lanes = batch.advance_lanes(dist)
            on_advance(k0, dist, lanes)
            del lanes
            if release_records:  # unless a profiler's frame still holds a view (Dask's): fresh memory then
                batch.release_records(if_unused=True)
        for b, sim in enumerate(batch.members):
            while due[b] and due[b][0][0] == k_stop:
                _, event = due[b].pop(0)
                if sim.status == kernel.OK:
                    apply_event(b, event)
            if n_totals[b] == k_stop:
                batch.finish(b)


def check_together(requests: Sequence[RunRequest]) -> None:
    """Refuse runs that cannot share one batch: engine settings that differ, coil changes."""
    first = requests[0].scenario
    for i, r in enumerate(requests):
        s = r.scenario
        if s.coil_change_schedules():
            raise ScenarioError(f"runs.{i}: a coil change restarts the run on another mill; run it alone")
        for name in ("control_period_s", "substeps", "record_every"):
            if getattr(s, name) != getattr(first, name):
                raise ScenarioError(f"runs.{i}: {name}={getattr(s, name)} differs from the first run's")


@dataclass
class TogetherRuns:
    """The requests of ``run_together`` as members of one batch, ready to be driven through their events."""

    batch: BatchSimulation
    tables: list[DisturbanceTable]
    options: list[ControllerOptions]
    events: list[list[Event]]  # each member's, in time order
    periods: list[list[int]]  # the periods they happen at
    n_totals: list[int]  # each member's length, in control periods

    @classmethod
    def of(cls, requests: Sequence[RunRequest]) -> "TogetherRuns":
        """Each request's mill, controllers (designed as ``run_scenario`` designs them) and disturbances."""
        check_together(requests)
        first = requests[0].scenario
        members, tables, options = [], [], []
        designs: dict[tuple, list] = {}  # runs that share a mill and a controller set share its designs
        mills: dict[tuple, tuple[MillParams, OperatingPoint]] = {}  # params are never changed in place
        shared: dict[tuple, DisturbanceTable] = {}
        digest = hashed_once()  # a batch's requests share one or two schedules
        for r in requests:
            where = (digest(r.schedule), r.scenario.looper)  # what build_mill builds from
            if where not in mills:
                p = build_mill(r.scenario, r.schedule)
                mills[where] = p, trim_mill(p)
            p, op = mills[where]
            check_events(r.scenario, p)
            options.append(scenario_options(r.scenario, r.options))
            # runs of one scenario on one mill with one seed (under different controllers) have the same
            # disturbances: one table, which the batch samples once for all of them (_stacked)
            noise = (id(r.scenario), *where, r.seed)
            if noise not in shared:
                shared[noise] = DisturbanceTable(r.scenario, p, op, r.seed)
            tables.append(shared[noise])
            cascade = r.scenario.speed_cascade  # a plant-wide design models the cascade when the run has it
            key = (*where, r.controller_set.model_dump_json(), options[-1], cascade)
            if key not in designs:
                designs[key] = design_loopers(p, r.controller_set, options[-1], cascade)
            delay = r.scenario.control_delay_periods
            members.append(BatchMember(p, designs[key], tables[-1], cascade, delay, trim=op))
        batch = BatchSimulation(
            members, period_s=first.control_period_s, substeps=first.substeps, record_every=first.record_every
        )
        events = [sorted(r.scenario.events, key=lambda e: e.time_s) for r in requests]
        periods = [[event_period(e, r.scenario) for e in evs] for r, evs in zip(requests, events)]
        n_totals = [int(round(r.scenario.duration_s / r.scenario.control_period_s)) for r in requests]
        return cls(batch, tables, options, events, periods, n_totals)

    def drive(self, on_advance: OnAdvance, after_event: Callable[[int], None] | None = None) -> list[list[dict]]:
        """Run every member to the end (``drive_batch``); the event log of each. ``after_event(b)`` hears of every
        event applied to member b."""
        logs: list[list[dict]] = [[] for _ in self.events]

        def apply(b: int, event: Event) -> None:
            logs[b].append(apply_event(self.batch.members[b], event, self.options[b]))
            if after_event is not None:
                after_event(b)

        dist = _stacked(self.batch)
        drive_batch(self.batch, dist, self.events, self.n_totals, self.periods, on_advance, apply)
        return logs


def run_together(requests: Sequence[RunRequest]) -> list[SimResult]:
    """The ``SimResult`` of each request, as ``run_scenario`` gives it, from one BatchSimulation."""
    runs = TogetherRuns.of(requests)
    members = runs.batch.members
    blocks: list[list[Block]] = [[] for _ in members]
    dists: list[list[np.ndarray]] = [[] for _ in members]

    def keep(k0: int, dist: np.ndarray, lanes: LaneBlock) -> None:
        for b, sim in enumerate(members):
            ks = lanes.member_periods(b)
            blocks[b].append(member_block(lanes.member_views(b), b % lanes.width, ks, sim.bank))
            dists[b].append(dist[ks - k0, :, lanes.columns[b]])

    logs = runs.drive(keep)
    share = runs.batch.engine_s / len(members)
    return [
        replace(assemble_result(sim, blocks[b], dists[b], logs[b]), engine_s=share) for b, sim in enumerate(members)
    ]


@dataclass(frozen=True)
class TraceSamples:
    """Every ``stride``-th recorded sample of a run's looper angles and tensions and their references, SI (the
    samples ``SimResult.t_s[::stride]``, ``theta_rad[::stride]`` ... of its result)."""

    t_s: np.ndarray
    theta_rad: np.ndarray
    sigma_pa: np.ndarray
    theta_ref_rad: np.ndarray
    sigma_ref_pa: np.ndarray
    looper_numbers: tuple[int, ...]


@dataclass(frozen=True)
class FoldedRun:
    """A run of ``fold_together``: the engine's ``status`` (ok, slack, diverged) and ``message``, its KPIs as
    ``KpiAccumulator`` folds them (``run_kpis``' figures, to rounding), its first strip break (its one line, "" if
    none) and, where they were kept, its traces."""

    status: str
    message: str
    kpis: dict
    strip_break: str
    traces: TraceSamples | None
    engine_s: float


def fold_together(requests: Sequence[RunRequest], keep_traces: Sequence[bool], trace_points: int) -> list[FoldedRun]:
    """The requests of ``run_together`` on one BatchSimulation, each reduced to its KPIs and health as the blocks
    arrive; the traces, at most ``trace_points`` samples, of the runs with ``keep_traces[b]`` and of every run that
    stopped or broke its strip (what a report draws), taken from the records only for them."""
    runs = TogetherRuns.of(requests)
    batch = runs.batch
    folds = _KpiFolds(runs, [r.scenario.window_start_s() for r in requests])
    records = _Records([sim.bank for sim in batch.members])

    def on_advance(k0: int, dist: np.ndarray, lanes: LaneBlock) -> None:
        folds.add(k0, dist, lanes)
        records.add(lanes)

    runs.drive(on_advance, lambda b: folds.references_changed())
    share = batch.engine_s / batch.n_members
    out = []
    for b, sim in enumerate(batch.members):
        status = STATUS_NAMES[sim.status]
        message = "" if status == "ok" else f"{status} at t = {sim.t_s:.3f} s"  # as assemble_result says it
        acc = folds.of(b)
        broke = _strip_break(acc, b)
        wanted = keep_traces[b] or status != "ok" or broke
        traces = records.traces(b, trace_points, sim) if wanted else None
        out.append(FoldedRun(status, message, acc.kpis(b), broke, traces, share))
    return out


class _KpiFolds:
    """A ``KpiAccumulator`` per KPI window and run length among the members: an accumulator counts one window's
    samples for all its members, and the cases of a batch may run scenarios of different windows and lengths.
    Each folds every member's lanes (the fold is compiled and cheap) until its members' runs end, and answers
    only for its own members."""

    def __init__(self, runs: TogetherRuns, window_starts: list[float]):
        params = [sim.params for sim in runs.batch.members]
        self.period_s = runs.batch.period_s
        self.banks = [sim.bank for sim in runs.batch.members]
        self.keys = list(zip(window_starts, runs.n_totals))
        self.accs = {key: KpiAccumulator(params, key[0]) for key in dict.fromkeys(self.keys)}

    def add(self, k0: int, dist: np.ndarray, lanes: LaneBlock) -> None:
        for (_, n_total), acc in self.accs.items():
            if k0 < n_total:  # a block never straddles a member's end (drive_batch stops there)
                acc.add(lanes, dist, k0, self.period_s, self.banks)

    def references_changed(self) -> None:
        for acc in self.accs.values():
            acc.references_changed()

    def of(self, b: int) -> KpiAccumulator:
        return self.accs[self.keys[b]]


def _strip_break(acc: KpiAccumulator, b: int) -> str:
    """Member ``b``'s first strip break as ``acc`` noted it, or "". Only the strip break: the regression has always
    judged a looper's angle by its KPIs, not by its range (``KpiAccumulator.failure`` also reports that)."""
    t = acc.health[BREAK_T, b]
    if math.isnan(t):
        return ""
    j = int(acc.health[BREAK_J, b])
    return strip_break_reason(acc.looper_numbers[j], acc.health[BREAK_VALUE, b], t, acc.limits[0, j, b])


class _Records:
    """Every advance's records as the engine wrote them (the buffer is fresh each advance) and the members'
    references during it: what a member's traces are taken from once its run is over, for the few members whose
    traces are wanted, without cutting a Block per member and advance."""

    def __init__(self, banks: list):
        self.banks = banks
        self.advances: list[tuple[LaneBlock, np.ndarray, np.ndarray]] = []

    def add(self, lanes: LaneBlock) -> None:
        theta_refs = np.array([b.theta_ref for b in self.banks])
        self.advances.append((lanes, theta_refs, np.array([b.sigma_ref for b in self.banks])))

    def traces(self, b: int, points: int, sim) -> TraceSamples:
        """Member ``b``'s samples ``0, stride, 2 stride, ...``, at most ``points`` of them (as
        ``services.regress.worker.decimated_traces`` takes them from its ``SimResult``)."""
        lay = sim.layout
        stride = max(1, math.ceil(sum(int(lanes.counts[b]) for lanes, _, _ in self.advances) / points))
        parts: list[list[np.ndarray]] = [[], [], [], [], []]
        seen = 0  # samples of the advances before
        for lanes, theta_refs, sigma_refs in self.advances:
            count = int(lanes.counts[b])
            picked = np.arange((-seen) % stride, count, stride)
            seen += count
            x = lanes.member_views(b)[0][b % lanes.width][picked]
            for part, a in zip(parts, (lanes.k[picked] * sim.period_s, x[:, lay.theta], x[:, lay.sigma])):
                part.append(a)
            parts[3].append(np.broadcast_to(theta_refs[b], (picked.size, theta_refs.shape[1])))
            parts[4].append(np.broadcast_to(sigma_refs[b], (picked.size, sigma_refs.shape[1])))
        t, theta, sigma, theta_ref, sigma_ref = (np.concatenate(part) for part in parts)
        return TraceSamples(t, theta, sigma, theta_ref, sigma_ref, sim.params.looper_numbers)


def _stacked(batch: BatchSimulation) -> Disturbances:
    """The disturbances of the batch's distinct tables side by side, a column each (``BatchSimulation.tables``:
    members that share a table, one seed under several controllers, read its one column); a table no running
    member reads gets zeros. Each block is the same memory, written over by the next: its consumers (the engine,
    ``on_advance``) copy what they keep.

    Tables of one scenario are sampled together (``DisturbanceBatch``: the values their own tables give, to the
    bit, for a fraction of the cost); a batch's members may run different scenarios, so one sampler per scenario."""
    tables = batch.tables
    samplers = [(_index(columns), DisturbanceBatch([tables[c] for c in columns])) for columns in _by_scenario(tables)]
    # one buffer for every block: a block is megabytes, and memory that is fresh each time (a pool worker's malloc
    # maps every large block anew) is faulted in page by page; nothing keeps a block past its advance
    buffer = np.zeros((0, batch.layout.n_disturbances, len(tables)))

    def block(k0: int, k1: int) -> np.ndarray:
        nonlocal buffer
        if buffer.shape[0] < k1 - k0:
            buffer = np.zeros((k1 - k0, *buffer.shape[1:]))
        dist, read = buffer[: k1 - k0], np.zeros(len(tables), dtype=bool)
        read[batch.columns[batch.running]] = True
        for columns, sampler in samplers:
            dist[:, :, columns] = sampler.block(k0, k1) if read[columns].any() else 0.0
        if not read.all():
            dist[:, :, ~read] = 0.0
        return dist

    return block


def _by_scenario(tables: Sequence[DisturbanceTable]) -> list[list[int]]:
    """The indices of ``tables`` grouped by their scenario and mill layout, in order of first appearance."""
    groups: list[list[int]] = []
    for b, table in enumerate(tables):
        same = (g for g in groups if tables[g[0]].scenario == table.scenario and tables[g[0]].layout == table.layout)
        group = next(same, None)
        if group is None:
            groups.append([b])
        else:
            group.append(b)
    return groups


def _index(members: list[int]) -> slice | np.ndarray:
    """``members`` as a slice where they are consecutive (the cases of a scenario are), which numpy assigns faster."""
    if members == list(range(members[0], members[-1] + 1)):
        return slice(members[0], members[-1] + 1)
    return np.array(members)
