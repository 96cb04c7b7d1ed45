"""Keeping the live mill on the wall clock: the lag of each block, and the process settings the pacing
thread needs."""

import gc
import sys

import numpy as np

from services.live.config import LAG_WINDOW


class LagStats:
    """Lag of each block (wall minus simulated time at its end), with percentiles and maximum over the last
    ``window`` blocks (the last minute at 5 ms blocks)."""

    def __init__(self, window: int = LAG_WINDOW):
        self._ring = np.zeros(window)
        self.count = 0

    def add(self, lag_s: float) -> None:
        self._ring[self.count % self._ring.size] = lag_s
        self.count += 1

    def since(self, count: int) -> np.ndarray:
        """The lags of the blocks after the first ``count`` (those still in the window), oldest first."""
        values = self.values_s()
        return values[max(0, values.size - (self.count - count)) :]

    def values_s(self) -> np.ndarray:
        """The lags in the window, oldest first."""
        n, size = self.count, self._ring.size
        if n <= size:
            return self._ring[:n].copy()
        return np.roll(self._ring, -(n % size))

    def summary_ms(self) -> dict[str, float | None]:
        lags = self.values_s()
        if lags.size == 0:
            return {"last": None, "p50": None, "p99": None, "max": None, "blocks": 0}
        p50, p99 = np.percentile(lags, [50, 99]) * 1e3
        return {
            "last": float(lags[-1] * 1e3),
            "p50": float(p50),
            "p99": float(p99),
            "max": float(lags.max() * 1e3),
            "blocks": self.count,
        }


def tune_for_real_time() -> None:
    """Process settings the pacing thread needs, called once the heavy imports are done and before the
    mill rolls (this collection itself takes 0.1-0.2 s): the GIL back within a millisecond of its due
    time, and no full garbage collection walking the start-up heap later (numba, scipy and cvxpy leave
    about a million objects; collecting them stalled every thread for 85-95 ms about every 35 s)."""
    sys.setswitchinterval(0.001)
    gc.collect()
    gc.freeze()
