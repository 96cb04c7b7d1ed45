"""Looper setpoint changes, checked the same way whichever path they came by (scenario, REST, Zenoh).

A request (``SetpointRequest``) is first checked for its shape and the ranges any looper has; then
``apply_setpoint`` checks it against the looper it is for (its angle range, its roll above the pass line,
a tension its downstream stand can take) and that the mill still trims.

>>> parse_setpoint({"theta_deg": True})
Traceback (most recent call last):
...
millsim.errors.SetpointError: theta_deg: Input should be a valid number
"""

import math
from typing import Any

from pydantic import BaseModel, ConfigDict, model_validator

from millsim.errors import MillsimError, SetpointError
from millsim.fields import AngleDeg, TensionMpa
from millsim.params import MillParams
from millsim.physics.looper import roll_lift_m
from millsim.physics.trim import trim_mill
from millsim.units import DEG, MPA
from millsim.validation import validate_document

# tension stays below this fraction of the downstream stand's deformation resistance
MAX_TENSION_FRACTION = 0.3


class SetpointRequest(BaseModel):
    """New references of one looper: either or both."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    theta_deg: AngleDeg | None = None
    sigma_mpa: TensionMpa | None = None

    @model_validator(mode="after")
    def _one_given(self):
        if self.theta_deg is None and self.sigma_mpa is None:
            raise ValueError("give theta_deg, sigma_mpa or both")
        return self


def parse_setpoint(doc: Any) -> SetpointRequest:
    """Validate a setpoint document (a dict from JSON) or raise a one-line SetpointError naming the field."""
    return validate_document(SetpointRequest, doc, "setpoint", SetpointError, shape="a JSON object")


def apply_setpoint(
    p: MillParams, number: int, theta_rad: float | None = None, sigma_pa: float | None = None
) -> MillParams:
    """Params with looper ``number``'s references changed, or a one-line SetpointError naming the field."""
    j = p.looper_index(number)
    lp = p.loopers
    theta = lp.theta_ref_rad.copy()
    sigma = lp.sigma_ref_pa.copy()
    if theta_rad is not None:
        theta[j] = _checked_theta(p, j, number, theta_rad)
    if sigma_pa is not None:
        sigma[j] = _checked_sigma(p, j, number, sigma_pa)
    new = p.with_loopers(theta_ref_rad=theta, sigma_ref_pa=sigma)
    try:
        trim_mill(new)
    except MillsimError as exc:
        raise SetpointError(f"looper {number}: setpoint cannot be trimmed: {exc}") from None
    return new


def _checked_theta(p: MillParams, j: int, number: int, theta_rad: float) -> float:
    lo, hi = p.loopers.theta_min_rad[j], p.loopers.theta_max_rad[j]
    if not (math.isfinite(theta_rad) and lo < theta_rad < hi):
        raise SetpointError(
            f"looper {number}: theta_deg={theta_rad / DEG:g} is outside its angle range "
            f"({lo / DEG:g}, {hi / DEG:g}) deg"
        )
    trial = p.loopers.theta_ref_rad.copy()
    trial[j] = theta_rad
    if roll_lift_m(trial, p.loopers)[j] <= 0.0:
        raise SetpointError(f"looper {number}: theta_deg={theta_rad / DEG:g} puts the roll below the pass line")
    return theta_rad


def _checked_sigma(p: MillParams, j: int, number: int, sigma_pa: float) -> float:
    limit = MAX_TENSION_FRACTION * p.stands.deformation_resistance_pa[j + 1]
    if not (math.isfinite(sigma_pa) and 0.0 < sigma_pa <= limit):
        raise SetpointError(
            f"looper {number}: sigma_mpa={sigma_pa / MPA:g} is outside (0, {limit / MPA:.4g}] MPa "
            f"({MAX_TENSION_FRACTION:g} of the downstream stand's deformation resistance)"
        )
    return sigma_pa
