"""Deformation resistance of a pass from temperature, for schedules that give a temperature instead of K.

Hensel-Spittel ("Freiberg") flow stress with the S355J2 coefficients stored by the pyroll project
(pyroll-freiberg-flow-stress, materials/s355j2.py), as gathered in shared/schedules-reference.md:
``kf = A e^(m1 T) e'^m2 e^(m4/e') (1+e')^(m5 T) e^(m7 e') r'^(m8 T)`` with T in deg C and strain and
strain rate shifted by 0.1. The coefficients' validity range was not checked; F5-F7 strain rates above
about 100 1/s are an extrapolation. Plane-strain resistance K = 1.155 * mean kf over the pass.
"""

import numpy as np

S355J2 = {"A": 2852.66e6, "m1": -0.00244, "m2": 0.41934, "m4": 0.00088, "m5": -0.00149, "m7": 0.12169, "m8": 0.000127}
PLANE_STRAIN_FACTOR = 2.0 / np.sqrt(3.0)


def hensel_spittel_pa(temperature_c, strain, strain_rate_1_s, c=S355J2):
    """Flow stress kf in Pa."""
    e = strain + 0.1
    r = strain_rate_1_s + 0.1
    t = temperature_c
    return (
        c["A"]
        * np.exp(c["m1"] * t)
        * e ** c["m2"]
        * np.exp(c["m4"] / e)
        * (1.0 + e) ** (c["m5"] * t)
        * np.exp(c["m7"] * e)
        * r ** (c["m8"] * t)
    )


def pass_resistance_pa(temperature_c, entry_m, exit_m, roll_radius_m, strip_speed_m_s, samples: int = 32):
    """Plane-strain deformation resistance of a pass: 1.155 * kf averaged over the pass strain.

    The strain rate uses the no-slip strip speed (slip is a few per cent), which keeps this a plain
    function of the schedule instead of a fixed point with the trim.
    """
    log_reduction = np.log(entry_m / exit_m)
    total_strain = PLANE_STRAIN_FACTOR * log_reduction
    rate = strip_speed_m_s / np.sqrt(roll_radius_m * (entry_m - exit_m)) * log_reduction
    strains = np.linspace(0.0, total_strain, samples)
    return PLANE_STRAIN_FACTOR * float(np.mean(hensel_spittel_pa(temperature_c, strains, rate)))
