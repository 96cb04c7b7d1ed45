"""The sampled looper loop with computation delay, linearised: is it stable?

The engine samples each looper controller at the control period ``T`` and holds its command (zero-order
hold). This module builds the linear map of one period of that loop around the operating point and
returns its spectral radius; the loop is stable when it is below 1. It follows the kernel's order of
operations (``control`` in :mod:`millsim.sim.control_kernel`, and its numpy twin
:mod:`millsim.control.mill_controller`):

1. the augmented state ``x_k = [q, theta, omega, p, sigma, T_u, V_R]`` is sampled; the integrators
   ``q`` and ``p`` are the controller's own, advanced by forward Euler after the output,
   ``q_{k+1} = q_k + T theta_k``;
2. the command ``u_k = K x_k + u1_k`` is computed and acts on the plant from period ``k + d``;
3. for sliding designs, the ISMC term of eqs (25)-(26) linearised at ``s = 0``, its highest-gain point:
   ``u1 = -(rho / epsilon) s`` with ``s_k = G x_k - r_k`` and the surface integral
   ``r_k = r_{k-1} + T [ (G A x_{k-1} + G A x_k) / 2 + G B u_nom ]`` (trapezoidal, as the kernel). The
   nominal input ``u_nom`` is what acted on the plant in the period that ends, less its sliding part
   (``K x_{k-1-d}``): with ``d = 0`` that is the kernel's "what reached the actuators less u1".

The physical states follow the exact zero-order-hold discretisation of the continuous model.
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from millsim.errors import SynthesisError

# which controller integrator integrates which measured deviation (eq 7)
INTEGRATED = {"q": "theta", "p": "sigma"}


@dataclass(frozen=True)
class SampledLoop:
    """One period of the sampled, delayed closed loop, ``z_{k+1} = Phi z_k``.

    Attributes
    ----------
    Phi : numpy.ndarray
        The transition matrix, square.
    states : list of str
        What each entry of ``z`` is: plant states, controller integrators, delayed commands, ISMC states.
    period_s, delay_periods : float, int
        The control period and the computation delay in periods.
    spectral_radius : float
        Largest modulus of the eigenvalues of ``Phi``.
    """

    Phi: np.ndarray
    states: list[str]
    period_s: float
    delay_periods: int
    spectral_radius: float


def spectral_radius_delayed(model, controller, period_s=1e-3, delay_periods=1):
    """Spectral radius of the sampled loop with ``delay_periods`` of computation delay (< 1: stable).

    Parameters
    ----------
    model : millsim.physics.linearize.LinearModel
        The 7-state looper model of eq (21) in the paper's units (time in s).
    controller : millsim.control.base.LooperController
        The designed controller: ``K``, and for sliding designs ``rho``, ``epsilon`` and the nominal
        model ``A``, ``B`` its surface integrates.
    period_s : float
        Control period in s.
    delay_periods : int
        Periods between the sample a command is computed from and the first period it acts in.

    Returns
    -------
    float
        Largest eigenvalue modulus of :func:`sampled_loop`'s transition matrix.
    """
    return sampled_loop(model, controller, period_s, delay_periods).spectral_radius


def sampled_loop(model, controller, period_s=1e-3, delay_periods=1):
    """The transition matrix of one control period, built by applying :class:`_LoopStep` to unit vectors.

    Parameters and raises as :func:`spectral_radius_delayed`; returns a :class:`SampledLoop`.
    """
    if not period_s > 0.0:
        raise SynthesisError(f"period_s = {period_s}, must be > 0")
    if int(delay_periods) != delay_periods or delay_periods < 0:
        raise SynthesisError(f"delay_periods = {delay_periods}, must be a whole number >= 0")
    step = _LoopStep(model, controller, float(period_s), int(delay_periods))
    Phi = np.column_stack([step(e) for e in np.eye(step.size)])
    radius = float(np.max(np.abs(np.linalg.eigvals(Phi))))
    return SampledLoop(Phi, step.names(), float(period_s), int(delay_periods), radius)


def zero_order_hold(A, B, period_s):
    """``(Ad, Bd)`` of ``x' = A x + B u`` with ``u`` held over ``period_s`` (exact, by one matrix exponential)."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    phi = scipy.linalg.expm(block * period_s)
    return phi[:n, :n], phi[:n, n:]


