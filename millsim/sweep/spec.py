"""What a sweep varies: ``FIELD=SPEC`` variations, resolved against a schedule into the hypercube's dimensions.

FIELD is a numeric schedule field by its unit-suffixed name, with a scope:

- ``strip.youngs_modulus_mpa``, ``exit_speed_m_s``: a field of the strip, or of the schedule itself;
- ``stands.deformation_resistance_mpa``: every stand by one common draw (one dimension);
- ``stands.*.deformation_resistance_mpa``: every stand by its own draw (one dimension per stand);
- ``stands.F3.deformation_resistance_mpa`` or ``stands.3.…``: one stand, by name or number (F1 is 1);
- ``loopers.inertia_kg_m2``, ``loopers.*.inertia_kg_m2``, ``loopers.4.inertia_kg_m2``: the same for loopers;
- ``control_delay_periods``: the scenario's computation delay, in whole control periods.

SPEC is ``±20%`` (or ``+-20%``): a factor in [0.8, 1.2] on the nominal value; ``±30`` (or ``+-30``): an
offset in the field's unit; ``a..b``: the value itself, in [a, b] (whole numbers for
``control_delay_periods``). A stand whose schedule gives ``temperature_c`` has its deformation resistance
from the flow-stress model; varying ``deformation_resistance_mpa`` there varies that value.

>>> parse_variation("stands.*.deformation_resistance_mpa=±20%")
Variation(text='stands.*.deformation_resistance_mpa=±20%', path=('stands', '*', 'deformation_resistance_mpa'), \
mode='factor', low=0.8, high=1.2)
>>> parse_variation("control_delay_periods=0..2").mode
'value'
"""

import re
from dataclasses import dataclass
from types import UnionType
from typing import Annotated, Literal, Union, get_args, get_origin

import numpy as np

from millsim.errors import ScenarioError
from millsim.schedule import Looper, Schedule, Stand, Strip
from millsim.sim.slots import MAX_DELAY_PERIODS

Mode = Literal["factor", "offset", "value"]
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_SPREAD = re.compile(rf"^(?:±|\+-|\+/-)\s*(?P<size>{_NUMBER})\s*(?P<percent>%?)$")
_RANGE = re.compile(rf"^(?P<low>{_NUMBER})\s*\.\.\s*(?P<high>{_NUMBER})$")
SCENARIO_FIELDS = ("control_delay_periods",)  # the scenario fields a sweep may vary, all whole numbers


@dataclass(frozen=True)
class Variation:
    """One ``FIELD=SPEC`` as written, parsed but not yet resolved against a schedule."""

    text: str
    path: tuple[str, ...]
    mode: Mode
    low: float
    high: float


@dataclass(frozen=True)
class Dimension:
    """One axis of the hypercube: a field of one or more stands or loopers (``targets``, their indices), of the
    strip (group ``strip``), of the schedule itself (``schedule``) or of the scenario (``scenario``).

    ``mode`` says what a draw is: a factor on the nominal value, an offset from it, or the value itself."""

    label: str
    group: str
    field: str
    targets: tuple[int, ...]
    mode: Mode
    low: float
    high: float
    integer: bool = False

    @property
    def column(self) -> str:
        """The name of this dimension's draw in reports: the label, with ``.factor`` or ``.offset``."""
        return self.label + {"factor": ".factor", "offset": ".offset", "value": ""}[self.mode]

    @property
    def nominal(self) -> float | None:
        """The draw that leaves the field as it is (None for an absolute range)."""
        return {"factor": 1.0, "offset": 0.0, "value": None}[self.mode]

    def draws(self, u: np.ndarray) -> np.ndarray:
        """The draws at points ``u`` of the unit interval: evenly in [low, high], or its whole numbers."""
        if self.integer:
            count = int(self.high - self.low) + 1
            return self.low + np.minimum(np.floor(u * count), count - 1)
        return self.low + u * (self.high - self.low)


def parse_variation(text: str) -> Variation:
    """``FIELD=SPEC`` parsed, or a ValueError that says what is wrong with it."""
    field, sep, spec = text.partition("=")
    path = tuple(field.strip().split("."))
    if not sep or not all(re.fullmatch(r"[A-Za-z0-9_*]+", part) for part in path):
        raise ValueError(f"'{text[:80]}' is not FIELD=SPEC (e.g. stands.deformation_resistance_mpa=±20%)")
    spec = spec.strip()
    spread, span = _SPREAD.match(spec), _RANGE.match(spec)
    if spread:
        size = float(spread["size"])
        if spread["percent"]:
            if not 0 < size < 100:
                raise ValueError(f"{field}: ±{size:g}% must be above 0 and below 100 %")
            return Variation(text, path, "factor", round(1 - size / 100, 12), round(1 + size / 100, 12))
        if not size > 0:
            raise ValueError(f"{field}: ±{size:g} must be above 0")
        return Variation(text, path, "offset", -size, size)
    if span:
        low, high = float(span["low"]), float(span["high"])
        if not low < high:
            raise ValueError(f"{field}: the range {low:g}..{high:g} must go from low to high")
        return Variation(text, path, "value", low, high)
    raise ValueError(f"{field}: '{spec[:40]}' is not ±P%, ±X or a..b")


