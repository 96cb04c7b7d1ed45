"""How the live mill paces, samples and archives."""

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from millsim.control.base import LooperController
from millsim.params import MillParams
from millsim.sim.engine import Simulation
from services.bus import keys

LAG_WINDOW = 12_000  # blocks in the lag percentiles: the last minute at 5 ms blocks
OUTBOX_SIZE = 2000  # telemetry blocks and events waiting for the telemetry thread


@dataclass(frozen=True)
class LiveConfig:
    """How the live mill paces, samples and archives."""

    mill: str = keys.DEFAULT_MILL
    period_s: float = 1e-3
    block_periods: int = 5
    record_every: int = 10  # control periods per telemetry sample
    control_delay_periods: int = 0  # a command acts this many control periods after the sample it came from
    archive_dir: Path | None = None  # None: no live archive
    archive_every: int = 1  # telemetry samples per archived sample
    archive_segment_s: float = 900.0  # simulated seconds per live archive file: a coil may roll for weeks
    archive_keep_bytes: int = 10 * 2**30  # the live archives' total; the oldest files go first
    outbox_size: int = OUTBOX_SIZE
    lag_window: int = LAG_WINDOW  # blocks kept for the lag percentiles
    coil_design_timeout_s: float = 120.0  # a coil change whose synthesis takes longer is cancelled
    fault_limit: int = 3  # faults of one schedule within fault_window_s after which the mill stops retrying it
    fault_window_s: float = 10.0

    @property
    def telemetry_rate_hz(self) -> float:
        return 1.0 / (self.period_s * self.record_every)

    def simulation(self, params: MillParams, controllers: Sequence[LooperController]) -> Simulation:
        """A coil's Simulation at its trim, sampled, recorded and delayed as configured here."""
        return Simulation(
            params,
            list(controllers),
            period_s=self.period_s,
            record_every=self.record_every,
            control_delay_periods=self.control_delay_periods,
        )

    @property
    def periods_per_block(self) -> int:
        """Control periods per block: at least one telemetry sample each, so no block is empty."""
        return max(self.block_periods, self.record_every)
