"""Looper geometry and load torque (sections 2.1-2.2 and Figure 1 of the paper).

theta is measured from the horizontal; the looper roll lifts the strip above the pass line by
``R_l sin(theta) + R_r - H_1``. Functions broadcast over loopers and accept complex theta.
"""

import numpy as np

from millsim.params import LooperParams


def roll_lift_m(theta_rad, lp: LooperParams):
    """Height of the strip contact above the pass line; positive when the roll touches the strip."""
    return lp.arm_length_m * np.sin(theta_rad) + lp.roll_radius_m - lp.pivot_depth_m


def strip_angles_rad(theta_rad, lp: LooperParams):
    """Upstream and downstream strip angles alpha(theta), beta(theta)."""
    lift = roll_lift_m(theta_rad, lp)
    alpha = np.arctan(lift / (lp.upstream_distance_m + lp.arm_length_m * np.cos(theta_rad)))
    beta = np.arctan(lift / (lp.downstream_distance_m - lp.arm_length_m * np.cos(theta_rad)))
    return alpha, beta


def strip_length_m(theta_rad, lp: LooperParams):
    """Geometric strip length L(theta) = l_1 + l_2 between the two stands."""
    lift = roll_lift_m(theta_rad, lp)
    l1 = np.sqrt((lp.upstream_distance_m + lp.arm_length_m * np.cos(theta_rad)) ** 2 + lift**2)
    l2 = np.sqrt((lp.downstream_distance_m - lp.arm_length_m * np.cos(theta_rad)) ** 2 + lift**2)
    return l1 + l2


def length_gradient_m(theta_rad, lp: LooperParams):
    """F_3(theta) = R_l [sin(theta + beta) - sin(theta - alpha)] = dL/dtheta (eq 5)."""
    alpha, beta = strip_angles_rad(theta_rad, lp)
    return lp.arm_length_m * (np.sin(theta_rad + beta) - np.sin(theta_rad - alpha))


def load_torque_nm(theta_rad, sigma_pa, thickness_m, width_m, density_kg_m3, gravity_m_s2, lp: LooperParams):
    """T_load = T_sigma + T_s + T_L (section 2.1)."""
    section_m2 = thickness_m * width_m
    tension = sigma_pa * section_m2 * length_gradient_m(theta_rad, lp)
    strip_weight = 0.5 * gravity_m_s2 * density_kg_m3 * lp.span_m * section_m2 * lp.arm_length_m * np.cos(theta_rad)
    looper_weight = gravity_m_s2 * lp.mass_kg * lp.cog_distance_m * np.cos(theta_rad)
    return tension + strip_weight + looper_weight
