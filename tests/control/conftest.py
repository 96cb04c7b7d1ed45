"""Reference data of the paper's H-infinity design, section 4.2.1 (eqs 23-24), in paper units.

State ``[q, theta, omega, p, sigma, T_u, V_R]`` in deg*s, deg, deg/s, MPa*s, MPa, kN*m, cm/s;
input ``[T_u_ref, V_R_ref]`` in kN*m and cm/s; disturbance ``[w_omega, w_xi]`` in kN*m and cm/s.
"""

from dataclasses import dataclass

import numpy as np
import pytest

from millsim import paper


@dataclass(frozen=True)
class Plant:
    """``x' = A x + B u + D w``, ``z = C x + H u`` (eqs 18-19)."""

    A: np.ndarray
    B: np.ndarray
    D: np.ndarray
    C: np.ndarray
    H: np.ndarray


def _eq23_plant():
    return Plant(*paper.eq23_plant())


@pytest.fixture(scope="session")
def eq23_plant():
    """The looper-tension plant of eq (23) with the weights C, H printed under it."""
    return _eq23_plant()


@pytest.fixture(scope="session")
def eq24_gain():
    """The paper's H-infinity state feedback K of eq (24)."""
    return paper.EQ24_K


@pytest.fixture(scope="session")
def gamma_star_eq23():
    """Infimum of Lemma 1 for eq (23): 5 sqrt(2) (shared/paper-notes.md; paper prints 7.0729)."""
    return 5.0 * np.sqrt(2.0)
