"""The same sampled closed loop integrated by scipy's ``solve_ivp`` on the numpy reference right-hand side.

Used to verify the engine (tests) and as its peer in ``benchmarks/engine.py``. Nothing compiled takes
part: the plant is ``millsim.physics.mill.rhs`` under an adaptive solver at tight tolerance, and the
looper controllers are their numpy reference (``millsim.control.mill_controller``), sampled at the same
instants, with the engine's designs and settings. So a comparison with the engine checks the compiled
plant, its RK4 and the compiled controllers at once.
"""

import numpy as np
from scipy.integrate import solve_ivp

from millsim.control.mill_controller import MillController
from millsim.errors import MillsimError
from millsim.physics.mill import rhs
from millsim.sim.engine import Simulation


def reference_controller(sim: Simulation) -> MillController:
    """The numpy controllers of ``sim``'s loopers, reading its settings (``sim.bank``), from a fresh state.

    Refused once ``sim``'s own controllers have run: their state is kept in the kernel's form, which does
    not say what the numpy controllers' would be.
    """
    if sim.cs.any():
        raise MillsimError("reference_controller: the simulation's controllers have run; start from a fresh one")
    return MillController(sim.controllers, sim.bank)


def integrate_reference(
    sim: Simulation,
    dist: np.ndarray,
    *,
    controller: MillController | None = None,
    method: str = "DOP853",
    rtol: float = 1e-10,
    atol_scale: float = 1e-12,
) -> np.ndarray:
    """Advance ``sim``'s plant state and clock through ``dist`` with solve_ivp, its controllers sampled by
    ``controller`` (``reference_controller(sim)`` if not given; pass the same one to go on with a run).

    Returns the state at each period start. ``sim.cs``, the kernel's controller state, is not used.
    """
    controller = reference_controller(sim) if controller is None else controller
    lay = sim.layout
    atol = atol_scale * np.maximum(np.abs(sim.x), 1.0)
    states = np.empty((dist.shape[0], lay.n_states))
    for k, d in enumerate(dist):
        u = controller.step(sim.x, sim.period_s).u
        states[k] = sim.x
        t0 = sim.k * sim.period_s
        sol = solve_ivp(
            rhs, (t0, t0 + sim.period_s), sim.x, method=method, rtol=rtol, atol=atol, args=(u, d, sim.params)
        )
        sim.x[:] = sol.y[:, -1]
        sim.k += 1
    return states
