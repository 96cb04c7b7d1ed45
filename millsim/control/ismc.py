"""Integral sliding-mode control (eqs 10-17 and 25-26), sampled at the control period.

The control is ``u = u0 + u1``: ``u0`` the nominal (here H-infinity) state feedback, ``u1`` the sliding
term that rejects matched disturbances. The integral sliding surface of eq (25),

    s = G [x - x(t0) - int_{t0}^{t} (A x + B u_nom) dtau],   G = B+,   s(t0) = 0,

stays at zero while the plant behaves like its nominal model under ``u_nom``; eq (26) pushes it back,
``u1 = -rho s / (|s| + eps)``, the boundary layer ``eps`` smoothing the switching. Sampled, the integral
of ``A x`` is taken by the trapezoidal rule over each period and that of ``B u_nom`` with ``u_nom`` held,
as it was applied (zero-order hold). ``u_nom`` is whatever reached the actuators less ``u1`` itself
(``millsim.control.mill_controller``), so clamps and the speed cascade are not mistaken for matched
disturbances. By eq (17) the response to unmatched disturbances stays the nominal controller's.

This is the readable reference; the compiled kernel (``millsim.sim.control_kernel``) keeps only ``G``
times the integral, which is all the surface needs.
"""

from dataclasses import dataclass, field

import numpy as np


def sliding_term(s: np.ndarray, rho: float, epsilon: float) -> np.ndarray:
    """u1 of eq (26): ``-rho s / (|s| + epsilon)``.

    >>> sliding_term(np.array([3.0, 4.0]), rho=1.2, epsilon=0.0).tolist()
    [-0.72, -0.96]
    """
    return -rho * s / (np.linalg.norm(s) + epsilon)


@dataclass
class SlidingSurface:
    """The integral sliding surface of eq (25) for a nominal model ``x' = A x + B u``, sampled.

    ``sample`` is called once a control period while sliding; ``stop`` ends it, and the next ``sample``
    starts a new surface at ``s = 0``.
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray = field(init=False)
    started: bool = False
    r: np.ndarray = field(init=False)  # x(t0) + int (A x + B u_nom): the state the nominal model predicts
    x_prev: np.ndarray = field(init=False)  # x at the last sample, for the trapezoidal rule

    def __post_init__(self) -> None:
        self.G = np.linalg.pinv(self.B)
        self.r, self.x_prev = np.zeros(self.A.shape[0]), np.zeros(self.A.shape[0])

    def sample(self, x: np.ndarray, u_nom: np.ndarray, period_s: float) -> np.ndarray:
        """s at this sample, given the state ``x`` and the nominal input ``u_nom`` held over the last period."""
        if self.started:
            self.r = self.r + period_s * (self.A @ (0.5 * (self.x_prev + x)) + self.B @ u_nom)
        else:
            self.r, self.started = x.copy(), True  # s(t0) = 0
        self.x_prev = x.copy()
        return self.G @ (x - self.r)

    def stop(self) -> None:
        self.started = False
