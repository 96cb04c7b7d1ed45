"""The looper controllers of one mill, sampled once per control period: the readable reference of the
compiled ones (``millsim.sim.control_kernel``, compared with this in tests/sim/test_kernel.py, and run
by the solve_ivp peer ``millsim.sim.reference``).

Looper ``j`` drives the ATR of looper ``j`` and the ASR of stand ``j`` (its upstream stand). Every
period, for every looper, downstream first:

1. the angle: measured, or dead-reckoned from the looper speed once the sensor is lost;
2. the augmented deviation state of eq (21) in the paper's units, ``x = [q, theta - theta_r, omega, p,
   sigma + bias - sigma_r, T_u - T_u*, V_R - V_R*]`` (deg*s, deg, deg/s, MPa*s, MPa, kN*m, cm/s), the
   tension as the (possibly biased) meter reads it, ``T_u*`` and ``V_R*`` the trim's feed-forward;
3. ``u0 = K x`` and, for a sliding design, ``u1`` of eqs (25)-(26) (``millsim.control.ismc``);
4. the torque reference ``T_u* + (u0 + u1)[0]``, clamped to the torque limits, and the speed correction
   ``(u0 + u1)[1]``, clamped to the speed-correction limit, applied relative to the stand's speed
   ``V_R* (1 + correction / V_R*)``; with the speed cascade, each stand's relative correction is passed
   on to every stand upstream of it;
5. ``u_nom`` for the next period: what reached the actuators, less ``u1`` itself;
6. the integrators: ``q += T (theta - theta_r)``, ``p += T (sigma + bias - sigma_r)``.

With a computation delay of ``d`` periods the command of step 4 (the torque less its feed-forward and the
relative speed correction, with the ``u_nom`` of step 5) waits in a queue, and the one computed ``d``
periods ago acts instead, on this period's feed-forward; the queue starts empty, i.e. at the trim. So
``u_nom`` is always what acted on the plant less its own ``u1``, as ``millsim.control.delay`` assumes.

The last stand has no looper downstream and runs at its feed-forward speed.
"""

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from millsim.control.base import LooperController
from millsim.control.ismc import SlidingSurface, sliding_term
from millsim.physics.mill import Layout
from millsim.units import PAPER_INPUT_SI_PER_UNIT, PAPER_STATE_SI_PER_UNIT


class ControllerSettings(Protocol):
    """What the controllers read every period besides their designs, SI, by looper unless said
    (``millsim.sim.tables.Bank`` is one; its values may change between periods, events do that)."""

    theta_ref: np.ndarray
    sigma_ref: np.ndarray
    torque_ff: np.ndarray
    speed_ff: np.ndarray  # by stand
    speed_corr_limit: np.ndarray
    torque_min: np.ndarray
    torque_max: np.ndarray
    angle_lost: np.ndarray  # 0 or 1
    sigma_bias: np.ndarray
    cascade: np.ndarray  # one entry, 0 or 1
    delay_periods: np.ndarray  # whole control periods, fixed for a run


@dataclass(frozen=True)
class ControlOutput:
    """One period's outputs: ``u`` the actuator references ``[T_u_ref (m), V_R_ref (n)]`` in SI; ``u0``,
    ``u1`` and ``s`` by looper, (m, 2), in the paper's units (kN*m, cm/s)."""

    u: np.ndarray
    u0: np.ndarray
    u1: np.ndarray
    s: np.ndarray


@dataclass(frozen=True)
class Command:
    """One looper's command: the torque reference less its feed-forward (N*m), the relative speed
    correction of its stand, and the ``u_nom`` (paper units) that acting it gives the ISMC."""

    torque_dev_nm: float
    speed_rel: float
    u_nom: np.ndarray


