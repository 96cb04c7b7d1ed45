"""Scenario files: which schedule, which controllers, and the disturbances and events, as data.

A disturbance drives one channel (its unit is in its name) on some loopers or stands with a signal
that starts at ``start_s``. A signal's clock reads the time since its ``start_s`` (``time_origin: start``,
the default: a sine of phase 0 starts at 0 whenever it starts), or the scenario's own time
(``time_origin: absolute``: the paper's formulas such as ``sin(10 t + 3)``, written in absolute time, keep
their phase when they start at t = 1 s). Events happen at ``time_s``: setpoint steps, controller switches
and faults. Noise is seeded per channel from the scenario seed, so a run is reproducible wherever it runs.
"""

from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    field_validator,
    model_validator,
)

from millsim import fields
from millsim.control.base import check_controller_name
from millsim.documents import read_yaml
from millsim.errors import MillsimError, ScenarioError, shown
from millsim.fields import AngleDeg, Bool, DurationS, LooperKey, LooperNumber, Seed, TensionMpa, Text, TimeS, bounds
from millsim.schedule import Schedule, load_schedule
from millsim.sim.slots import MAX_DELAY_PERIODS
from millsim.validation import validate_document

# a disturbance's size in its channel's unit (kN*m, cm/s, mm, MPa): finite, and far beyond any real one
Amplitude = Annotated[float, bounds(-1e4, 1e4)]
RateHz = Annotated[float, bounds(0.0, 1e4, "rad/s")]
PeriodS = Annotated[float, bounds(1e-4, 1e4, "s")]
ScheduleRef = Annotated[str, Field(strict=True, min_length=1, max_length=256)]

LOOPER_CHANNELS = ("w_omega_knm", "w_xi_cm_s", "e_t_knm")
STAND_CHANNELS = ("e_v_cm_s", "exit_thickness_mm", "deformation_resistance_mpa")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


def _controller_name(name: str) -> str:
    """A name of the controller registry (``millsim.control.base.check_controller_name``), as a field error."""
    try:
        return check_controller_name(name)
    except MillsimError as exc:
        raise ValueError(str(exc).removeprefix("controller: ")) from None


ControllerName = Annotated[fields.ControllerText, AfterValidator(_controller_name)]
PoleS = Annotated[float, bounds(-1e5, 0.0, "1/s")]


class Constant(_Model):
    kind: Literal["constant"]
    value: Amplitude


class Sine(_Model):
    kind: Literal["sine"]
    amplitude: Amplitude
    frequency_rad_s: RateHz
    phase_rad: Annotated[float, bounds(-100.0, 100.0)] = 0.0


class Noise(_Model):
    """Band-limited white noise: uniform in [low, high], held for ``sample_period_s``."""

    kind: Literal["noise"]
    low: Amplitude
    high: Amplitude
    sample_period_s: PeriodS = 0.01

    @model_validator(mode="after")
    def _ordered(self):
        if not self.low < self.high:
            raise ValueError(f"noise: low={self.low:g} must be below high={self.high:g}")
        return self


class Ramp(_Model):
    """Linear change at ``rate_per_s`` for ``duration_s``, then held (an AGC gauge correction)."""

    kind: Literal["ramp"]
    rate_per_s: Amplitude
    duration_s: DurationS


class Eccentricity(_Model):
    """A sine at the stand's work-roll rotation frequency V_R / (2 pi R_w), times ``harmonic``."""

    kind: Literal["eccentricity"]
    amplitude: Amplitude
    harmonic: Annotated[float, bounds(0.0, 100.0, above=True)] = 1.0


class SkidMarks(_Model):
    """Periodic raised-cosine bumps of ``amplitude``, ``width_s`` wide every ``period_s``; each stand
    sees them later by the strip's travel time from F1."""

    kind: Literal["skid-marks"]
    amplitude: Amplitude
    period_s: PeriodS
    width_s: PeriodS


Signal = Annotated[Constant | Sine | Noise | Ramp | Eccentricity | SkidMarks, Field(discriminator="kind")]


class Disturbance(_Model):
    channel: Literal[
        "w_omega_knm", "w_xi_cm_s", "e_t_knm", "e_v_cm_s", "exit_thickness_mm", "deformation_resistance_mpa"
    ]
    loopers: Literal["all"] | Annotated[list[LooperNumber], Field(max_length=fields.MAX_LOOPER)] | None = None
    stands: Literal["all"] | Annotated[list[fields.Name], Field(max_length=fields.MAX_STANDS)] | None = None
    start_s: TimeS = 0.0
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
    time_s: TimeS
    looper: LooperNumber
    theta_deg: AngleDeg | None = None
    sigma_mpa: TensionMpa | None = None


class ControllerEvent(_Model):
    kind: Literal["controller"]
    time_s: TimeS
    looper: LooperNumber
    controller: ControllerName


