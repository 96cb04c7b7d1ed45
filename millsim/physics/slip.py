"""Forward and backward slip of a stand (section 2.2 of the paper).

Forward slip follows the neutral-point formula with the tension difference across the stand;
backward slip follows from mass flow through the roll bite. All functions are numpy ufunc
compositions, so they broadcast over stands and accept complex arguments (complex-step
linearisation).
"""

import numpy as np


def neutral_angle_base(entry_thickness_m, exit_thickness_m, roll_radius_m):
    """Tension-free part of the neutral-angle argument of gamma_i.

    ``0.5 atan(sqrt(eps/(1-eps))) + (pi/8) ln(1-eps) sqrt(h/R)`` with ``eps = (H - h)/H``.
    """
    reduction = (entry_thickness_m - exit_thickness_m) / entry_thickness_m
    root_h_r = np.sqrt(exit_thickness_m / roll_radius_m)
    return 0.5 * np.arctan(np.sqrt(reduction / (1.0 - reduction))) + np.pi / 8.0 * np.log(1.0 - reduction) * root_h_r


def forward_slip(entry_thickness_m, exit_thickness_m, roll_radius_m, resistance_pa, front_tension_pa, back_tension_pa):
    """S_f = (R/h) gamma^2 with gamma = sqrt(h/R) tan(...) (section 2.2).

    Front tension (downstream of the stand) raises the slip, back tension lowers it, each scaled by
    the deformation resistance ``K``.
    """
    root_h_r = np.sqrt(exit_thickness_m / roll_radius_m)
    tension_term = 0.5 * root_h_r * (front_tension_pa - back_tension_pa) / resistance_pa
    gamma = root_h_r * np.tan(neutral_angle_base(entry_thickness_m, exit_thickness_m, roll_radius_m) + tension_term)
    return roll_radius_m / exit_thickness_m * gamma**2


def backward_slip(entry_thickness_m, exit_thickness_m, forward_slip_of_stand):
    """S_b = 1 - (h/H)(1 + S_f): strip entering slower than the rolls by mass flow through the bite."""
    return 1.0 - exit_thickness_m / entry_thickness_m * (1.0 + forward_slip_of_stand)
