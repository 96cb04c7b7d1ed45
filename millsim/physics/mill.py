"""The coupled finishing-train plant: the nonlinear model (5) of the paper for every looper at once.

State ``x`` (SI): ``[theta (m), omega (m), sigma (m), T_u (m), V_R (n)]`` for ``m = n - 1`` loopers and
``n`` stands. Input ``u``: ``[T_u_ref (m), V_R_ref (n)]``. Disturbance ``d``: ``[w_omega (m), w_xi (m),
e_t (m), e_v (n), delta_h (n), delta_K (n)]``; the last two are additive changes of the exit gauge
(AGC, roll eccentricity) and of the deformation resistance (skid marks).

Tension sigma_j enters the forward slip of stand j (front tension) and of stand j+1 (back tension),
so every tension rate depends on its neighbours. With one looper and two stands this is exactly the
paper's single-looper model, the neighbour tensions being the boundary tensions.

This is the readable reference right-hand side; ``millsim.sim.plant_kernel`` is tested against it.
"""

from dataclasses import dataclass

import numpy as np

from millsim.params import MillParams
from millsim.physics import looper, slip


@dataclass(frozen=True)
class Layout:
    """Index slices of the state, input and disturbance vectors for a mill of ``n_stands``."""

    n_stands: int

    @property
    def n_loopers(self) -> int:
        return self.n_stands - 1

    def _block(self, k: int, size: int) -> slice:
        m = self.n_loopers
        return slice(k * m, k * m + size)

    @property
    def theta(self) -> slice:
        return self._block(0, self.n_loopers)

    @property
    def omega(self) -> slice:
        return self._block(1, self.n_loopers)

    @property
    def sigma(self) -> slice:
        return self._block(2, self.n_loopers)

    @property
    def torque(self) -> slice:
        return self._block(3, self.n_loopers)

    @property
    def speed(self) -> slice:
        return slice(4 * self.n_loopers, 4 * self.n_loopers + self.n_stands)

    @property
    def n_states(self) -> int:
        return 4 * self.n_loopers + self.n_stands

    @property
    def torque_ref(self) -> slice:
        return slice(0, self.n_loopers)

    @property
    def speed_ref(self) -> slice:
        return slice(self.n_loopers, self.n_loopers + self.n_stands)

    @property
    def n_inputs(self) -> int:
        return self.n_loopers + self.n_stands

    @property
    def w_omega(self) -> slice:
        return self._block(0, self.n_loopers)

    @property
    def w_xi(self) -> slice:
        return self._block(1, self.n_loopers)

    @property
    def e_t(self) -> slice:
        return self._block(2, self.n_loopers)

    @property
    def e_v(self) -> slice:
        return slice(3 * self.n_loopers, 3 * self.n_loopers + self.n_stands)

    @property
    def delta_h(self) -> slice:
        start = 3 * self.n_loopers + self.n_stands
        return slice(start, start + self.n_stands)

    @property
    def delta_k(self) -> slice:
        start = 3 * self.n_loopers + 2 * self.n_stands
        return slice(start, start + self.n_stands)

    @property
    def n_disturbances(self) -> int:
        return 3 * self.n_loopers + 3 * self.n_stands

    def state_names(self, looper_numbers, stand_names) -> list[str]:
        names = [f"{q}_{k}" for q in ("theta", "omega", "sigma", "T_u") for k in looper_numbers]
        return names + [f"V_R_{s}" for s in stand_names]


def layout_of(p: MillParams) -> Layout:
    return Layout(p.n_stands)


def gauges_m(p: MillParams, delta_h):
    """Entry and exit gauge of every stand with the AGC/eccentricity offsets applied."""
    exit_m = p.stands.exit_thickness_m + delta_h
    entry_m = np.concatenate(([p.strip.entry_thickness_m], exit_m[:-1]))
    return entry_m, exit_m


def stand_slips(sigma_pa, p: MillParams, delta_h, delta_k):
    """Forward slip of every stand and backward slip of every stand, given the interstand tensions."""
    entry_m, exit_m = gauges_m(p, delta_h)
    tensions = np.concatenate(([p.entry_tension_pa], sigma_pa, [p.exit_tension_pa]))
    s_f = slip.forward_slip(
        entry_m,
        exit_m,
        p.stands.work_roll_radius_m,
        p.stands.deformation_resistance_pa + delta_k,
        tensions[1:],
        tensions[:-1],
    )
    return s_f, slip.backward_slip(entry_m, exit_m, s_f)


def rhs(t, x, u, d, p: MillParams):
    """dx/dt of the coupled mill, eqs (1)-(5) for every looper; ``t`` is unused (d carries time)."""
    lay = layout_of(p)
    lp = p.loopers
    theta, omega, sigma, torque, speed = (x[lay.theta], x[lay.omega], x[lay.sigma], x[lay.torque], x[lay.speed])
    delta_h = d[lay.delta_h]
    s_f, s_b = stand_slips(sigma, p, delta_h, d[lay.delta_k])
    _, exit_m = gauges_m(p, delta_h)
    thickness = exit_m[:-1]  # the strip between stands j and j+1 has the exit gauge of stand j
    load = looper.load_torque_nm(theta, sigma, thickness, p.strip.width_m, p.strip.density_kg_m3, p.gravity_m_s2, lp)
    mass_flow_gap = (1.0 + s_f[:-1]) * speed[:-1] - (1.0 - s_b[1:]) * speed[1:] + d[lay.w_xi]
    stiffness = p.strip.youngs_modulus_pa / lp.span_m
    return np.concatenate(
        (
            omega,
            (torque - load + d[lay.w_omega]) / lp.inertia_kg_m2,
            stiffness * (looper.length_gradient_m(theta, lp) * omega - mass_flow_gap),
            (u[lay.torque_ref] + d[lay.e_t] - torque) / lp.atr_time_constant_s,
            (u[lay.speed_ref] + d[lay.e_v] - speed) / p.stands.asr_time_constant_s,
        )
    )
