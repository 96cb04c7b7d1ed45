"""Rolling schedules: the pydantic models of the schedule files, validation, and conversion to SI params.

A schedule file (YAML) carries its units in its field names. ``stand_defaults`` and ``looper_defaults``
are merged under every stand and looper entry, so a file only spells out what differs. Stand speeds are
not in the file: they come from the trim of the whole mill. Every refusal is one line naming the stand
or looper, the field and the reason.
"""

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from millsim import fields
from millsim.documents import read_yaml
from millsim.errors import ScheduleError
from millsim.fields import AngleDeg, TensionMpa, Text, bounds
from millsim.params import LooperParams, MillParams, StandParams, StripParams
from millsim.physics.flow_stress import pass_resistance_pa
from millsim.physics.looper import roll_lift_m
from millsim.units import DEG, MM, MPA
from millsim.validation import describe_validation_error

if TYPE_CHECKING:  # the trim depends on the params this module builds: imported late, below
    from millsim.physics.trim import OperatingPoint

MAX_REDUCTION = 0.60
MAX_STANDS = fields.MAX_STANDS


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class Strip(_Model):
    entry_thickness_mm: Annotated[float, bounds(5.0, 100.0, "transfer bar gauge, mm")]
    width_mm: Annotated[float, bounds(500.0, 2500.0, "strip width, mm")]
    youngs_modulus_mpa: Annotated[float, bounds(1e3, 3e5, "Young's modulus at rolling temperature, MPa")]
    density_kg_m3: Annotated[float, bounds(1000.0, 20000.0, "kg/m3")]


class Stand(_Model):
    name: Annotated[str, fields.plain(16)]
    exit_thickness_mm: Annotated[float, bounds(0.5, 100.0, "exit gauge, mm")]
    work_roll_radius_m: Annotated[float, bounds(0.1, 1.0, "work-roll radius, m")]
    deformation_resistance_mpa: Annotated[float, bounds(10.0, 2000.0, "K, MPa")] | None = None
    temperature_c: Annotated[float, bounds(600.0, 1300.0, "deg C", above=True, below=True)] | None = None
    asr_time_constant_s: Annotated[float, bounds(1e-3, 5.0, "speed regulator time constant, s")] = 0.04
    max_roll_speed_m_s: Annotated[float, bounds(0.1, 50.0, "roll peripheral speed limit, m/s")] = 25.0

    @model_validator(mode="after")
    def _one_resistance_source(self):
        if (self.deformation_resistance_mpa is None) == (self.temperature_c is None):
            raise ValueError("give exactly one of deformation_resistance_mpa or temperature_c")
        return self


class Looper(_Model):
    arm_length_m: Annotated[float, bounds(0.05, 5.0, "R_l, m")]
    roll_radius_m: Annotated[float, bounds(0.01, 1.0, "R_r, m")]
    pivot_depth_m: Annotated[float, bounds(0.0, 3.0, "H_1: pass line to pivot, m", above=True)]
    upstream_distance_m: Annotated[float, bounds(0.1, 20.0, "L_1: upstream stand to pivot, m")]
    downstream_distance_m: Annotated[float, bounds(0.1, 20.0, "L_4: pivot to downstream stand, m")]
    mass_kg: Annotated[float, bounds(1.0, 1e5, "M_L, kg")]
    cog_distance_m: Annotated[float, bounds(0.0, 5.0, "R_G, m")]
    inertia_kg_m2: Annotated[float, bounds(0.1, 1e5, "J, kg m2")]
    atr_time_constant_s: Annotated[float, bounds(1e-3, 5.0, "torque regulator time constant, s")] = 0.01
    theta_ref_deg: AngleDeg
    sigma_ref_mpa: TensionMpa
    theta_min_deg: AngleDeg = 5.0
    theta_max_deg: AngleDeg = 45.0


class PaperOperatingPoint(_Model):
    """The operating values Table 2 prints, at which the paper linearises (they are not an equilibrium)."""

    looper: fields.LooperNumber
    upstream_roll_speed_m_s: Annotated[float, bounds(0.0, 50.0, above=True)]
    downstream_roll_speed_m_s: Annotated[float, bounds(0.0, 50.0, above=True)]


