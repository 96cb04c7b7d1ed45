"""Unit conversions between SI (inside millsim) and the units of boundaries and of the paper.

The paper's eq (21) and its controllers (eq 24, rho, epsilon) live in deg, deg/s, MPa, kN*m and
cm/s; ``PAPER_STATE_SI_PER_UNIT`` and ``PAPER_INPUT_SI_PER_UNIT`` give the SI value of one paper
unit for each entry of the augmented state ``[q, theta, omega, p, sigma, T_u, V_R]`` and of the input
``[T_u_ref, V_R_ref]``.
"""

import math

import numpy as np

DEG = math.pi / 180.0  # rad per deg
MPA = 1.0e6  # Pa per MPa
KNM = 1.0e3  # N*m per kN*m
CM_S = 1.0e-2  # m/s per cm/s
MM = 1.0e-3  # m per mm

PAPER_STATE_NAMES = ("q", "theta", "omega", "p", "sigma", "T_u", "V_R")
PAPER_STATE_UNITS = {
    "q": "deg*s",
    "theta": "deg",
    "omega": "deg/s",
    "p": "MPa*s",
    "sigma": "MPa",
    "T_u": "kN*m",
    "V_R": "cm/s",
}
PAPER_INPUT_NAMES = ("T_u_ref", "V_R_ref")
PAPER_INPUT_UNITS = {"T_u_ref": "kN*m", "V_R_ref": "cm/s"}
PAPER_DISTURBANCE_NAMES = ("w_omega", "w_xi")
PAPER_DISTURBANCE_UNITS = {"w_omega": "kN*m", "w_xi": "cm/s"}

PAPER_STATE_SI_PER_UNIT = np.array([DEG, DEG, DEG, MPA, MPA, KNM, CM_S])
PAPER_INPUT_SI_PER_UNIT = np.array([KNM, CM_S])
PAPER_DISTURBANCE_SI_PER_UNIT = np.array([KNM, CM_S])
