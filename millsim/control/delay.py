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
   nominal input ``u_nom`` is what reached the looper's own actuators in the period that ends, less its own
   sliding part: with ``d = 0`` that is the kernel's "what reached the actuators less u1".

The same map serves one looper (:func:`sampled_loop`) and the coupled mill (:func:`sampled_plant_loop`): there
``x`` holds every looper's seven states, ``K`` is block-diagonal, each sliding looper has its own surface on its
own states and nominal model, and with the speed cascade a looper's actuators also receive the commands of the
loopers downstream (``CoupledModel.actuators``), which its ``u_nom`` then includes, as in the kernel.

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
    """The transition matrix of one control period of one looper's loop.

    Parameters and raises as :func:`spectral_radius_delayed`; returns a :class:`SampledLoop`.
    """
    n = len(model.states)
    surfaces = [_Surface.of(controller, range(n), range(controller.K.shape[0]), n)] if controller.sliding else []
    law = _Law(np.asarray(controller.K, float), surfaces, np.eye(controller.K.shape[0]))
    return _sampled(model, law, period_s, delay_periods)


def sampled_plant_loop(coupled, controllers, period_s=1e-3, delay_periods=1):
    """The transition matrix of one control period of the coupled mill under one controller per looper.

    Parameters
    ----------
    coupled : millsim.control.coupled.CoupledModel
        The mill's model in looper blocks (paper units), the speed cascade folded in or not.
    controllers : sequence of millsim.control.base.LooperController
        Looper ``j``'s controller acts on ``coupled.states_of(j)`` and drives ``coupled.inputs_of(j)``.
    period_s, delay_periods
        As in :func:`spectral_radius_delayed`.

    Returns
    -------
    SampledLoop
    """
    if len(controllers) != coupled.n_loopers:
        raise SynthesisError(f"controllers: {len(controllers)} given for {coupled.n_loopers} loopers")
    K = coupled.gain([c.K for c in controllers])
    surfaces = [
        _Surface.of(c, coupled.states_of(j), coupled.inputs_of(j), K.shape[1])
        for j, c in enumerate(controllers)
        if c.sliding
    ]
    return _sampled(coupled.model, _Law(K, surfaces, coupled.actuators), period_s, delay_periods)


def _sampled(model, law, period_s, delay_periods):
    """Build :class:`_LoopStep`, apply it to unit vectors, and measure the spectral radius."""
    if not period_s > 0.0:
        raise SynthesisError(f"period_s = {period_s}, must be > 0")
    if int(delay_periods) != delay_periods or delay_periods < 0:
        raise SynthesisError(f"delay_periods = {delay_periods}, must be a whole number >= 0")
    step = _LoopStep(model, law, float(period_s), int(delay_periods))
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


@dataclass(frozen=True)
class _Surface:
    """One sliding looper's surface, eqs (25)-(26), embedded in the loop's state and commands."""

    channels: list[int]  # the commands u1 adds to
    G: np.ndarray  # B+ on the looper's states, zero elsewhere (len(channels), n)
    GA: np.ndarray  # G A of its nominal model, embedded as G
    GB: np.ndarray  # G B of its nominal model (len(channels), len(channels))
    gain: float  # rho / epsilon: the slope of u1 = -rho s / (|s| + epsilon) at s = 0

    @classmethod
    def of(cls, controller, states, channels, n_states):
        """Looper ``controller``'s surface on ``states`` of an ``n_states`` loop, adding to ``channels``."""
        G = np.linalg.pinv(controller.B)
        embedded = np.zeros((2, len(channels), n_states))
        embedded[0][:, list(states)], embedded[1][:, list(states)] = G, G @ controller.A
        return cls(list(channels), embedded[0], embedded[1], G @ controller.B, controller.rho / controller.epsilon)


@dataclass(frozen=True)
class _Law:
    """The sampled feedback: ``u0 = K x`` on the whole augmented state, the sliding surfaces, and what each
    command's own actuators receive from all the commands (``actuators``, the identity without a cascade)."""

    K: np.ndarray
    surfaces: list[_Surface]
    actuators: np.ndarray


