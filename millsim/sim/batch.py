"""Many runs of one mill layout advanced together: the engine's batch mode.

A ``BatchSimulation`` holds N independent members with the same stands and loopers, each with its own
plant parameters (a robustness sweep perturbs them member by member), controllers, disturbances and
events, and advances them all through the one compiled kernel (``millsim.sim.kernel.advance``), a chunk
of members at a time. Every member is a ``Simulation`` whose state lives in the batch's arrays, so its
events (``set_setpoint``, ``switch_controller``, ``lose_angle_sensor``, ...) apply between advances
exactly as they do to a run on its own, and a member's trajectory is the one it would have alone.
"""

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from millsim.control.base import LooperController
from millsim.errors import ScenarioError
from millsim.params import MillParams
from millsim.physics.trim import OperatingPoint, trim_mill
from millsim.sim import kernel
from millsim.sim.engine import Block, EngineArrays, Simulation, lane_records, member_block, recorded_periods
from millsim.sim.tables import check_same_mill


class DisturbanceSource(Protocol):
    """What a member draws its disturbances from, ``millsim.signals.DisturbanceTable`` for instance."""

    def block(self, k0: int, k1: int) -> np.ndarray:
        """The SI disturbance vectors of control periods ``k0 <= k < k1``, (k1 - k0, n_disturbances)."""


@dataclass(frozen=True)
class BatchMember:
    """One run of a batch: its mill (the plant it rolls, started at its own trim), its looper controllers and
    its disturbances; its speed cascade, computation delay and set-up model (``Simulation``'s arguments of
    the same names).

    ``trim``: the trim of ``params``, if the caller has it (a sweep made it for the member's disturbances).

    ``setup_params`` None: the feed-forward is the member's own trim, as if the set-up model knew the plant.
    ``setup_params`` another mill (the nominal schedule of a sweep): the feed-forward is that mill's trim,
    and the controllers must make up for a set-up model that does not know the true plant.
    """

    params: MillParams
    controllers: list[LooperController]
    disturbances: DisturbanceSource
    cascade: bool = False
    control_delay_periods: int = 0
    setup_params: MillParams | None = None
    trim: OperatingPoint | None = None


