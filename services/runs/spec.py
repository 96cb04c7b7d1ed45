"""What a run worker receives (``RunSpec``) and returns (``RunOutcome``): picklable, and rebuilt from the run
record after a restart."""

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class RunSpec:
    """Everything a worker needs for one run; picklable, and rebuilt from the run record after a restart."""

    run_id: str
    slot: int
    scenario: Any  # millsim.scenario.Scenario
    schedule: Any  # millsim.schedule.Schedule
    schedule_document: dict
    schedule_id: str
    mill: str
    archive_path: str
    archive_rate_hz: float
    coil_schedules: dict = field(default_factory=dict)  # name -> Schedule, for coil-change events


@dataclass(frozen=True)
class RunOutcome:
    status: str  # done, failed or cancelled
    message: str = ""
    kpis: dict | None = None
    channels: dict = field(default_factory=dict)  # archive topic -> message count
    wall_s: float = 0.0