class _LoopStep:
    """One control period of the linearised loop, as a linear function of the packed state ``z``.

    ``z = [plant, integrators, u_{k-1} .. u_{k-d} (commands), then for the sliding channels only:
    nu_{k-1} .. nu_{k-1-d} (what their own actuators got from each command, less its sliding part), r_{k-1},
    G A x_{k-1}]``.
    """

    def __init__(self, model, law, period_s, delay):
        names = list(model.states)
        self.state_names = names
        self.K, self.T, self.d = law.K, period_s, delay
        self.m, self.n = self.K.shape
        self.actuators = law.actuators
        self.channels = [c for surface in law.surfaces for c in surface.channels]
        self.sliding = bool(self.channels)
        reads = np.abs(self.K).sum(axis=0)
        if self.sliding:
            self.G = np.vstack([surface.G for surface in law.surfaces])
            self.GA = np.vstack([surface.GA for surface in law.surfaces])
            self.GB = scipy.linalg.block_diag(*(surface.GB for surface in law.surfaces))
            self.gain = np.concatenate([np.full(len(surface.channels), surface.gain) for surface in law.surfaces])
            reads = reads + np.abs(self.G).sum(axis=0) + np.abs(self.GA).sum(axis=0)
        # an integrator the controller never reads is outside the loop (pid-angle-only has no tension
        # integral): its eigenvalue 1 is no loop mode, so it is left out
        pairs = [(names.index(q), names.index(y)) for q, y in _integrator_pairs(names) if reads[names.index(q)] > 0.0]
        self.integrators, self.measured = [q for q, _ in pairs], [y for _, y in pairs]
        every_integrator = [names.index(q) for q, _ in _integrator_pairs(names)]
        self.plant = [i for i in range(len(names)) if i not in every_integrator]
        if np.any(model.A[np.ix_(self.plant, every_integrator)]):
            raise SynthesisError("model: the plant depends on the controller integrators q, p; expected eq (21)")
        self.Ad, self.Bd = zero_order_hold(model.A[np.ix_(self.plant, self.plant)], model.B[self.plant], period_s)
        self.layout = self._layout()
        self.size = sum(width for _, width in self.layout)

    def _layout(self):
        blocks = [("plant", len(self.plant)), ("integrators", len(self.integrators)), ("commands", self.m * self.d)]
        if self.sliding:
            ms = len(self.channels)
            blocks += [("nominal", ms * (self.d + 1)), ("surface", ms), ("GAx_prev", ms)]
        return blocks

    def names(self):
        out = [self.state_names[i] for i in self.plant] + [self.state_names[i] for i in self.integrators]
        out += [f"u{c}[k-{j + 1}]" for j in range(self.d) for c in range(self.m)]
        if self.sliding:
            out += [f"nu{c}[k-{j + 1}]" for j in range(self.d + 1) for c in self.channels]
            out += [f"r{c}[k-1]" for c in self.channels] + [f"GAx{c}[k-1]" for c in self.channels]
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
        u1 = np.zeros(self.m)
        if self.sliding:
            nominal = s["nominal"].reshape(self.d + 1, len(self.channels))  # nu_{k-1} .. nu_{k-1-d}
            gax = self.GA @ x
            r = s["surface"] + self.T * (0.5 * (s["GAx_prev"] + gax) + self.GB @ nominal[-1])
            u1[self.channels] = -self.gain * (self.G @ x - r)
        u = self.K @ x + u1
        commands = np.concatenate([u, s["commands"]]).reshape(self.d + 1, self.m)  # u_k .. u_{k-d}
        plant_next = self.Ad @ s["plant"] + self.Bd @ commands[-1]
        integrators_next = s["integrators"] + self.T * x[self.measured]
        out = [plant_next, integrators_next, commands[:-1].ravel()]
        if self.sliding:
            nu = (self.actuators @ u - u1)[self.channels]
            out += [np.concatenate([nu, nominal[:-1].ravel()]), r, gax]
        return np.concatenate(out)


def _integrator_pairs(names):
    """``(integrator, measured)`` name pairs of eq (7): ``q`` integrates ``theta``, ``p`` integrates ``sigma``,
    with the looper's suffix in a coupled model (``q_3`` integrates ``theta_3``)."""
    pairs = []
    for name in names:
        for integrator, measured in INTEGRATED.items():
            if name == integrator or name.startswith(integrator + "_"):
                pairs.append((name, measured + name[len(integrator) :]))
    return pairs