def _numeric_fields(model) -> tuple[str, ...]:
    """The float fields of a schedule model (optional ones too), the ones a sweep may vary."""
    return tuple(name for name, info in model.model_fields.items() if _is_float(info.annotation))


def _is_float(annotation) -> bool:
    if annotation is float:
        return True
    if get_origin(annotation) is Annotated:
        return _is_float(get_args(annotation)[0])
    return get_origin(annotation) in (Union, UnionType) and any(_is_float(a) for a in get_args(annotation))


GROUPS = {"strip": Strip, "stands": Stand, "loopers": Looper}
SCHEDULE_FIELDS = ("exit_speed_m_s", "entry_tension_mpa", "exit_tension_mpa")
RESISTANCE_FIELDS = ("deformation_resistance_mpa", "temperature_c")


def resolve(variations: list[Variation], schedule: Schedule) -> list[Dimension]:
    """The dimensions the variations span on ``schedule``, or a one-line ScenarioError naming the variation."""
    dimensions: list[Dimension] = []
    owner: dict[tuple, int] = {}
    for i, v in enumerate(variations):
        try:
            found = _dimensions(v, schedule)
        except ValueError as exc:
            raise ScenarioError(f"vary.{i}: {exc}") from None
        for d in found:
            # K and the temperature it may come from are one property of a stand
            field = "resistance" if d.field in RESISTANCE_FIELDS else d.field
            for key in [(d.group, field, t) for t in d.targets] or [(d.group, field, -1)]:
                if key in owner:
                    raise ScenarioError(f"vary.{i}: {d.label} is varied by vary.{owner[key]} already")
                owner[key] = i
        dimensions += found
    return dimensions


def _dimensions(v: Variation, schedule: Schedule) -> list[Dimension]:
    *scope, field = v.path
    make = lambda label, group, targets=(), integer=False: Dimension(
        label, group, field, targets, v.mode, v.low, v.high, integer
    )
    if not scope:
        if field in SCENARIO_FIELDS:
            _check_delay(v)
            return [make(field, "scenario", integer=True)]
        if field not in SCHEDULE_FIELDS:
            known = ", ".join(SCHEDULE_FIELDS + SCENARIO_FIELDS)
            raise ValueError(f"{field} is not a field a sweep varies at the top level ({known}, or strip.…)")
        return [make(field, "schedule")]
    group = scope[0]
    if group not in GROUPS or len(scope) > 2 or (group == "strip" and len(scope) > 1):
        raise ValueError(f"{'.'.join(v.path)}: expected strip.FIELD, stands[.WHICH].FIELD or loopers[.WHICH].FIELD")
    if field not in _numeric_fields(GROUPS[group]):
        known = ", ".join(_numeric_fields(GROUPS[group]))
        raise ValueError(f"{'.'.join(v.path)}: {field} is not a numeric field of the {group[:-1] or 'strip'} ({known})")
    if group == "strip":
        return [make(f"strip.{field}", "strip")]
    entries = schedule.stands if group == "stands" else schedule.loopers
    names = [s.name for s in schedule.stands] if group == "stands" else [str(n + 1) for n in range(len(entries))]
    which = scope[1] if len(scope) == 2 else None
    for index in range(len(entries)) if which in (None, "*") else [_entry(which, names, group)]:
        _check_resistance_source(group, field, entries[index], names[index])
    if which is None:
        return [make(f"{group}.{field}", group, tuple(range(len(entries))))]
    chosen = range(len(entries)) if which == "*" else [_entry(which, names, group)]
    return [make(f"{group}.{names[k]}.{field}", group, (k,)) for k in chosen]


def _entry(which: str, names: list[str], group: str) -> int:
    """The index of stand ``which`` (a name or a number from 1) or looper ``which`` (its number)."""
    if which in names:
        return names.index(which)
    if which.isdigit() and 1 <= int(which) <= len(names):
        return int(which) - 1
    raise ValueError(f"{group}.{which}: no such {group[:-1]} ({', '.join(names)})")


def _check_resistance_source(group: str, field: str, entry, name: str) -> None:
    if group == "stands" and field == "temperature_c" and entry.temperature_c is None:
        raise ValueError(
            f"stands.{name}.temperature_c: stand {name} gives deformation_resistance_mpa, not a temperature"
        )


def _check_delay(v: Variation) -> None:
    whole = v.low == int(v.low) and v.high == int(v.high)
    if v.mode != "value" or not whole or not 0 <= v.low < v.high <= MAX_DELAY_PERIODS:
        raise ValueError(
            f"control_delay_periods: give whole periods a..b within 0..{MAX_DELAY_PERIODS}, not '{v.text}'"
        )
