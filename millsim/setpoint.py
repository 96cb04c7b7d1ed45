"""Looper setpoint changes, checked the same way whichever path they came by (scenario, REST, Zenoh)."""

import math

from millsim.errors import MillsimError, SetpointError
from millsim.params import MillParams
from millsim.physics.looper import roll_lift_m
from millsim.physics.trim import trim_mill
from millsim.units import DEG, MPA

# tension stays below this fraction of the downstream stand's deformation resistance
MAX_TENSION_FRACTION = 0.3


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
