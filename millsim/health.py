"""When a run has failed although the engine kept it going: its strip breaks, or a looper leaves its angle range.

The engine stops a member whose strip goes slack or whose state diverges (``Simulation.status``). A strip
pulled to its flow stress between two stands necks and tears, and a looper arm outside its angle range
hits its stops; the engine's model knows neither, so runs are judged against them afterwards (the nightly
regression for strip breaks, a robustness sweep for both).
"""

import numpy as np

from millsim.params import MillParams
from millsim.physics.flow_stress import PLANE_STRAIN_FACTOR
from millsim.units import DEG, MPA

# the deformation resistance K is the plane-strain flow stress, so the flow stress is K / (2 / sqrt 3)
FLOW_STRESS_PER_RESISTANCE = 1 / PLANE_STRAIN_FACTOR


def strip_break_tension_pa(p: MillParams) -> np.ndarray:
    """Per looper, the tension at which its strip tears: the lower flow stress of the two stands it joins."""
    k = p.stands.deformation_resistance_pa
    return np.minimum(k[:-1], k[1:]) * FLOW_STRESS_PER_RESISTANCE


def strip_break_reason(looper: int, sigma_pa: float, t_s: float, limit_pa: float) -> str:
    """The one line that says where and when a strip broke."""
    return (
        f"strip break: looper {looper} tension {sigma_pa / MPA:.1f} MPa at t = {t_s:.3f} s reached the "
        f"flow stress {limit_pa / MPA:.1f} MPa"
    )


def angle_range_reason(looper: int, theta_rad: float, t_s: float, p: MillParams) -> str:
    """The one line that says where and when a looper left its angle range."""
    j = p.looper_index(looper)
    low, high = p.loopers.theta_min_rad[j] / DEG, p.loopers.theta_max_rad[j] / DEG
    return (
        f"angle out of range: looper {looper} at {theta_rad / DEG:.2f} deg at t = {t_s:.3f} s, "
        f"outside its range ({low:g}, {high:g}) deg"
    )
