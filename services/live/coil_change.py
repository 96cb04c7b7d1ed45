"""A coil change from request to switch: the plan is designed in the design process, within a timeout and
cancellable, so a schedule whose synthesis takes minutes (or never ends) cannot hold the next coil hostage.

One coil change waits at a time. ``request`` starts it; the design's arrival calls ``on_designed(design,
token)``, and the mill swaps the coil in when ``finish(token)`` (under the mill's lock) says it still stands.
``cancel`` (a request, or the timeout) kills the design process, so the synthesis stops taking a CPU.
"""

from __future__ import annotations

import concurrent.futures as cf
import itertools
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass

from services.live.coils import CoilDesign, CoilPlan, DesignPool, MillBusy, design_coil, failure_reason
from services.timestamps import utc_now

_log = logging.getLogger(__name__)


@dataclass
class PendingCoil:
    token: int
    plan: CoilPlan
    since_utc: str
    future: cf.Future | None = None
    timer: threading.Timer | None = None

    def public(self) -> dict:
        return {"schedule_id": self.plan.schedule_id, "name": self.plan.schedule.name, "since_utc": self.since_utc}


class CoilChanges:
    """The coil change waiting for its design; ``lock`` is the mill's, shared with its state snapshot.
    ``on_refused`` is called with that lock held (it must not take it), so that the state shows the change
    gone and its reason together."""

    def __init__(
        self,
        designer: DesignPool | cf.Executor,
        lock: threading.Lock,
        timeout_s: float,
        on_designed: Callable[[CoilDesign, int], None],
        on_refused: Callable[[CoilPlan, str], None],
    ):
        self._designer = designer
        self._lock = lock
        self.timeout_s = timeout_s
        self._on_designed = on_designed
        self._on_refused = on_refused
        self._tokens = itertools.count(1)
        self._pending: PendingCoil | None = None

    def request(self, plan: CoilPlan) -> dict:
        """Start designing ``plan``; ``MillBusy`` while another coil change waits."""
        with self._lock:
            if self._pending is not None:
                raise MillBusy(
                    f"schedule: coil {self._pending.plan.schedule.name} is still synthesizing; try again when it is "
                    "rolling, or cancel it (DELETE /mill/schedule/pending)"
                )
            pending = self._pending = PendingCoil(next(self._tokens), plan, utc_now("seconds"))
        pending.timer = threading.Timer(self.timeout_s, self._expire, (pending.token,))
        pending.timer.daemon = True
        pending.future = self._designer.submit(design_coil, plan)
        pending.future.add_done_callback(lambda f: self._designed(f, pending))
        pending.timer.start()
        return pending.public()

    def pending_locked(self) -> dict | None:
        """The waiting coil change (call with the lock held)."""
        return None if self._pending is None else self._pending.public()

    def finish(self, token: int) -> bool:
        """With the lock held: True, and nothing waits any longer, if ``token`` is the change still waiting."""
        pending = self._pending
        if pending is None or pending.token != token:
            return False
        self._pending = None
        if pending.timer is not None:
            pending.timer.cancel()
        return True

    def cancel(self, reason: str = "cancelled by request") -> dict | None:
        """Cancel the waiting coil change (None if there is none); the mill rolls on with the coil it has."""
        with self._lock:  # the refusal is reported in the same moment the change stops waiting
            pending, self._pending = self._pending, None
            if pending is not None:
                self._on_refused(pending.plan, reason)
        if pending is None:
            return None
        if pending.timer is not None:
            pending.timer.cancel()
        if pending.future is not None and not pending.future.done() and isinstance(self._designer, DesignPool):
            self._designer.restart()
        return pending.public()

    def _expire(self, token: int) -> None:
        with self._lock:
            current = self._pending is not None and self._pending.token == token
        if not current:
            return
        try:
            self.cancel(f"its synthesis took longer than {self.timeout_s:g} s (coil_design_timeout_s)")
        except Exception:  # noqa: BLE001 - a timer thread's exception would be printed and lost
            _log.exception("cancelling a coil change at its timeout failed")

    def _designed(self, future: cf.Future, pending: PendingCoil) -> None:
        with self._lock:
            if self._pending is not pending:
                return  # cancelled, or timed out, meanwhile
        try:
            design = future.result()
        except (Exception, cf.CancelledError) as exc:  # noqa: BLE001 - reported as an event, the mill rolls on
            with self._lock:
                if self.finish(pending.token):
                    self._on_refused(pending.plan, failure_reason(exc))
            return
        self._on_designed(design, pending.token)
