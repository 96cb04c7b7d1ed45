"""The cost :func:`millsim.control.pid.tune_pid` minimises: constraint violation, Ms and ITAE of one gain set.

A tuning evaluates it about 1300 times, so the figures that dominate it are compiled
(:mod:`millsim.control.lti_kernel`, twins of the numpy routines in :mod:`millsim.control.lti`) and the
three eigenvalue problems of one evaluation go to LAPACK in one batched call.
"""

from dataclasses import dataclass
from functools import cache

import numpy as np

from millsim.control import lti
from millsim.control.pid_schemes import I_P, I_Q, I_SIGMA, I_THETA, INPUT_LABELS, N_INPUTS, N_STATES, Scheme
from millsim.errors import SynthesisError

MS_LIMIT = 2.0  # peak input sensitivity at each tuned plant input
POLE_SPEED_LIMIT_PER_S = 1000.0  # no closed-loop pole faster than -1000 1/s

_INFEASIBLE_COST = 1e9


@dataclass(frozen=True)
class Problem:
    """The reduced reference-step model of one scheme on one model, and the sampling of its step responses.

    ``x' = (A + B K) x + (F - B (K * on_error) E) r`` for the stepped references ``r``: the
    regulator terms act on errors, the LTCB on the measured angle (``on_error`` is 0 there).
    ``rows`` pick the tracked states of the reduced state, whose errors are ``x[rows] - D r``.
    ``inputs`` are the plant inputs whose loop carries a tuned gain (their Ms is enforced).
    """

    scheme: Scheme
    A: np.ndarray
    B: np.ndarray
    keep: np.ndarray
    E: np.ndarray
    F: np.ndarray
    rows: np.ndarray
    D: np.ndarray
    on_error: np.ndarray
    inputs: np.ndarray
    horizon_s: float
    dt_s: float


@dataclass(frozen=True)
class Evaluation:
    """Feasibility and cost of one gain set."""

    cost: float
    itae: float
    violation: float
    ms: dict[str, float]
    poles: np.ndarray


def problem(A, B, spec, horizon_s, dt_s):
    """Drop the scheme's unused integrator states and build the reference-step model.

    The regulators act on the errors ``theta - theta_r`` and ``sigma - sigma_r``, and the integrators
    follow ``q' = dtheta - r_theta``, ``p' = dsigma - r_sigma``, so ``x' = (A + B K) x + (F - B K E) r``
    with ``E r`` placing ``r`` in the ``theta`` and ``sigma`` rows and ``F r`` placing ``-r`` in the ``q``
    and ``p`` rows. The LTCB of ``"pid-angle-only"`` computes the load torque at the *measured* angle, so
    its gain acts on ``theta``, not on ``theta - theta_r`` (on the error, a ``theta_r`` step would kick the
    torque the wrong way and leave ``sigma`` off ``sigma_r`` for good); in ``u0 = K x`` about the trim at
    the current references the two agree. An integrator the scheme does not feed back (``p`` of
    ``"pid-angle-only"``) is a pure integrator at ``s = 0`` that nothing depends on: it is dropped.
    """
    keep = np.array([i for i in range(N_STATES) if i not in spec.unused])
    for i in spec.unused:
        if np.any(A[keep, i] != 0.0):
            raise SynthesisError(f"controller: state {i} is not a pure integrator in A")
    steps = list(spec.steps)
    E = np.zeros((N_STATES, 2))
    E[[I_THETA, I_SIGMA], [0, 1]] = 1.0
    F = np.zeros((N_STATES, 2))
    F[[I_Q, I_P], [0, 1]] = -1.0
    rows = np.array([int(np.flatnonzero(keep == i)[0]) for i in spec.errors])
    E, F = (np.ascontiguousarray(M[keep][:, steps]) for M in (E, F))  # one compiled signature for every scheme
    on_error = np.ones((N_INPUTS, N_STATES))
    for term in spec.fixed:
        on_error[term.row, term.col] = 0.0
    inputs = np.array(sorted({term.row for term in spec.tuned}))
    Ar, Br = A[np.ix_(keep, keep)], np.ascontiguousarray(B[keep])
    return Problem(spec, Ar, Br, keep, E, F, rows, E[rows], on_error[:, keep], inputs, horizon_s, dt_s)