class Schedule(_Model):
    name: fields.Name
    description: Text = ""
    sources: Annotated[dict[fields.Name, Text], Field(max_length=64)] = {}
    strip: Strip
    exit_speed_m_s: Annotated[float, bounds(0.1, 30.0, "strip speed leaving the last stand, m/s")]
    entry_tension_mpa: Annotated[float, bounds(0.0, 100.0)] = 0.0
    exit_tension_mpa: Annotated[float, bounds(0.0, 100.0)] = 0.0
    stands: list[Stand] = Field(min_length=2, max_length=MAX_STANDS)
    loopers: list[Looper] = Field(max_length=MAX_STANDS - 1)
    paper_operating_point: PaperOperatingPoint | None = None

    @model_validator(mode="after")
    def _consistent(self):
        _check_stand_names(self)
        _check_gauges(self)
        _check_loopers(self)
        return self


def _check_stand_names(s: Schedule) -> None:
    seen: set[str] = set()
    for stand in s.stands:
        if stand.name in seen:
            raise ValueError(f"stand {stand.name}: name is used by another stand; stand names are unique")
        seen.add(stand.name)


def _check_gauges(s: Schedule) -> None:
    entry = s.strip.entry_thickness_mm
    for stand in s.stands:
        if stand.exit_thickness_mm >= entry:
            raise ValueError(
                f"stand {stand.name}: exit_thickness_mm={stand.exit_thickness_mm:g} is not thinner "
                f"than its entry {entry:g} mm"
            )
        reduction = 1.0 - stand.exit_thickness_mm / entry
        if reduction > MAX_REDUCTION:
            raise ValueError(
                f"stand {stand.name}: exit_thickness_mm={stand.exit_thickness_mm:g} is a reduction of "
                f"{100 * reduction:.1f} %, above the {100 * MAX_REDUCTION:.0f} % limit"
            )
        entry = stand.exit_thickness_mm


def _check_loopers(s: Schedule) -> None:
    if len(s.loopers) != len(s.stands) - 1:
        raise ValueError(f"loopers: {len(s.loopers)} given, a mill of {len(s.stands)} stands needs {len(s.stands) - 1}")
    for number, lp in enumerate(s.loopers, start=1):
        if not lp.theta_min_deg < lp.theta_ref_deg < lp.theta_max_deg:
            raise ValueError(
                f"looper {number}: theta_ref_deg={lp.theta_ref_deg:g} is outside its angle range "
                f"({lp.theta_min_deg:g}, {lp.theta_max_deg:g}) deg"
            )
        if lp.arm_length_m >= lp.downstream_distance_m:
            raise ValueError(
                f"looper {number}: arm_length_m={lp.arm_length_m:g} reaches past the downstream stand "
                f"(downstream_distance_m={lp.downstream_distance_m:g})"
            )


def _merge_defaults(doc: dict) -> dict:
    """Fold ``stand_defaults`` / ``looper_defaults`` under each entry (entries win)."""
    doc = dict(doc)
    for group, defaults_key in (("stands", "stand_defaults"), ("loopers", "looper_defaults")):
        defaults = doc.pop(defaults_key, None) or {}
        entries = doc.get(group)
        if isinstance(entries, list) and isinstance(defaults, dict):
            doc[group] = [{**defaults, **e} if isinstance(e, dict) else e for e in entries]
    return doc


def parse_schedule(doc: Any) -> Schedule:
    """Validate a schedule document (a dict from YAML or JSON) or raise a one-line ScheduleError."""
    if not isinstance(doc, dict):
        raise ScheduleError("schedule: expected a mapping at the top level")
    merged = _merge_defaults(doc)
    try:
        schedule = Schedule.model_validate(merged)
    except ValidationError as exc:
        raise ScheduleError(describe_validation_error(exc, merged)) from None
    to_params(schedule)  # the trim-level checks (mass flow, slips) belong to validation too
    return schedule


def load_schedule(path: str | Path) -> Schedule:
    """Read and validate a schedule file."""
    return parse_schedule(read_yaml(path, "schedule", ScheduleError))


