"""Reference data of the paper's H-infinity design, section 4.2.1 (eqs 23-24), in paper units.

State ``[q, theta, omega, p, sigma, T_u, V_R]`` in deg*s, deg, deg/s, MPa*s, MPa, kN*m, cm/s;
input ``[T_u_ref, V_R_ref]`` in kN*m and cm/s; disturbance ``[w_omega, w_xi]`` in kN*m and cm/s.
"""

from dataclasses import dataclass

import numpy as np
import pytest


@dataclass(frozen=True)
class Plant:
    """``x' = A x + B u + D w``, ``z = C x + H u`` (eqs 18-19)."""

    A: np.ndarray
    B: np.ndarray
    D: np.ndarray
    C: np.ndarray
    H: np.ndarray


def _eq23_plant():
    A = np.zeros((7, 7))
    A[0, 1] = A[1, 2] = A[3, 4] = 1.0
    A[2, [1, 4, 5]] = [-97.3, -153.0, 332.0]
    A[4, [2, 4, 6]] = [1.52, -3.27, -21.7]
    A[5, 5], A[6, 6] = -100.0, -25.0
    B = np.zeros((7, 2))
    B[5, 0], B[6, 1] = 100.0, 25.0
    D = np.zeros((7, 2))
    D[2, 0], D[4, 1] = 332.0, 20.69  # eq (23) sign; eq (22) prints -20.69, no norm depends on it
    C = np.zeros((9, 7))
    C[:7, :7] = np.diag([0.1, 0.2, 0.1, 0.1, 0.2, 5.0, 5.0])
    H = np.zeros((9, 2))
    H[7:, :] = 5.0 * np.eye(2)  # the paper prints 8 rows; rows 8 and 9 must be 5 I to match C
    return Plant(A=A, B=B, D=D, C=C, H=H)


@pytest.fixture(scope="session")
def eq23_plant():
    """The looper-tension plant of eq (23) with the weights C, H printed under it."""
    return _eq23_plant()


@pytest.fixture(scope="session")
def eq24_gain():
    """The paper's H-infinity state feedback K of eq (24)."""
    return np.array(
        [
            [-0.82, -0.02, -0.05, -1.21, 0.11, -0.78, 0.02],
            [-0.13, -0.03, 0.01, 0.08, 0.25, 0.01, -0.81],
        ]
    )


@pytest.fixture(scope="session")
def gamma_star_eq23():
    """Infimum of Lemma 1 for eq (23): 5 sqrt(2) (shared/paper-notes.md; paper prints 7.0729)."""
    return 5.0 * np.sqrt(2.0)
