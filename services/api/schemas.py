"""Request and response models of the REST API, one family per resource; units in field names."""

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from millsim import fields
from millsim.control.base import CONTROLLERS
from millsim.fields import LooperKey, Seed, bounds
from millsim.setpoint import SetpointRequest
from millsim.sweep.definition import Samples, VariationText
from services.schedule_store import SCHEDULE_ID
from services.settings import LIVE_CONTROLLER

ControllerName = Literal[CONTROLLERS]  # type: ignore[valid-type]
ScheduleId = Annotated[str, Field(strict=True, pattern=SCHEDULE_ID.pattern)]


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


class SetpointUpdate(SetpointRequest):
    """New references of one looper, either or both: ``millsim.setpoint.SetpointRequest``, as a Zenoh put is
    checked; the looper's own angle range and tension limit are checked by the mill (422)."""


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
    """A coil change: a stored schedule by id or name (or one inline) and the looper controllers for it."""

    schedule_id: ScheduleId | None = Field(None, description="id from POST /schedules (16 hex digits)")
    schedule_name: fields.Name | None = Field(None, description="name of a stored schedule or of a file in schedules/")
    schedule: dict[str, Any] | None = Field(None, description="an inline schedule document")
    controller: ControllerName = LIVE_CONTROLLER
    loopers: Annotated[dict[LooperKey, ControllerName], Field(max_length=fields.MAX_LOOPER)] = Field(
        default_factory=dict, description="controller overrides by looper"
    )

    @model_validator(mode="after")
    def _one_schedule(self):
        if sum(x is not None for x in (self.schedule_id, self.schedule_name, self.schedule)) != 1:
            raise ValueError("give exactly one of schedule_id, schedule_name or schedule")
        return self

    def schedule_ref(self) -> str | None:
        return self.schedule_id or self.schedule_name


class CoilCancelled(BaseModel):
    status: Literal["cancelled"]
    schedule_id: str
    name: str
    since_utc: str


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


class FaultReport(BaseModel):
    """Why the mill stopped retrying a schedule that kept faulting, and what it did instead."""

    schedule_id: str
    name: str
    reason: str
    faults: int
    window_s: float
    action: str = Field(description="'returned to <schedule>' or 'holding'")
    since_utc: str


class MillState(BaseModel):
    mill: str
    status: Literal["rolling", "synthesizing", "faulted", "stopped"] = Field(
        description="faulted: a schedule faulted too often; the mill returned to the last good one or holds, "
        "until the next coil change"
    )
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
    fault: FaultReport | None
    telemetry: TelemetryCounters
    archive: dict[str, Any] | None
    last_error: str | None
    loopers: list[LooperState]
    stands: list[StandState]


# --- batch runs ------------------------------------------------------------------------------------------


class RunCreate(_Request):
    """A scenario by name (a file of schedules/scenarios/) or inline, run under each of its controller sets."""

    scenario: fields.Name | dict[str, Any] = Field(description="a scenario file's name, or a scenario document")
    schedule: Annotated[str, fields.plain(64)] | None = Field(
        None, description="stored schedule id or name, or a schedules/ file name; default: the scenario's own"
    )
    controllers: Annotated[list[ControllerName], Field(min_length=1, max_length=32)] | None = Field(
        None, description="replaces the scenario's controllers"
    )
    seeds: Annotated[list[Seed], Field(min_length=1, max_length=1000)] | None = Field(
        None, description="replaces the scenario's seeds"
    )
    archive_rate_hz: Annotated[float, bounds(0.01, 10_000.0, "telemetry rate of the run's archive, Hz")] = 100.0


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

    sweep: fields.Name | dict[str, Any] = Field(
        description="a shipped sweep's name, or a definition as in schedules/sweeps/"
    )
    schedule: Annotated[str, fields.plain(64)] | None = Field(
        None, description="stored schedule id or name, or a schedules/ file name; default: the scenario's own"
    )
    vary: Annotated[list[VariationText], Field(min_length=1, max_length=64)] | None = Field(
        None, description="FIELD=SPEC, replaces the sweep's"
    )
    samples: Samples | None = None
    controllers: Annotated[list[ControllerName], Field(min_length=1, max_length=16)] | None = Field(
        None, description="replaces the sweep's"
    )
    seed: Seed | None = Field(None, description="draws and noise")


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
