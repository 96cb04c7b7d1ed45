"""The coupled linear mill as its looper controllers see it: one block of states and commands per looper.

Looper ``n`` (index ``j``) reads the seven states of eq (21), ``[q, theta, omega, p, sigma, T_u, V_R]``, its
``V_R`` being the speed of its upstream stand ``j``, and commands ``[T_u_ref, V_R_ref]``, all in the paper's
units exactly as :func:`millsim.physics.linearize.looper_model` has them; the master stand's speed comes
last and no controller reads it. So a controller designed here is a controller of the same units as an
isolated one and the kernel runs it unchanged. Off the diagonal blocks is the coupling: tension ``sigma_j``
depends on the speed of stand ``j + 1``, which looper ``j + 1`` commands, and on the neighbours' tensions.

With the speed cascade (``millsim.control.mill_controller``, step 4), looper ``k``'s speed command also
moves every stand upstream of its own, stand ``i`` by ``V_i* / V_k*`` of it; the model's ``B`` includes that,
so the designed loop is the simulated one.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from millsim.params import MillParams
from millsim.physics.linearize import LinearModel, mill_model
from millsim.physics.trim import OperatingPoint
from millsim.units import PAPER_DISTURBANCE_NAMES, PAPER_INPUT_NAMES, PAPER_STATE_NAMES, PAPER_STATE_UNITS

LOOPER_STATES = len(PAPER_STATE_NAMES)
LOOPER_INPUTS = len(PAPER_INPUT_NAMES)
LOOPER_DISTURBANCES = len(PAPER_DISTURBANCE_NAMES)


@dataclass(frozen=True)
class CoupledModel:
    """The whole mill's linear model in looper blocks (paper units), with the commands the loopers give.

    Attributes
    ----------
    model : millsim.physics.linearize.LinearModel
        States ``[x_1 (7), ..., x_m (7), V_R of the master stand]``, inputs ``[T_u_ref_n, V_R_ref_n]`` and
        disturbances ``[w_omega_n, w_xi_n]`` for each looper ``n`` in turn.
    looper_numbers : tuple of int
        The loopers, in block order.
    speed_cascade : bool
        Whether a speed command moves the stands upstream too (folded into ``model.B``).
    actuators : numpy.ndarray
        ``(2m, 2m)``: what each looper's own ATR and ASR references receive from all the commands, in the
        commands' order; the identity without the cascade.
    """

    model: LinearModel
    looper_numbers: tuple[int, ...]
    speed_cascade: bool
    actuators: np.ndarray

    @property
    def n_loopers(self) -> int:
        return len(self.looper_numbers)

    def states_of(self, j: int) -> list[int]:
        """Indices of looper ``j``'s (0-based) seven states."""
        return list(range(LOOPER_STATES * j, LOOPER_STATES * (j + 1)))

    def inputs_of(self, j: int) -> list[int]:
        """Indices of looper ``j``'s two commands."""
        return list(range(LOOPER_INPUTS * j, LOOPER_INPUTS * (j + 1)))

    def disturbances_of(self, j: int) -> list[int]:
        return list(range(LOOPER_DISTURBANCES * j, LOOPER_DISTURBANCES * (j + 1)))

    def looper_block(self, j: int) -> LinearModel:
        """Looper ``j``'s diagonal block: the paper's 7-state model with its neighbours held still, which is
        the isolated segment's :func:`~millsim.physics.linearize.looper_model` at the same trim."""
        s, u, w = self.states_of(j), self.inputs_of(j), self.disturbances_of(j)
        m = self.model
        return LinearModel(
            list(PAPER_STATE_NAMES),
            list(PAPER_INPUT_NAMES),
            list(PAPER_DISTURBANCE_NAMES),
            dict(PAPER_STATE_UNITS),
            m.A[np.ix_(s, s)],
            m.B[np.ix_(s, u)],
            m.D[np.ix_(s, w)],
        )

    def gain(self, blocks: Sequence[np.ndarray]) -> np.ndarray:
        """The coupled gain ``K`` (2m, n) of one (2, 7) block per looper: zero off the diagonal blocks."""
        K = np.zeros((LOOPER_INPUTS * self.n_loopers, self.model.A.shape[0]))
        for j, block in enumerate(blocks):
            K[np.ix_(self.inputs_of(j), self.states_of(j))] = block
        return K

    def weights(self, C: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The paper's ``z = C x + H u`` of eq (19) for every looper, stacked: ``(C, H)`` of the coupled model."""
        C, H = np.asarray(C, float), np.asarray(H, float)
        rows = C.shape[0]
        C_all = np.zeros((rows * self.n_loopers, self.model.A.shape[0]))
        H_all = np.zeros((rows * self.n_loopers, self.model.B.shape[1]))
        for j in range(self.n_loopers):
            C_all[np.ix_(range(rows * j, rows * (j + 1)), self.states_of(j))] = C
            H_all[np.ix_(range(rows * j, rows * (j + 1)), self.inputs_of(j))] = H
        return C_all, H_all


def coupled_model(p: MillParams, op: OperatingPoint, speed_cascade: bool = False) -> CoupledModel:
    """The coupled model of mill ``p`` at ``op`` (its trim), in looper blocks, with or without the speed cascade."""
    mill = mill_model(p, op.x, op.u)
    order = [mill.states.index(name) for name in _block_states(p)]
    disturbances = [mill.disturbances.index(f"{w}_{n}") for n in p.looper_numbers for w in PAPER_DISTURBANCE_NAMES]
    commands = _command_map(p, op, speed_cascade)
    m = p.n_loopers
    own = [row for j in range(m) for row in (j, m + j)]  # looper j's ATR, then its upstream stand's ASR
    model = LinearModel(
        [mill.states[i] for i in order],
        [f"{u}_{n}" for n in p.looper_numbers for u in PAPER_INPUT_NAMES],
        [mill.disturbances[i] for i in disturbances],
        {mill.states[i]: mill.units[mill.states[i]] for i in order},
        mill.A[np.ix_(order, order)],
        mill.B[order] @ commands,
        mill.D[np.ix_(order, disturbances)],
    )
    return CoupledModel(model, tuple(p.looper_numbers), speed_cascade, commands[own])


def _block_states(p: MillParams) -> list[str]:
    names = []
    for j, n in enumerate(p.looper_numbers):
        names += [f"{s}_{n}" for s in PAPER_STATE_NAMES[:-1]] + [f"V_R_{p.stands.names[j]}"]
    return names + [f"V_R_{p.stands.names[-1]}"]


def _command_map(p: MillParams, op: OperatingPoint, speed_cascade: bool) -> np.ndarray:
    """``(n_mill_inputs, 2m)``: the mill's inputs ``[T_u_ref (m), V_R_ref (n)]`` (paper units) moved by one unit
    of each looper command. Looper ``k``'s speed command is a relative correction of its stand ``k``; with the
    cascade, stand ``i <= k`` takes the same relative correction, ``V_i* / V_k*`` of it in cm/s."""
    m, n = p.n_loopers, p.n_stands
    speeds = op.roll_speed_m_s
    M = np.zeros((m + n, LOOPER_INPUTS * m))
    for k in range(m):
        M[k, LOOPER_INPUTS * k] = 1.0
        for i in range(k + 1) if speed_cascade else (k,):
            M[m + i, LOOPER_INPUTS * k + 1] = speeds[i] / speeds[k]
    return M


@dataclass(frozen=True)
class HeldSteadyState:
    """The equilibrium under constant disturbances with every looper's angle and tension at its reference.

    Attributes
    ----------
    x, u : numpy.ndarray
        Deviations of the states and the commands (paper units); ``q`` and ``p``, which depend on the
        controller's integral gains, are zero.
    """

    x: np.ndarray
    u: np.ndarray


def held_steady_state(coupled: CoupledModel, w: np.ndarray) -> HeldSteadyState:
    """Where integral action on every ``theta`` and ``sigma`` takes the mill under the constant disturbance ``w``
    (``coupled.model.disturbances``), whatever the controller: ``omega = 0``, and the torques, stand speeds and
    commands that balance every looper's load and every gap's mass flow. A gap's mass-flow disturbance needs its
    upstream stand to move, which moves the gap before, so the speeds of the first stands carry the disturbances
    of all the gaps downstream."""
    m = coupled.model
    names = m.states
    held = {f"{s}_{n}" for n in coupled.looper_numbers for s in ("q", "theta", "omega", "p", "sigma")}
    free = [i for i, name in enumerate(names) if name not in held]
    rows = [i for i, name in enumerate(names) if not name.startswith(("q_", "theta_", "p_"))]  # q, theta, p: 0 = 0
    unknowns = np.hstack([m.A[np.ix_(rows, free)], m.B[rows]])
    y = np.linalg.solve(unknowns, -m.D[rows] @ np.asarray(w, float))
    x = np.zeros(len(names))
    x[free] = y[: len(free)]
    return HeldSteadyState(x, y[len(free) :])


def steady_state_index(coupled: CoupledModel, w_mean: np.ndarray, w_rms: np.ndarray, C, H) -> np.ndarray:
    """Per looper, the part of Figure 7's index ``sqrt(int |z_j|^2 / int |w_j|^2)`` that no controller holding
    every ``theta`` and ``sigma`` at its reference can avoid, for disturbances of mean ``w_mean`` (by
    disturbance, ``coupled.model.disturbances``) and per-looper rms ``w_rms``.

    The mean of ``|z_j|^2`` is at least the square of the mean of ``z_j`` (Jensen), and once the loop has settled
    the mean of ``z_j`` is the held steady state's (:func:`held_steady_state`), less its ``q`` and ``p`` rows,
    which depend on the controller: so the index is at least ``|z_j (steady state)| / w_rms_j``, up to the
    transients of the window.
    """
    held = held_steady_state(coupled, w_mean)
    C_all, H_all = coupled.weights(C, H)
    z = C_all @ held.x + H_all @ held.u
    rows = np.asarray(C).shape[0]
    return np.array([np.linalg.norm(z[rows * j : rows * (j + 1)]) / w_rms[j] for j in range(coupled.n_loopers)])
