"""The paper's printed numbers, kept in one place for the comparisons that quote them.

Units are the paper's (deg, deg/s, MPa, kN*m, cm/s; the integral states q, p in deg*s and MPa*s), as in
eqs (21)-(24); see shared/paper-notes.md for the two misprints (H has 9 rows; D[5, 2] is printed with
both signs).

>>> EQ24_K.shape
(2, 7)
>>> round(float(GAMMA_PRINTED), 4)
7.0729
"""

from typing import NamedTuple

import numpy as np

GAMMA_PRINTED = 7.0729  # the H-infinity index the paper reports for eq (23) (the infimum is 5 sqrt 2)


class Eq21Entry(NamedTuple):
    """One printed entry of eq (21): ``matrix[row, col]`` of the looper model in the paper's units."""

    label: str
    matrix: str
    row: int
    col: int
    printed: float


EQ21_ENTRIES = (
    Eq21Entry("ω̇/θ", "A", 2, 1, -97.3),
    Eq21Entry("ω̇/σ", "A", 2, 4, -153.0),
    Eq21Entry("ω̇/T_u (and w_ω gain)", "A", 2, 5, 332.0),
    Eq21Entry("σ̇/ω", "A", 4, 2, 1.52),
    Eq21Entry("σ̇/σ", "A", 4, 4, -3.27),
    Eq21Entry("σ̇/V_R", "A", 4, 6, -21.7),
    Eq21Entry("σ̇/w_ξ", "D", 4, 1, 20.69),
)


def eq23_plant() -> tuple[np.ndarray, ...]:
    """``(A, B, D, C, H)`` of eq (23) with the weights printed under eq (24) (H with its 9 rows)."""
    A = np.zeros((7, 7))
    A[0, 1] = A[1, 2] = A[3, 4] = 1.0
    A[2, [1, 4, 5]] = [-97.3, -153.0, 332.0]
    A[4, [2, 4, 6]] = [1.52, -3.27, -21.7]
    A[5, 5], A[6, 6] = -100.0, -25.0
    B = np.zeros((7, 2))
    B[5, 0], B[6, 1] = 100.0, 25.0
    D = np.zeros((7, 2))
    D[2, 0], D[4, 1] = 332.0, 20.69  # eq (23)'s sign; eq (22) prints -20.69, no norm depends on it
    C = np.zeros((9, 7))
    C[:7, :7] = np.diag([0.1, 0.2, 0.1, 0.1, 0.2, 5.0, 5.0])
    H = np.zeros((9, 2))
    H[7:, :] = 5.0 * np.eye(2)
    return A, B, D, C, H


EQ24_K = np.array(
    [
        [-0.82, -0.02, -0.05, -1.21, 0.11, -0.78, 0.02],
        [-0.13, -0.03, 0.01, 0.08, 0.25, 0.01, -0.81],
    ]
)
EQ24_K.flags.writeable = False
