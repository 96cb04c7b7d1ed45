"""Faults of the live mill. A plant that diverges is restarted from its trim as a new coil, but not forever:
after ``FAULT_LIMIT`` faults within ``FAULT_WINDOW_S`` on one schedule the mill stops retrying it, returns to
the last schedule that rolled well (or holds), and reports ``status: faulted`` until the next coil change.

>>> guard = FaultGuard(limit=3, window_s=10.0)
>>> [guard.record("a", t) for t in (0.0, 4.0, 12.0, 13.0)]
[1, 2, 2, 3]
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass

from services.live.coils import CoilDesign, CoilPlan
from services.timestamps import utc_now

FAULT_LIMIT = 3
FAULT_WINDOW_S = 10.0


class FaultGuard:
    """The faults of each schedule within the last ``window_s`` seconds."""

    def __init__(self, limit: int = FAULT_LIMIT, window_s: float = FAULT_WINDOW_S):
        self.limit = limit
        self.window_s = window_s
        self._times: deque[tuple[float, str]] = deque()

    def record(self, schedule_id: str, now_s: float) -> int:
        """Count one fault of ``schedule_id`` at ``now_s``; the number of its faults within the window."""
        self._times.append((now_s, schedule_id))
        while self._times and self._times[0][0] < now_s - self.window_s:
            self._times.popleft()
        return sum(1 for _, sid in self._times if sid == schedule_id)

    def exhausted(self, faults: int) -> bool:
        return faults >= self.limit


@dataclass(frozen=True)
class FaultReport:
    """Why the mill stopped retrying a schedule, and what it did instead (``GET /mill/state`` ``fault``)."""

    schedule_id: str
    name: str
    reason: str
    faults: int
    window_s: float
    action: str  # "returned to <schedule>" or "holding"
    since_utc: str

    def public(self) -> dict:
        return asdict(self)

    def describe(self, coil: int) -> str:
        return (
            f"coil {coil}: schedule {self.name} faulted {self.faults} times within {self.window_s:g} s "
            f"(last: {self.reason}); stopped retrying it, {self.action}"
        )


def give_up(
    plan: CoilPlan, faults: int, reason: str, window_s: float, last_good: CoilDesign | None
) -> tuple[FaultReport, CoilDesign | None]:
    """What the mill does once ``plan``'s schedule has faulted too often: return to ``last_good`` (unless it is
    the same schedule) or hold."""
    good = last_good if last_good is not None and last_good.plan.schedule_id != plan.schedule_id else None
    action = f"returned to {good.plan.schedule.name}" if good is not None else "holding"
    report = FaultReport(plan.schedule_id, plan.schedule.name, reason, faults, window_s, action, utc_now("seconds"))
    return report, good