class BatchSimulation:
    """N runs of one mill layout, each with its own plant, controllers and disturbances, advanced in lockstep.

    A member stops, with its own ``status``, when its strip goes slack or its state diverges; the
    others go on. ``members[b]`` is member b's ``Simulation`` (its ``k``, ``status``, state and
    events); ``advance`` returns one ``Block`` per member, decimated by ``record_every``.

    ``tables`` are the members' distinct disturbance sources, one column each of a block's disturbances:
    members given the same source object (a sweep's member under each of its controllers) read the same
    column, member b column ``columns[b]``, so a block is sampled and read once per source, not per member.
    """

    def __init__(
        self, members: Sequence[BatchMember], *, period_s: float = 1e-3, substeps: int = 1, record_every: int = 1
    ):
        if not members:
            raise ScenarioError("members: a batch needs at least one member")
        first = members[0].params
        for i, m in enumerate(members):
            check_same_mill(first, m.params, f"members.{i}.params")
            sampled = getattr(m.disturbances, "period_s", period_s)
            if abs(sampled - period_s) > 1e-8 + 1e-5 * abs(period_s):  # np.isclose, at a tenth of its cost
                raise ScenarioError(f"members.{i}.disturbances: sampled every {sampled:g} s, not every {period_s:g} s")
        self.arrays = EngineArrays(len(members), first.n_stands)
        trims = _Trims()  # members often share mills (a sweep's controllers, the nominal set-up)
        self.members = [
            Simulation(
                m.params,
                m.controllers,
                period_s=period_s,
                substeps=substeps,
                cascade=m.cascade,
                record_every=record_every,
                control_delay_periods=m.control_delay_periods,
                setup_params=m.setup_params,
                trims=(trims.of(m.params, m.trim), None if m.setup_params is None else trims.of(m.setup_params)),
                home=(self.arrays, b),
            )
            for b, m in enumerate(members)
        ]
        for sim in self.members:
            sim.batch = self
        self.tables, self.columns = _distinct_sources([m.disturbances for m in members])
        self.layout = self.members[0].layout
        self.period_s, self.substeps, self.record_every = period_s, substeps, record_every
        self.k = 0
        self.engine_s = 0.0  # wall time in kernel.advance, all members together
        self.finished = np.zeros(self.n_members, dtype=bool)  # members whose (shorter) run is over: finish()

    @property
    def n_members(self) -> int:
        return len(self.members)

    @property
    def running(self) -> np.ndarray:
        """Which members are still running (neither slack nor diverged, nor finished)."""
        return np.array([sim.status == kernel.OK for sim in self.members]) & ~self.finished

    def finish(self, b: int) -> None:
        """Member ``b``'s run is over (it was shorter than the others'): it advances no further, its state and
        status stay as they are."""
        self.finished[b] = True

    def advance(self, n_periods: int) -> list[Block]:
        """Advance every running member ``n_periods`` control periods, its disturbances from its source."""
        lay = self.layout
        dist = np.zeros((n_periods, lay.n_disturbances, len(self.tables)))
        wanted = np.zeros(len(self.tables), dtype=bool)
        wanted[self.columns[self.running]] = True
        for c in np.flatnonzero(wanted):
            block = self.tables[c].block(self.k, self.k + n_periods)
            if block.shape != dist.shape[:2]:
                b = int(np.flatnonzero(self.columns == c)[0])
                raise ScenarioError(
                    f"members.{b}.disturbances: a block of shape {block.shape}, expected {dist.shape[:2]}"
                )
            dist[:, :, c] = block
        return self.advance_with(dist)

    def release_records(self, if_unused: bool = False) -> None:
        """Say that nothing of the last advance's Blocks is in use any more, so the next advance may record into
        the same memory (``EngineArrays.release_records``, ``if_unused`` too): what a consumer that reduces each
        block does."""
        self.arrays.release_records(if_unused)

    def advance_with(self, dist: np.ndarray) -> list[Block]:
        """Advance every running member through ``dist`` (n_periods, n_disturbances, len(tables)), SI: member b's
        disturbances are column ``columns[b]``, its source's.

        The blocks' state and controller records are views of one buffer shared by the members (fresh memory
        unless the last one was given back, ``release_records``); their references (``theta_ref`` ...) are
        read-only rows of one copy of the values during the block.
        """
        lanes = self.advance_lanes(dist)
        return [
            member_block(lanes.member_views(b), b % lanes.width, lanes.member_periods(b), sim.bank, False)
            for b, sim in enumerate(self.members)
        ]

    def advance_lanes(self, dist: np.ndarray) -> "LaneBlock":
        """``advance_with``, its records given chunk by chunk with the member lane first instead of a Block per
        member: what a consumer that reduces many members at once reads (``millsim.kpi_stream``)."""
        n_periods = dist.shape[0]
        if dist.shape[1:] != (self.layout.n_disturbances, len(self.tables)):
            raise ScenarioError(
                f"dist: shape {dist.shape} is not (n_periods, {self.layout.n_disturbances}, {len(self.tables)}): "
                "a column per disturbance source"
            )
        rec = self.arrays.records(self.k, n_periods, self.record_every)
        # a finished member enters the kernel as stopped, so it does not move
        status = np.array([sim.status for sim in self.members], dtype=np.int64)
        status[self.finished & (status == kernel.OK)] = kernel.DIVERGED
        done = np.zeros(self.n_members, dtype=np.int64)
        started = time.perf_counter()
        kernel.advance(
            *self.arrays.kernel_arrays(),
            np.ascontiguousarray(dist, dtype=float),
            self.columns,
            self.period_s,
            self.substeps,
            self.k,
            self.record_every,
            rec,
            status,
            done,
        )
        self.engine_s += time.perf_counter() - started
        ks = recorded_periods(self.k, n_periods, self.record_every)
        ceil = lambda k: -(-k // self.record_every)
        counts = ceil(self.k + done) - ceil(self.k)  # the multiples of record_every in [k, k + done)
        chunks = [lane_records(rec, self.arrays, c, ks.size) for c in range(rec.shape[0])]
        for sim, periods, code, finished in zip(self.members, done, status, self.finished):
            sim.k += int(periods)
            sim.status = sim.status if finished else int(code)
        self.k += n_periods
        return LaneBlock(self.arrays.width, ks, counts, chunks, rec, self.columns)


def _distinct_sources(sources: list) -> tuple[list, np.ndarray]:
    """The distinct disturbance sources (the same object is one source), and each member's index among them."""
    index: dict[int, int] = {}
    columns = np.array([index.setdefault(id(s), len(index)) for s in sources], dtype=np.int64)
    return list({id(s): s for s in sources}.values()), columns


class _Trims:
    """The trims of the mills of a batch, each made once however many members share the mill."""

    def __init__(self):
        self._known: dict[int, tuple[MillParams, OperatingPoint]] = {}

    def of(self, p: MillParams, known: OperatingPoint | None = None) -> OperatingPoint:
        if id(p) not in self._known:
            # p kept, so its id is not reused while this lives
            self._known[id(p)] = (p, trim_mill(p) if known is None else known)
        return self._known[id(p)][1]


@dataclass(frozen=True)
class LaneBlock:
    """One advance of a batch as the kernel recorded it, chunk by chunk with the member lane first.

    ``chunks[c]`` holds the ``lane_records`` views (x, u, u0, u1, s) of members ``c * width`` to
    ``c * width + width - 1``, each (width, count, ...); ``k`` (count,) are the periods the advance recorded
    and ``counts[b]`` how many of them member ``b`` recorded: all of them, fewer if it stopped during the
    advance, none if it had stopped before. ``records`` is the buffer itself, (n_chunks, n_rec, record_size *
    width) in the kernel's layout (``kernel._record``), for compiled consumers. Both hold the buffer like Blocks do.
    """

    width: int
    k: np.ndarray
    counts: np.ndarray
    chunks: list[tuple[np.ndarray, ...]]
    records: np.ndarray
    columns: np.ndarray  # member b ran through column columns[b] of the advance's disturbances

    def member_views(self, b: int) -> tuple[np.ndarray, ...]:
        """The chunk views that hold member ``b``, cut to the records it made (index them with ``b % width``)."""
        count = int(self.counts[b])
        return tuple(v[:, :count] for v in self.chunks[b // self.width])

    def member_periods(self, b: int) -> np.ndarray:
        """The periods member ``b`` recorded."""
        return self.k[: self.counts[b]]
