"""Request and response models of the REST API, one family per resource; units in field names."""

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from millsim.control.base import CONTROLLERS
from millsim.sweep.definition import MAX_SAMPLES, MAX_SEED
from services.settings import LIVE_CONTROLLER

ControllerName = Literal[CONTROLLERS]  # type: ignore[valid-type]


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Problem(BaseModel):
    """Every refusal: one line naming the field and the reason."""

    detail: str


# --- schedules -------------------------------------------------------------------------------------------


class SchedulePublic(BaseModel):
    id: str
    name: str
    description: str
    created_utc: str
    stands: int
    loopers: int


class ScheduleDetail(SchedulePublic):
    document: dict[str, Any]


# --- the live mill ---------------------------------------------------------------------------------------


class SetpointUpdate(_Request):
    """New references of one looper; either or both."""

    theta_deg: float | None = Field(None, description="angle reference, deg")
    sigma_mpa: float | None = Field(None, description="tension reference, MPa")

    @model_validator(mode="after")
    def _one_given(self):
        if self.theta_deg is None and self.sigma_mpa is None:
            raise ValueError("give theta_deg, sigma_mpa or both")
        return self


class SetpointPublic(BaseModel):
    looper: int
    theta_ref_deg: float
    sigma_ref_mpa: float
    t_s: float = Field(description="simulated time of the coil at which the change took effect, s")


class ControllerUpdate(_Request):
    controller: ControllerName


class ControllerAccepted(BaseModel):
    looper: int
    controller: str
    status: Literal["synthesizing"]


class CoilChange(_Request):
    """A coil change: a stored schedule (or one inline) and the looper controllers to synthesise for it."""

    schedule_id: str | None = Field(None, description="id from POST /schedules, or a file name in schedules/")
    schedule: dict[str, Any] | None = Field(None, description="an inline schedule document")
    controller: ControllerName = LIVE_CONTROLLER
    loopers: dict[int, ControllerName] = Field(default_factory=dict, description="controller overrides by looper")

    @model_validator(mode="after")
    def _one_schedule(self):
        if (self.schedule_id is None) == (self.schedule is None):
            raise ValueError("give exactly one of schedule_id or schedule")
        return self


class CoilAccepted(BaseModel):
    status: Literal["synthesizing"]
    schedule_id: str
    name: str
    since_utc: str


class LooperState(BaseModel):
    looper: int
    controller: str
    theta_deg: float | None
    sigma_mpa: float | None
    theta_ref_deg: float
    sigma_ref_mpa: float
    theta_min_deg: float
    theta_max_deg: float


class StandState(BaseModel):
    stand: int
    name: str
    speed_m_s: float | None


class LagSummary(BaseModel):
    """Wall minus simulated time at the end of each block, over the last minute or so, ms."""

    last: float | None
    p50: float | None
    p99: float | None
    max: float | None
    blocks: int


class TelemetryCounters(BaseModel):
    """Bus counters and the drops of the real-time side; ``drop_fraction`` = lost / offered samples."""

    published: int
    dropped: int
    failed: int
    queue_depth: int
    blocks_dropped: int
    samples_dropped: int
    events_dropped: int
    drop_fraction: float


class MillState(BaseModel):
    mill: str
    status: Literal["rolling", "synthesizing", "stopped"]
    rolling: bool
    coil: int | None
    t_s: float | None = Field(description="simulated time of the coil, s")
    schedule: dict[str, Any] | None
    telemetry_rate_hz: float
    block_s: float
    control_delay_periods: int = Field(description="control periods between a sample and the command it gives acting")
    lag_ms: LagSummary
    overruns: int
    faults: int
    pending: dict[str, Any]
    telemetry: TelemetryCounters
    archive: dict[str, Any] | None
    last_error: str | None
    loopers: list[LooperState]
    stands: list[StandState]


# --- batch runs ------------------------------------------------------------------------------------------


class RunCreate(_Request):
    """A scenario by name (a file of schedules/scenarios/) or inline, run under each of its controller sets."""

    scenario: str | dict[str, Any]
    schedule: str | None = Field(
        None, description="stored schedule id or schedules/ file name; default: the scenario's own"
    )
    controllers: list[str] | None = Field(None, min_length=1, description="replaces the scenario's controllers")
    seeds: list[int] | None = Field(None, min_length=1, description="replaces the scenario's seeds")
    archive_rate_hz: float = Field(100.0, gt=0, le=100000, description="telemetry rate of the run's archive, Hz")


class RunPublic(BaseModel):
    id: str
    status: Literal["queued", "running", "done", "failed", "cancelled"]
    progress: float
    scenario: str
    created_utc: str
    started_utc: str | None
    finished_utc: str | None
    message: str
    archive_rate_hz: float | None
    kpis: dict[str, Any] | None = Field(description="compare_controllers report: KPIs per controller set")
    channels: dict[str, int] = Field(description="archive topic -> message count")
    archive_url: str | None


# --- robustness sweeps -----------------------------------------------------------------------------------


class SweepCreate(_Request):
    """A sweep by name (a file of schedules/sweeps/) or inline (its scenario a shipped one), with overrides."""

    sweep: str | dict[str, Any] = Field(description="a shipped sweep's name, or a definition as in schedules/sweeps/")
    schedule: str | None = Field(
        None, description="stored schedule id or schedules/ file name; default: the scenario's own"
    )
    vary: list[str] | None = Field(None, min_length=1, max_length=64, description="FIELD=SPEC, replaces the sweep's")
    samples: int | None = Field(None, ge=1, le=MAX_SAMPLES, strict=True, description="members of the hypercube")
    controllers: list[str] | None = Field(None, min_length=1, max_length=16, description="replaces the sweep's")
    seed: int | None = Field(None, ge=0, le=MAX_SEED, strict=True, description="draws and noise")


class SweepPublic(BaseModel):
    id: str
    status: Literal["queued", "running", "done", "failed", "cancelled"]
    progress: float
    sweep: str
    created_utc: str
    started_utc: str | None
    finished_utc: str | None
    message: str
    summary: dict[str, Any] | None = Field(description="the JSON of millsim sweep --json, once done")
    report_url: str | None = Field(description="the HTML report, once done")
    members_url: str | None = Field(description="the CSV of every member and controller, once done")


# --- probes and catalog ----------------------------------------------------------------------------------


class Health(BaseModel):
    status: Literal["ok"]
    version: str
    token_required: bool = Field(description="mutations need Authorization: Bearer <token>")


class Readiness(BaseModel):
    ready: bool
    status: str = Field(description="the live mill's status (GET /mill/state)")
    coil: int | None
    reason: str | None = Field(description="why not ready, in one line")


class ScenarioPublic(BaseModel):
    name: str = Field(description="what POST /runs takes as scenario")
    description: str
    schedule: str
    loopers: list[int] = Field(description="the loopers the scenario simulates")
    controllers: list[str] = Field(description="labels of its controller sets")
    duration_s: float