class AngleSensorLoss(_Model):
    kind: Literal["angle-sensor-loss"]
    time_s: TimeS
    looper: LooperNumber


class TensionMeterBias(_Model):
    kind: Literal["tension-meter-bias"]
    time_s: TimeS
    looper: LooperNumber
    bias_mpa: Annotated[float, bounds(-100.0, 100.0, "MPa")]


class AsrSaturation(_Model):
    kind: Literal["asr-saturation"]
    time_s: TimeS
    looper: LooperNumber
    speed_correction_limit_m_s: Annotated[float, bounds(0.0, 50.0, "m/s")]


class CascadeEvent(_Model):
    kind: Literal["speed-cascade"]
    time_s: TimeS
    enabled: Bool


class CoilChange(_Model):
    """The next coil: from ``time_s`` the run continues on ``schedule`` (named like the scenario's own),
    restarted at that schedule's trim with its controllers designed anew from the controller set."""

    kind: Literal["coil-change"]
    time_s: TimeS
    schedule: ScheduleRef


Event = Annotated[
    SetpointEvent | ControllerEvent | AngleSensorLoss | TensionMeterBias | AsrSaturation | CascadeEvent | CoilChange,
    Field(discriminator="kind"),
]


class ControllerSet(_Model):
    """One controller per looper: ``default`` for all, ``loopers`` overrides some by number."""

    label: Annotated[str, Field(strict=True, min_length=1, max_length=64)]
    default: ControllerName
    loopers: Annotated[dict[LooperKey, ControllerName], Field(max_length=fields.MAX_LOOPER)] = {}

    def for_looper(self, number: int) -> str:
        return self.loopers.get(number, self.default)


# a controller name for every looper, or a set; the discriminator keeps a refusal to the one that was meant
ControllerEntry = Annotated[
    Annotated[ControllerName, fields.union_tag("name")] | Annotated[ControllerSet, fields.union_tag("set")],
    Discriminator(lambda entry: "<name>" if isinstance(entry, str) else "<set>"),
]
Weight = Annotated[float, bounds(0.0, 1e6)]


class DesignOptions(_Model):
    """Design options of the mixed H2/H-infinity controllers a scenario may set (the fields of the same name
    in ``millsim.control.base.ControllerOptions``, where their units and defaults are documented); a field
    left out keeps its default."""

    h2_weight_q: Weight | None = None
    h2_weight_theta: Weight | None = None
    h2_weight_p: Weight | None = None
    h2_weight_sigma: Weight | None = None
    h2_input_weight: Weight | None = None
    gamma_max_factor: Annotated[float, bounds(1.0, 100.0, above=True)] | None = None
    pole_band_per_s: tuple[PoleS, PoleS] | None = None
    plant_gamma_max_factor: Annotated[float, bounds(1.0, 100.0, above=True)] | None = None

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
    name: fields.Name
    description: Text = ""
    schedule: ScheduleRef
    looper: LooperNumber | None = None  # the paper's isolated single-looper plant around this looper
    duration_s: DurationS
    control_period_s: Annotated[float, bounds(1e-4, 0.1, "s")] = 0.001
    substeps: Annotated[int, fields.whole(1, 100)] = 1
    record_every: Annotated[int, fields.whole(1, 100_000)] = 1
    seed: Seed = 0
    seeds: Annotated[list[Seed], Field(min_length=1, max_length=1000)] | None = None
    speed_cascade: Bool = False
    # computation delay: the command computed from the sample at period k acts on the actuators from k + d
    control_delay_periods: Annotated[int, fields.whole(0, MAX_DELAY_PERIODS, "control periods")] = 0
    kpi_window_start_s: TimeS | None = None
    controllers: Annotated[list[ControllerEntry], Field(min_length=1, max_length=32)]
    disturbances: Annotated[list[Disturbance], Field(max_length=100)] = []
    events: Annotated[list[Event], Field(max_length=1000)] = []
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
    return validate_document(Scenario, doc, "scenario", ScenarioError)


def load_scenario(path: str | Path) -> Scenario:
    return parse_scenario(read_yaml(path, "scenario", ScenarioError))


def load_coil_schedules(
    scenario: Scenario,
    scenario_path: Path | None,
    schedules_dir: Path | None = None,
    load: Callable[[Path], Schedule] = load_schedule,
) -> dict:
    """The schedules of the scenario's coil-change events by name, each looked up where the scenario's own
    schedule would be (``resolve_schedule_path``) and read by ``load``."""
    return {
        name: load(resolve_schedule_path(scenario.model_copy(update={"schedule": name}), scenario_path, schedules_dir))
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
    raise ScenarioError(
        f"schedule: {shown(scenario.schedule)} not found next to the scenario or in the schedules folder"
    )