def schedule_hash(schedule: Schedule) -> str:
    """Content hash of a schedule (sha256 of its canonical JSON); keys caches of trim and synthesis."""
    canonical = json.dumps(schedule.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def hashed_once() -> Callable[[Schedule], str]:
    """``schedule_hash``, each schedule object hashed once (schedules are frozen): for a caller that asks of the
    same few objects many times, such as a suite's cases or a batch's requests, which share a handful."""
    known: dict[int, tuple[Schedule, str]] = {}

    def digest(schedule: Schedule) -> str:
        if id(schedule) not in known:  # the schedule kept with it, so its id is not reused while this lives
            known[id(schedule)] = schedule, schedule_hash(schedule)
        return known[id(schedule)][1]

    return digest


def stand_resistances_pa(s: Schedule) -> np.ndarray:
    """Every stand's deformation resistance K, as given or from its temperature (the flow-stress model), Pa."""
    exit_mm = np.array([st.exit_thickness_mm for st in s.stands])
    entry_mm = np.concatenate(([s.strip.entry_thickness_mm], exit_mm[:-1]))
    # no-slip strip speed from mass flow, only for the flow-stress strain rate
    strip_speed = s.exit_speed_m_s * exit_mm[-1] / exit_mm
    out = []
    for st, h_in, h_out, v in zip(s.stands, entry_mm, exit_mm, strip_speed):
        if st.deformation_resistance_mpa is not None:
            out.append(st.deformation_resistance_mpa * MPA)
        else:
            out.append(pass_resistance_pa(st.temperature_c, h_in * MM, h_out * MM, st.work_roll_radius_m, v))
    return np.array(out)


def to_params(s: Schedule) -> MillParams:
    """SI parameters of the whole mill; runs the trim once so mass-flow problems surface here."""
    return trimmed_params(s)[0]


def trimmed_params(s: Schedule) -> "tuple[MillParams, OperatingPoint]":
    """``to_params`` and the trim it ran, for a caller that needs both (the isolated looper's segment)."""
    from millsim.physics.trim import trim_mill  # trim depends on params only; imported late to keep layers flat

    col = lambda seq, attr, scale=1.0: np.array([getattr(e, attr) * scale for e in seq])
    st, lp = s.stands, s.loopers
    params = MillParams(
        strip=StripParams(
            s.strip.entry_thickness_mm * MM,
            s.strip.width_mm * MM,
            s.strip.youngs_modulus_mpa * MPA,
            s.strip.density_kg_m3,
        ),
        stands=StandParams(
            tuple(e.name for e in st),
            col(st, "exit_thickness_mm", MM),
            col(st, "work_roll_radius_m"),
            stand_resistances_pa(s),
            col(st, "asr_time_constant_s"),
            col(st, "max_roll_speed_m_s"),
        ),
        loopers=LooperParams(
            col(lp, "arm_length_m"),
            col(lp, "roll_radius_m"),
            col(lp, "pivot_depth_m"),
            col(lp, "upstream_distance_m"),
            col(lp, "downstream_distance_m"),
            col(lp, "mass_kg"),
            col(lp, "cog_distance_m"),
            col(lp, "inertia_kg_m2"),
            col(lp, "atr_time_constant_s"),
            col(lp, "theta_ref_deg", DEG),
            col(lp, "sigma_ref_mpa", MPA),
            col(lp, "theta_min_deg", DEG),
            col(lp, "theta_max_deg", DEG),
        ),
        exit_speed_m_s=s.exit_speed_m_s,
        entry_tension_pa=s.entry_tension_mpa * MPA,
        exit_tension_pa=s.exit_tension_mpa * MPA,
    )
    _check_geometry(params)
    return params, trim_mill(params)


def _check_geometry(p: MillParams) -> None:
    lift = roll_lift_m(p.loopers.theta_ref_rad, p.loopers)
    for number, lift_m, theta in zip(p.looper_numbers, lift, p.loopers.theta_ref_rad):
        if lift_m <= 0.0:
            raise ScheduleError(
                f"looper {number}: geometry cannot touch the strip: at theta_ref_deg={theta / DEG:g} "
                f"the roll is {-lift_m * 1000:.1f} mm below the pass line "
                "(arm_length_m, roll_radius_m, pivot_depth_m)"
            )