class _LoopStep:
    """One control period of the linearised loop, as a linear function of the packed state ``z``.

    ``z = [plant (5), q, p, u_{k-1} .. u_{k-d} (commands, 2 each), K x_{k-1} .. K x_{k-1-d} (nominal parts,
    sliding only), r_{k-1}, G A x_{k-1} (sliding only)]``.
    """

    def __init__(self, model, controller, period_s, delay):
        names = list(model.states)
        self.state_names = names
        self.K, self.T, self.d = np.asarray(controller.K, float), period_s, delay
        self.m, self.n = self.K.shape
        self.sliding = bool(controller.sliding)
        reads = np.abs(self.K).sum(axis=0)
        if self.sliding:
            self.G = np.linalg.pinv(controller.B)
            self.GA, self.GB = self.G @ controller.A, self.G @ controller.B
            self.gain = controller.rho / controller.epsilon
            reads = reads + np.abs(self.G).sum(axis=0) + np.abs(self.GA).sum(axis=0)
        # an integrator the controller never reads is outside the loop (pid-angle-only has no tension
        # integral): its eigenvalue 1 is no loop mode, so it is left out
        pairs = [(names.index(q), names.index(y)) for q, y in INTEGRATED.items() if reads[names.index(q)] > 0.0]
        self.integrators, self.measured = [q for q, _ in pairs], [y for _, y in pairs]
        self.plant = [i for i in range(len(names)) if names[i] not in INTEGRATED]
        if np.any(model.A[np.ix_(self.plant, [names.index(q) for q in INTEGRATED])]):
            raise SynthesisError("model: the plant depends on the controller integrators q, p; expected eq (21)")
        self.Ad, self.Bd = zero_order_hold(model.A[np.ix_(self.plant, self.plant)], model.B[self.plant], period_s)
        self.layout = self._layout()
        self.size = sum(width for _, width in self.layout)

    def _layout(self):
        blocks = [("plant", len(self.plant)), ("integrators", len(self.integrators)), ("commands", self.m * self.d)]
        if self.sliding:
            blocks += [("nominal", self.m * (self.d + 1)), ("surface", self.m), ("GAx_prev", self.m)]
        return blocks

    def names(self):
        out = [self.state_names[i] for i in self.plant] + [self.state_names[i] for i in self.integrators]
        out += [f"u{c}[k-{j + 1}]" for j in range(self.d) for c in range(self.m)]
        if self.sliding:
            out += [f"Kx{c}[k-{j + 1}]" for j in range(self.d + 1) for c in range(self.m)]
            out += [f"r{c}[k-1]" for c in range(self.m)] + [f"GAx{c}[k-1]" for c in range(self.m)]
        return out

    def _split(self, z):
        parts, at = {}, 0
        for name, width in self.layout:
            parts[name] = z[at : at + width]
            at += width
        return parts

    def __call__(self, z):
        s = self._split(z)
        x = np.zeros(self.n)
        x[self.plant], x[self.integrators] = s["plant"], s["integrators"]
        u0 = self.K @ x
        u1 = np.zeros(self.m)
        if self.sliding:
            nominal = s["nominal"].reshape(self.d + 1, self.m)  # K x_{k-1} .. K x_{k-1-d}
            gax = self.GA @ x
            r = s["surface"] + self.T * (0.5 * (s["GAx_prev"] + gax) + self.GB @ nominal[-1])
            u1 = -self.gain * (self.G @ x - r)
        commands = np.concatenate([u0 + u1, s["commands"]]).reshape(self.d + 1, self.m)  # u_k .. u_{k-d}
        plant_next = self.Ad @ s["plant"] + self.Bd @ commands[-1]
        integrators_next = s["integrators"] + self.T * x[self.measured]
        out = [plant_next, integrators_next, commands[:-1].ravel()]
        if self.sliding:
            out += [np.concatenate([u0, nominal[:-1].ravel()]), r, gax]
        return np.concatenate(out)