class MillController:
    """The looper controllers of one mill with their state (integrators, angle estimates, surfaces)."""

    def __init__(self, designs: Sequence[LooperController], settings: ControllerSettings):
        self.designs, self.settings = list(designs), settings
        m = len(self.designs)
        self.layout = Layout(m + 1)
        self.q, self.p, self.theta_est = np.zeros(m), np.zeros(m), np.zeros(m)
        self.u_nom = np.zeros((m, 2))
        self.surfaces = [SlidingSurface(d.A, d.B) for d in self.designs]
        trim = Command(0.0, 0.0, np.zeros(2))
        self.pending = [deque([trim] * int(d)) for d in settings.delay_periods]  # oldest last

    def step(self, x: np.ndarray, period_s: float) -> ControlOutput:
        """Sample every looper at the plant state ``x`` (``millsim.physics.mill.Layout``, SI), once."""
        lay, st = self.layout, self.settings
        m = lay.n_loopers
        u, u0, u1, s = np.empty(lay.n_inputs), np.zeros((m, 2)), np.zeros((m, 2)), np.zeros((m, 2))
        applied_downstream = 0.0  # the relative speed correction of the stand downstream, with the cascade
        for j in range(m - 1, -1, -1):
            xa = self._augmented_state(x, j)
            design = self.designs[j]
            u0[j] = design.K @ xa
            if design.sliding:
                s[j] = self.surfaces[j].sample(xa, self.u_nom[j], period_s)
                u1[j] = sliding_term(s[j], design.rho, design.epsilon)
            else:
                self.surfaces[j].stop()
            torque_si, correction_si = (u0[j] + u1[j]) * PAPER_INPUT_SI_PER_UNIT
            torque = np.clip(st.torque_ff[j] + torque_si, st.torque_min[j], st.torque_max[j])
            correction = np.clip(correction_si, -st.speed_corr_limit[j], st.speed_corr_limit[j])
            applied = correction / st.speed_ff[j] + (applied_downstream if st.cascade[0] else 0.0)
            applied_downstream = applied
            applied_si = np.array([torque - st.torque_ff[j], st.speed_ff[j] * applied])
            acting = self._acting(j, Command(applied_si[0], applied, applied_si / PAPER_INPUT_SI_PER_UNIT - u1[j]))
            u[lay.torque_ref][j] = st.torque_ff[j] + acting.torque_dev_nm
            u[lay.speed_ref][j] = st.speed_ff[j] * (1.0 + acting.speed_rel)
            self.u_nom[j] = acting.u_nom
            self.q[j] += period_s * xa[1]
            self.p[j] += period_s * xa[4]
            self.theta_est[j] += period_s * x[lay.omega][j]  # dead reckoning, for when the sensor is lost
        u[lay.speed_ref][m] = st.speed_ff[m]
        return ControlOutput(u, u0, u1, s)

    def _acting(self, j: int, computed: Command) -> Command:
        """The command that acts on looper ``j``'s actuators this period: ``computed``, or with a delay the
        one computed that many periods ago (``computed`` waits in its place)."""
        queue = self.pending[j]
        if not queue:
            return computed
        queue.appendleft(computed)
        return queue.pop()

    def _augmented_state(self, x: np.ndarray, j: int) -> np.ndarray:
        """Looper ``j``'s augmented state of eq (21) in the paper's units, after updating its angle estimate."""
        lay, st = self.layout, self.settings
        if not st.angle_lost[j]:
            self.theta_est[j] = x[lay.theta][j]
        deviation_si = np.array(
            [
                0.0,
                self.theta_est[j] - st.theta_ref[j],
                x[lay.omega][j],
                0.0,
                x[lay.sigma][j] + st.sigma_bias[j] - st.sigma_ref[j],
                x[lay.torque][j] - st.torque_ff[j],
                x[lay.speed][j] - st.speed_ff[j],
            ]
        )
        xa = deviation_si / PAPER_STATE_SI_PER_UNIT
        xa[0], xa[3] = self.q[j], self.p[j]  # the integrators are kept in paper units
        return xa
