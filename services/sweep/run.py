"""Running a sweep on an executor: the controllers designed once here, the members sent out in groups, their
outcomes tallied as each group comes back.

Groups are a few members under every controller (``GROUP_LANES`` runs), so each fills a batch of the engine
and the executor has several per worker to balance; their order of return changes nothing, since a
member's draws and noise are functions of the sweep's seed and its index only.
"""

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from millsim.sweep.members import GroupOutcome, MemberGroup, MemberOutcome, run_group
from millsim.sweep.plan import SweepPlan
from millsim.sweep.summary import SweepTally

GROUP_LANES = 108  # runs per group: three chunks of a two-stand batch, eleven of a seven-stand one
GROUPS_PER_WORKER = 4  # at least, so a slow group does not leave a worker idle at the end


@dataclass(frozen=True)
class SweepRun:
    """A finished sweep: the tally, every member's outcome (by member, then controller) and where the time went."""

    tally: SweepTally
    outcomes: list[MemberOutcome]
    executor: str
    wall_s: float
    design_s: float
    member_seconds: float
    engine_s: float
    disturbances_s: float
    reduction_s: float

    @property
    def throughput(self) -> float:
        """Simulated member-seconds per wall-second, the whole sweep included."""
        return self.member_seconds / self.wall_s if self.wall_s else 0.0

    def timing(self) -> dict:
        return {
            "wall_s": round(self.wall_s, 3),
            "design_s": round(self.design_s, 3),
            "engine_s": round(self.engine_s, 3),
            "disturbances_s": round(self.disturbances_s, 3),
            "reduction_s": round(self.reduction_s, 3),
            "member_seconds": self.member_seconds,
            "member_seconds_per_wall_second": round(self.throughput, 1),
        }


def member_groups(plan: SweepPlan, designs: dict, workers: int) -> list[MemberGroup]:
    """The plan's members in groups of about ``GROUP_LANES`` runs, at least ``GROUPS_PER_WORKER`` per worker."""
    draws = plan.draws()
    per_group = max(
        1, min(GROUP_LANES // len(plan.controllers), math.ceil(plan.samples / (workers * GROUPS_PER_WORKER)))
    )
    return [
        MemberGroup(
            plan, designs, tuple(range(start, min(start + per_group, plan.samples))), draws[start : start + per_group]
        )
        for start in range(0, plan.samples, per_group)
    ]


def run_sweep(plan: SweepPlan, executor, progress: Callable[[float], None] | None = None) -> SweepRun:
    """Every member of ``plan`` under every controller, on ``executor``; ``progress(fraction)`` per group back."""
    started = time.perf_counter()
    designs = plan.designs()
    design_s = time.perf_counter() - started
    workers = max(1, getattr(executor, "workers", 1))
    waiting = iter(member_groups(plan, designs, workers))
    tally = SweepTally(plan, plan.draws())
    pending: dict = {}
    outcomes: dict[tuple[int, str], MemberOutcome] = {}
    totals = {"member_seconds": 0.0, "engine_s": 0.0, "disturbances_s": 0.0, "reduction_s": 0.0}

    def top_up() -> None:
        # two groups per worker in flight: the workers stay busy, and an in-process executor reports as it goes
        while len(pending) < 2 * workers and (group := next(waiting, None)) is not None:
            pending[executor.submit(run_group, group)] = group

    top_up()
    while pending:
        for future in executor.wait_any(pending):
            pending.pop(future)
            done: GroupOutcome = future.result()
            tally.add(done.outcomes)
            outcomes.update({(o.member, o.controller): o for o in done.outcomes})
            for key in totals:
                totals[key] += getattr(done, key)
            if progress is not None:
                progress(len(outcomes) / (plan.samples * len(plan.controllers)))
        top_up()
    ordered = [outcomes[m, name] for m in range(plan.samples) for name in plan.controllers]
    return SweepRun(tally, ordered, executor.describe(), time.perf_counter() - started, design_s, **totals)
