"""Controller switches of the live mill: the new controller is designed in the design process, then the pacing
thread switches it in bumplessly between two blocks (``LiveMill._switch``). One switch per looper at a time."""

from __future__ import annotations

import concurrent.futures as cf
import threading
from collections.abc import Callable

from millsim.control.base import LooperController
from millsim.runner import design_looper
from services.live.coils import Coil, DesignPool, MillBusy, failure_reason
from services.live.state import Snapshot


class ControllerSwitches:
    """The switches waiting for their design; ``lock`` is the mill's, shared with its state snapshot."""

    def __init__(
        self,
        designer: DesignPool | cf.Executor,
        lock: threading.Lock,
        on_designed: Callable[[Coil, int, LooperController, str], None],
        on_refused: Callable[[int, str, str], None],
    ):
        self._designer = designer
        self._lock = lock
        self._on_designed = on_designed
        self._on_refused = on_refused
        self._pending: dict[int, str] = {}

    def request(self, snap: Snapshot, number: int, name: str, source: str) -> dict:
        """Design controller ``name`` for looper ``number`` of the snapshot's coil; ``MillBusy`` while that looper
        already waits for one."""
        with self._lock:
            if number in self._pending:
                raise MillBusy(f"looper {number}: a switch to {self._pending[number]} is still synthesizing")
            self._pending[number] = name
        future = self._designer.submit(design_looper, snap.params, number, name)
        future.add_done_callback(lambda f: self._designed(f, snap.coil, number, name, source))
        return {"looper": number, "controller": name, "status": "synthesizing"}

    def pending_locked(self) -> dict[str, str]:
        """The loopers waiting for a controller, with the lock held."""
        return {str(n): name for n, name in self._pending.items()}

    def clear_locked(self, number: int | None = None) -> None:
        """Forget one looper's switch (applied or dropped), or all of them (a new coil), with the lock held."""
        if number is None:
            self._pending.clear()
        else:
            self._pending.pop(number, None)

    def _designed(self, future: cf.Future, coil: Coil, number: int, name: str, source: str) -> None:
        try:
            controller = future.result()
        except (Exception, cf.CancelledError) as exc:  # noqa: BLE001 - reported as an event, the mill rolls on
            with self._lock:
                self.clear_locked(number)
            self._on_refused(number, f"looper {number}: controller {name}: {failure_reason(exc)}", source)
            return
        self._on_designed(coil, number, controller, source)
