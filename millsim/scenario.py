"""Scenario files: which schedule, which controllers, and the disturbances and events, as data.

A disturbance drives one channel (its unit is in its name) on some loopers or stands with a signal
that starts at ``start_s``. A signal's clock reads the time since its ``start_s`` (``time_origin: start``,
the default: a sine of phase 0 starts at 0 whenever it starts), or the scenario's own time
(``time_origin: absolute``: the paper's formulas such as ``sin(10 t + 3)``, written in absolute time, keep
their phase when they start at t = 1 s). Events happen at ``time_s``: setpoint steps, controller switches
and faults. Noise is seeded per channel from the scenario seed, so a run is reproducible wherever it runs.
"""

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from millsim.documents import read_yaml
from millsim.errors import ScenarioError
from millsim.schedule import load_schedule
from millsim.sim.slots import MAX_DELAY_PERIODS
from millsim.validation import describe_validation_error

Positive = Annotated[float, Field(gt=0)]

LOOPER_CHANNELS = ("w_omega_knm", "w_xi_cm_s", "e_t_knm")
STAND_CHANNELS = ("e_v_cm_s", "exit_thickness_mm", "deformation_resistance_mpa")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class Constant(_Model):
    kind: Literal["constant"]
    value: float


class Sine(_Model):
    kind: Literal["sine"]
    amplitude: float
    frequency_rad_s: float
    phase_rad: float = 0.0


class Noise(_Model):
    """Band-limited white noise: uniform in [low, high], held for ``sample_period_s``."""

    kind: Literal["noise"]
    low: float
    high: float
    sample_period_s: Positive = 0.01

    @model_validator(mode="after")
    def _ordered(self):
        if not self.low < self.high:
            raise ValueError(f"noise: low={self.low:g} must be below high={self.high:g}")
        return self


class Ramp(_Model):
    """Linear change at ``rate_per_s`` for ``duration_s``, then held (an AGC gauge correction)."""

    kind: Literal["ramp"]
    rate_per_s: float
    duration_s: Positive


class Eccentricity(_Model):
    """A sine at the stand's work-roll rotation frequency V_R / (2 pi R_w), times ``harmonic``."""

    kind: Literal["eccentricity"]
    amplitude: float
    harmonic: Positive = 1.0


class SkidMarks(_Model):
    """Periodic raised-cosine bumps of ``amplitude``, ``width_s`` wide every ``period_s``; each stand
    sees them later by the strip's travel time from F1."""

    kind: Literal["skid-marks"]
    amplitude: float
    period_s: Positive
    width_s: Positive


Signal = Annotated[Constant | Sine | Noise | Ramp | Eccentricity | SkidMarks, Field(discriminator="kind")]


class Disturbance(_Model):
    channel: Literal[
        "w_omega_knm", "w_xi_cm_s", "e_t_knm", "e_v_cm_s", "exit_thickness_mm", "deformation_resistance_mpa"
    ]
    loopers: Literal["all"] | list[int] | None = None
    stands: Literal["all"] | list[str] | None = None
    start_s: float = Field(0.0, ge=0)
    time_origin: Literal["start", "absolute"] = "start"  # what t = 0 of the signal is (module docstring)
    signal: Signal

    @model_validator(mode="after")
    def _target(self):
        if (self.loopers is None) == (self.stands is None):
            raise ValueError(f"{self.channel}: give exactly one of loopers or stands")
        if self.stands is not None and self.channel in LOOPER_CHANNELS:
            raise ValueError(f"{self.channel}: acts on loopers, not stands")
        return self


class SetpointEvent(_Model):
    kind: Literal["setpoint"]
    time_s: float = Field(ge=0)
    looper: int
    theta_deg: float | None = None
    sigma_mpa: float | None = None


class ControllerEvent(_Model):
    kind: Literal["controller"]
    time_s: float = Field(ge=0)
    looper: int
    controller: str


class AngleSensorLoss(_Model):
    kind: Literal["angle-sensor-loss"]
    time_s: float = Field(ge=0)
    looper: int


class TensionMeterBias(_Model):
    kind: Literal["tension-meter-bias"]
    time_s: float = Field(ge=0)
    looper: int
    bias_mpa: float


class AsrSaturation(_Model):
    kind: Literal["asr-saturation"]
    time_s: float = Field(ge=0)
    looper: int
    speed_correction_limit_m_s: float = Field(ge=0)


class CascadeEvent(_Model):
    kind: Literal["speed-cascade"]
    time_s: float = Field(ge=0)
    enabled: bool


class CoilChange(_Model):
    """The next coil: from ``time_s`` the run continues on ``schedule`` (named like the scenario's own),
    restarted at that schedule's trim with its controllers designed anew from the controller set."""

    kind: Literal["coil-change"]
    time_s: float = Field(ge=0)
    schedule: str


Event = Annotated[
    SetpointEvent | ControllerEvent | AngleSensorLoss | TensionMeterBias | AsrSaturation | CascadeEvent | CoilChange,
    Field(discriminator="kind"),
]


