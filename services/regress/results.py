"""What the regression's workers send back: a case's verdict, KPIs and traces, and a design's outcome.

Plain frozen dataclasses, pickled across processes (or Dask workers); the report, the baselines and the
figures read them without importing what produced them.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Traces:
    """Decimated per-looper traces of one run, in the report's units (deg, MPa)."""

    t_s: np.ndarray
    theta_deg: np.ndarray
    sigma_mpa: np.ndarray
    theta_ref_deg: np.ndarray
    sigma_ref_mpa: np.ndarray
    looper_numbers: tuple[int, ...]


@dataclass(frozen=True)
class CaseResult:
    """The outcome of one case: ``status`` is ok, slack, diverged, strip-break, nan or crashed."""

    scenario_name: str
    key: str
    controller_set: str
    seed: int
    status: str
    reason: str
    kpis: dict | None
    traces: Traces | None
    wall_s: float
    worker: str
    engine_s: float = 0.0  # of its wall time, in the engine's compiled advances

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass(frozen=True)
class DesignOutcome:
    number: int
    controller: str
    schedule_name: str
    wall_s: float
    error: str
