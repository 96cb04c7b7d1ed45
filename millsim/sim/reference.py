"""The same sampled closed loop integrated by scipy's ``solve_ivp`` on the numpy reference right-hand side.

Used to verify the engine (tests) and as its peer in ``benchmarks/engine.py``. The controllers are the
engine's own (``kernel.control_step``), sampled at the same instants; only the plant integration
between samples differs: an adaptive solver at tight tolerance on ``millsim.physics.mill.rhs``.
"""

import numpy as np
from scipy.integrate import solve_ivp

from millsim.physics.mill import rhs
from millsim.sim import kernel
from millsim.sim.engine import Simulation


def integrate_reference(
    sim: Simulation, dist: np.ndarray, *, method: str = "DOP853", rtol: float = 1e-10, atol_scale: float = 1e-12
) -> np.ndarray:
    """Advance ``sim`` (state, controller state) through ``dist`` with solve_ivp.

    Returns the state at each period start.
    """
    lay = sim.layout
    m = lay.n_loopers
    u = np.empty(lay.n_inputs)
    u0, u1, s = np.empty((m, 2)), np.empty((m, 2)), np.empty((m, 2))
    atol = atol_scale * np.maximum(np.abs(sim.x), 1.0)
    states = np.empty((dist.shape[0], lay.n_states))
    for k, d in enumerate(dist):
        kernel.control_step(sim.x, sim.cs, sim.bank, sim.period_s, u, u0, u1, s)
        states[k] = sim.x
        t0 = sim.k * sim.period_s
        sol = solve_ivp(
            rhs, (t0, t0 + sim.period_s), sim.x, method=method, rtol=rtol, atol=atol, args=(u.copy(), d, sim.params)
        )
        sim.x[:] = sol.y[:, -1]
        sim.k += 1
    return states