class ControllerSet(_Model):
    """One controller per looper: ``default`` for all, ``loopers`` overrides some by number."""

    label: str
    default: str
    loopers: dict[int, str] = {}

    def for_looper(self, number: int) -> str:
        return self.loopers.get(number, self.default)


NonNegative = Annotated[float, Field(ge=0)]


class DesignOptions(_Model):
    """Design options of the mixed H2/H-infinity controllers a scenario may set (the fields of the same name
    in ``millsim.control.base.ControllerOptions``, where their units and defaults are documented); a field
    left out keeps its default."""

    h2_weight_q: NonNegative | None = None
    h2_weight_theta: NonNegative | None = None
    h2_weight_p: NonNegative | None = None
    h2_weight_sigma: NonNegative | None = None
    h2_input_weight: NonNegative | None = None
    gamma_max_factor: Annotated[float, Field(gt=1)] | None = None
    pole_band_per_s: tuple[float, float] | None = None
    plant_gamma_max_factor: Annotated[float, Field(gt=1)] | None = None

    @field_validator("pole_band_per_s")
    @classmethod
    def _ordered_band(cls, band):
        if band is not None and not band[0] < band[1] < 0.0:
            raise ValueError(f"({band[0]:g}, {band[1]:g}) must satisfy re_min < re_max < 0")
        return band

    def overrides(self) -> dict:
        """The fields the scenario sets, by name."""
        return self.model_dump(exclude_none=True)


class Scenario(_Model):
    name: str
    description: str = ""
    schedule: str
    looper: int | None = None  # the paper's isolated single-looper plant around this looper
    duration_s: Positive
    control_period_s: Positive = 0.001
    substeps: int = Field(1, ge=1, le=100)
    record_every: int = Field(1, ge=1)
    seed: int = 0
    seeds: list[int] | None = None
    speed_cascade: bool = False
    # computation delay: the command computed from the sample at period k acts on the actuators from k + d
    control_delay_periods: int = Field(0, ge=0, le=MAX_DELAY_PERIODS, strict=True)
    kpi_window_start_s: float | None = Field(None, ge=0)
    controllers: list[str | ControllerSet] = Field(min_length=1)
    disturbances: list[Disturbance] = []
    events: list[Event] = []
    design: DesignOptions = DesignOptions()

    @model_validator(mode="after")
    def _times(self):
        for ev in self.events:
            if ev.time_s > self.duration_s:
                raise ValueError(f"events: {ev.kind} at time_s={ev.time_s:g} is after duration_s={self.duration_s:g}")
        return self

    def controller_sets(self) -> list[ControllerSet]:
        return [ControllerSet(label=c, default=c) if isinstance(c, str) else c for c in self.controllers]

    def coil_change_schedules(self) -> list[str]:
        """The schedules the coil-change events switch to, in order, each once."""
        return list(dict.fromkeys(ev.schedule for ev in self.events if ev.kind == "coil-change"))

    def window_start_s(self) -> float:
        """KPIs are taken after the first disturbance or event starts (t = 1 s in the paper)."""
        if self.kpi_window_start_s is not None:
            return self.kpi_window_start_s
        starts = [d.start_s for d in self.disturbances] + [e.time_s for e in self.events]
        return min(starts) if starts else 0.0


def parse_scenario(doc) -> Scenario:
    """Validate a scenario document or raise a one-line ScenarioError naming the field."""
    if not isinstance(doc, dict):
        raise ScenarioError("scenario: expected a mapping at the top level")
    try:
        return Scenario.model_validate(doc)
    except ValidationError as exc:
        raise ScenarioError(describe_validation_error(exc)) from None


def load_scenario(path: str | Path) -> Scenario:
    return parse_scenario(read_yaml(path, "scenario", ScenarioError))


def load_coil_schedules(scenario: Scenario, scenario_path: Path | None, schedules_dir: Path | None = None) -> dict:
    """The schedules of the scenario's coil-change events by name, each looked up where the scenario's own
    schedule would be (``resolve_schedule_path``)."""
    return {
        name: load_schedule(
            resolve_schedule_path(scenario.model_copy(update={"schedule": name}), scenario_path, schedules_dir)
        )
        for name in scenario.coil_change_schedules()
    }


def resolve_schedule_path(scenario: Scenario, scenario_path: Path | None, schedules_dir: Path | None = None) -> Path:
    """A scenario names its schedule relative to its own folder, or to the schedules folder above it."""
    candidates = []
    if scenario_path is not None:
        candidates += [scenario_path.parent / scenario.schedule, scenario_path.parent.parent / scenario.schedule]
    if schedules_dir is not None:
        candidates.append(schedules_dir / scenario.schedule)
    candidates.append(Path(scenario.schedule))
    for c in candidates:
        if c.is_file():
            return c
    raise ScenarioError(f"schedule: '{scenario.schedule}' not found next to the scenario or in the schedules folder")