def evaluate(prob, K):
    """Constraint violation, Ms and ITAE of one gain matrix (ITAE only when feasible).

    Infeasible points cost ``1e9 (1 + violation)``, more than any feasible one. The slowest pole must
    decay by ``e`` within the horizon, so the finite-horizon ITAE cannot hide a slow, nearly cancelled
    mode: without that bound the angle PI of ``"pid-angle-only"``, whose plant is already type 1 once the
    LTCB cancels the looper stiffness, lets its integral action fade to a pole near -0.01 1/s. Ms is
    chosen over separate gain and phase margins because one number bounds both (``Ms <= 2`` guarantees
    at least 6 dB and 29 deg), it also catches a near-approach of -1 away from the crossovers, which the
    lightly damped looper/tension mode (open loop -1.15 +- 18.1j 1/s on eq (21)) makes likely, and it
    stays well defined when a loop has several crossovers or is conditionally stable.
    """
    Kr = np.ascontiguousarray(K[:, prob.keep])
    loops, eigenvalues = closed_loops(prob, Kr, prob.inputs)
    poles = eigenvalues[0]
    real = poles.real.tolist()
    slowest, fastest = max(real), min(real)
    if slowest >= 0.0:
        violation = 2.0 + slowest
        return Evaluation(_INFEASIBLE_COST * (1.0 + violation), np.inf, violation, {}, poles)
    violation = max(0.0, slowest + 1.0 / prob.horizon_s) * prob.horizon_s
    violation += max(0.0, -POLE_SPEED_LIMIT_PER_S - fastest) / POLE_SPEED_LIMIT_PER_S
    if violation > 0.0:
        return Evaluation(_INFEASIBLE_COST * (1.0 + violation), np.inf, violation, {}, poles)
    peaks = sensitivity_peaks(eigenvalues[1:], poles).tolist()
    ms = {INPUT_LABELS[i]: v for i, v in zip(prob.inputs, peaks)}
    violation = sum(max(0.0, v - MS_LIMIT) for v in peaks)
    if violation > 0.0:
        return Evaluation(_INFEASIBLE_COST * (1.0 + violation), np.inf, violation, ms, poles)
    value = itae(prob, Kr, loops[0])
    return Evaluation(value, value, 0.0, ms, poles)


def closed_loops(prob, Kr, inputs):
    """``A + B K`` and ``A + B_j K_j`` (loop ``j = 1 - i`` closed) for each input ``i``, stacked, and their
    eigenvalues (complex), in one batched call: the same LAPACK routine on each matrix as one call per matrix,
    so the same values."""
    from millsim.control import lti_kernel  # numba: imported by the first tuning, not by every user of pid

    loops = lti_kernel.closed_loops(prob.A, prob.B, Kr, inputs)
    return loops, np.linalg.eigvals(loops).astype(complex, copy=False)


def sensitivity_peaks(mus, poles):
    """``lti.input_sensitivity_peak`` at each input of the rows of ``mus``, from the poles, compiled."""
    from millsim.control import lti_kernel  # numba, as in closed_loops

    return lti_kernel.sensitivity_peaks(
        mus, poles, lti.MS_LOG_GRID, lti.MS_GRID, lti.MS_UNIT, lti.MS_PEAKS_REFINED, lti.MS_REFINE_LEVELS
    )


def itae(prob, Kr, Acl):
    """Trapezoid ITAE of the exact sampled errors of the unit reference steps, summed over steps and errors.

    ``e_k = C Phi^k (x_0 - x_ss) + C x_ss - D r`` with ``Phi = expm(Acl dt)``, ``x_0 = 0`` and ``Acl = A + B K``:
    the free response from ``x_0 - x_ss`` (``lti.sampled_free_response``) shifted by the steady state, reduced
    by its compiled twin as the samples are formed (``lti_kernel.step_itae``).
    """
    from millsim.control import lti_kernel  # numba, as in closed_loops

    K_on_error = Kr * prob.on_error
    weights = _time_weights(prob.horizon_s, prob.dt_s)
    return float(lti_kernel.step_itae(Acl, prob.B, K_on_error, prob.E, prob.F, prob.rows, prob.D, prob.dt_s, weights))


@cache
def _time_weights(horizon_s, dt_s):
    """Trapezoid weights times ``t`` of the samples ``k = m j + i`` in the blocks of ``lti.sampled_free_response``,
    as ``weights[j, i]`` (zero past the last sample)."""
    n_samples = int(round(horizon_s / dt_s)) + 1
    m = 1 << int(np.ceil(0.5 * np.log2(n_samples)))
    weights = np.zeros(m * -(-n_samples // m))
    weights[:n_samples] = dt_s * (np.arange(n_samples) * dt_s)
    weights[[0, n_samples - 1]] *= 0.5
    weights = weights.reshape(-1, m)
    weights.setflags(write=False)
    return weights
