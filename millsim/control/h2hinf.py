"""Mixed H2/H-infinity state feedback with a pole region, by LMIs on one common Lyapunov variable.

On the plant of eqs (18)-(19), ``x' = A x + B u + D w``, ``z = C x + H u``, with ``u = K x`` and
``K = W X^-1`` (as in Lemma 1), one symmetric ``X > 0`` certifies three things at once:

- the H2 norm from ``[w, e]`` (the disturbances of eq 18 and a matched noise ``e`` entering through
  ``B``, eq 9) to a performance output ``z2 = E x + F u`` is below ``sqrt(trace Z)``, which is
  minimised (the state-feedback H2 LMIs of Scherer, Gahinet and Chilali, IEEE TAC 42(7), 1997);
- ``||T_zw||_inf <= gamma_max`` on the paper's ``z`` (Lemma 1's LMI with ``rho = gamma_max^2``);
- every closed-loop pole has its real part in ``[re_min, re_max]`` (two LMI regions of the
  Chilali-Gahinet kind, the half-planes ``Re s < re_max`` and ``Re s > re_min``).

The common ``X`` makes this conservative, never optimistic. Why it is needed at all: the paper's
criterion alone is met at its infimum ``gamma* = 5 sqrt 2`` by every controller with integral action
(an actuator-effort floor at DC), so it does not measure regulation of theta and sigma; the H2
objective does. The pole band keeps the sampled loop stable with a period of computation delay
(:mod:`millsim.control.delay`): designs with poles near -900 1/s are not.

The returned ``gamma`` and ``h2_norm`` are measured on the closed loop by routines that share no
code with the solver (:func:`millsim.control.norms.hinf_norm`, :func:`millsim.control.norms.h2_norm`).
"""

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from millsim.control.hinf import (
    LMI_MARGIN,
    checked_band,
    closed_loop,
    lemma1_constraints,
    minimise_rho,
    pole_band_constraints,
    require_poles_in_band,
    solve_problem,
    validated_plant,
)
from millsim.control.norms import h2_norm, hinf_norm
from millsim.control.structure import BlockStructure
from millsim.errors import SynthesisError

# Slack allowed between an LMI certificate and the measured norm, and between the pole band and the
# poles, before the solver's answer is distrusted (interior-point solutions violate constraints by about
# the solver tolerance).
_CERTIFICATE_RTOL = 1e-3


@dataclass(frozen=True)
class H2HinfResult:
    """Outcome of :func:`synthesize_h2hinf`.

    Attributes
    ----------
    K : numpy.ndarray
        State feedback ``u = K x``, shape (m, n).
    gamma : float
        Closed-loop ``||T_zw||_inf`` on the paper's ``z`` with the returned ``K``, measured by
        :func:`millsim.control.norms.hinf_norm`.
    gamma_opt : float
        ``gamma*``, the infimum of Lemma 1 on the same plant (eq 20).
    gamma_max : float
        The H-infinity bound imposed, ``gamma_max_factor * gamma_opt``.
    h2_norm : float
        Closed-loop H2 norm from ``[w, e]`` to ``z2``, measured by a Lyapunov Gramian.
    h2_bound : float
        ``sqrt(trace Z)``, the H2 bound the LMIs certify (``h2_norm <= h2_bound``).
    poles : numpy.ndarray
        Complex eigenvalues of ``A + B K``.
    pole_band_per_s : tuple of float
        ``(re_min, re_max)`` imposed on the real parts of the poles, in 1/s.
    status : str
        Solver status (``"optimal"`` or ``"optimal_inaccurate"``).
    message : str
        One line summarising the result.
    """

    K: np.ndarray
    gamma: float
    gamma_opt: float
    gamma_max: float
    h2_norm: float
    h2_bound: float
    poles: np.ndarray
    pole_band_per_s: tuple[float, float]
    status: str
    message: str


def performance_output(n_states, n_inputs, state_weights, input_weight):
    """``z2 = E x + F u`` weighting chosen states and every input.

    Parameters
    ----------
    n_states, n_inputs : int
        Sizes of ``x`` and ``u``.
    state_weights : mapping of int to float
        Weight of each weighted state, by index; one row of ``E`` each.
    input_weight : float
        Weight of every input; ``F`` has one row per input, none when zero.

    Returns
    -------
    tuple of numpy.ndarray
        ``(E, F)``, shapes (p2, n_states) and (p2, n_inputs).

    Examples
    --------
    >>> E, F = performance_output(3, 1, {0: 2.0}, 0.5)
    >>> E.tolist(), F.tolist()
    ([[2.0, 0.0, 0.0], [0.0, 0.0, 0.0]], [[0.0], [0.5]])
    """
    rows = [w * np.eye(n_states)[i] for i, w in state_weights.items()]
    E = np.vstack(rows) if rows else np.zeros((0, n_states))
    F = np.zeros((E.shape[0], n_inputs))
    if input_weight:
        E = np.vstack([E, np.zeros((n_inputs, n_states))])
        F = np.vstack([F, input_weight * np.eye(n_inputs)])
    return E, F


def synthesize_h2hinf(
    A, B, D, C, H, E, F, *, gamma_max_factor=3.0, pole_band_per_s=(-300.0, -0.5), solver="CLARABEL", structure=None
):
    """Minimum-H2 state feedback under an H-infinity bound and a pole band, one common ``X``.

    Parameters
    ----------
    A, B, D, C, H : array_like
        Plant of eqs (18)-(19), shapes (n, n), (n, m), (n, q), (p, n), (p, m).
    E, F : array_like
        Performance output ``z2 = E x + F u`` of the H2 objective, shapes (p2, n), (p2, m).
    gamma_max_factor : float
        The bound ``||T_zw||_inf <= gamma_max_factor * gamma*``; must be > 1.
    pole_band_per_s : tuple of float
        ``(re_min, re_max)``, ``re_min < re_max < 0``: the band of real parts allowed, in 1/s.
    solver : str
        cvxpy solver name.
    structure : millsim.control.structure.BlockStructure, optional
        The block pattern ``K`` must have (a decentralised feedback); every state and input by default.
        ``gamma*`` is then the infimum of Lemma 1 over feedbacks of that pattern.

    Returns
    -------
    H2HinfResult
        Gain, measured and certified norms, poles, solver status.

    Raises
    ------
    SynthesisError
        On bad options, infeasible LMIs, a solver failure, or a measured closed loop that breaks
        what the LMIs certify (norms above their bounds, a pole outside the band).
    """
    re_min, re_max = checked_band(pole_band_per_s)
    if not gamma_max_factor > 1.0:
        raise SynthesisError(f"gamma_max_factor = {gamma_max_factor}, must be > 1 (gamma* itself needs unbounded K)")
    plant = validated_plant(A, B, D, C, H)
    E, F = _validated_output(plant, E, F)
    structure = structure or BlockStructure.full(*plant[1].shape)
    gamma_opt = float(np.sqrt(minimise_rho(plant, solver, structure)))
    gamma_max = gamma_max_factor * gamma_opt
    K, h2_bound, status = _minimise_h2(plant, E, F, gamma_max, (re_min, re_max), solver, structure)
    loop = closed_loop(*plant, K)
    poles = np.linalg.eigvals(loop.A)
    gamma = hinf_norm(loop.A, loop.B, loop.C)  # raises SynthesisError if A + B K is not Hurwitz
    h2 = h2_norm(loop.A, h2_inputs(plant[1], plant[2]), E + F @ K)
    _require_certified(gamma, gamma_max, h2, h2_bound, poles, (re_min, re_max))
    message = (
        f"h2 = {h2:.6g} (bound {h2_bound:.6g}), gamma = {gamma:.6g} <= {gamma_max:.6g}, "
        f"max|K| = {np.max(np.abs(K)):.4g}, poles in [{np.min(poles.real):.4g}, {np.max(poles.real):.4g}] 1/s"
    )
    return H2HinfResult(
        K=K,
        gamma=gamma,
        gamma_opt=gamma_opt,
        gamma_max=gamma_max,
        h2_norm=h2,
        h2_bound=h2_bound,
        poles=poles,
        pole_band_per_s=(re_min, re_max),
        status=status,
        message=message,
    )


def h2_inputs(B, D):
    """``[D, B]``: the disturbances of eq (18) and a matched noise entering where ``u`` does (eq 9)."""
    return np.hstack([D, B])


def _validated_output(plant, E, F):
    """``(E, F)`` as float arrays fitting the plant, or a one-line SynthesisError."""
    n, m = plant[1].shape
    E, F = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (E, F))
    if E.shape[1] != n or F.shape != (E.shape[0], m) or E.shape[0] == 0:
        raise SynthesisError(f"performance output: E {E.shape}, F {F.shape} do not fit n = {n}, m = {m}")
    return E, F


def _minimise_h2(plant, E, F, gamma_max, band, solver, structure):
    """``K = W X^-1`` minimising ``trace Z`` under the H2, Lemma 1 and pole-band LMIs on one ``X``."""
    X, W = structure.variables()
    Z = cp.Variable((E.shape[0], E.shape[0]), symmetric=True)
    constraints = [
        *h2_constraints(plant, E, F, X, W, Z),
        *pole_band_constraints(plant, X, W, band),
        *lemma1_constraints(plant, X, W, gamma_max**2),
    ]
    problem = cp.Problem(cp.Minimize(cp.trace(Z)), constraints)
    re_min, re_max = band
    stage = f"mixed H2/H-infinity with gamma_max = {gamma_max:.4g}, poles in [{re_min:g}, {re_max:g}] 1/s"
    status = solve_problem(problem, solver, stage)
    return structure.gain(X.value, W.value), float(np.sqrt(np.trace(Z.value))), status


def h2_constraints(plant, E, F, X, W, Z):
    """LMIs certifying ``||T_{[w, e] -> z2}||_2^2 < trace Z`` under ``u = W X^-1 x`` (state-feedback H2).

    Parameters
    ----------
    plant : tuple of numpy.ndarray
        ``(A, B, D, C, H)`` (:func:`millsim.control.hinf.validated_plant`).
    E, F : numpy.ndarray
        The performance output ``z2 = E x + F u``.
    X, W, Z : cvxpy expressions
        Lyapunov variable (n x n), ``W = K X`` (m x n) and the bound ``Z`` (p2 x p2, symmetric).

    Returns
    -------
    list of cvxpy constraints
        ``(A X + B W) + (.)' + Bw Bw' < 0`` (``X`` bounds the controllability Gramian from ``Bw =
        [D, B]``, :func:`h2_inputs`) and ``Z > (E X + F W) X^-1 (.)'``.
    """
    A, B, D = plant[0], plant[1], plant[2]
    n, p2 = A.shape[0], E.shape[0]
    M = A @ X + B @ W
    Bw = h2_inputs(B, D)
    q = Bw.shape[1]
    gramian = cp.bmat([[M + M.T, Bw], [Bw.T, -np.eye(q)]])
    output = cp.bmat([[Z, E @ X + F @ W], [(E @ X + F @ W).T, X]])
    return [
        (gramian + gramian.T) / 2 << -LMI_MARGIN * np.eye(n + q),
        (output + output.T) / 2 >> LMI_MARGIN * np.eye(p2 + n),
    ]


def _require_certified(gamma, gamma_max, h2, h2_bound, poles, band):
    """Raise if the measured closed loop breaks a certificate of the LMIs."""
    slack = 1.0 + _CERTIFICATE_RTOL
    if gamma > gamma_max * slack:
        raise SynthesisError(f"closed-loop norm {gamma:.6g} exceeds the bound gamma_max = {gamma_max:.6g}")
    if h2 > h2_bound * slack:
        raise SynthesisError(f"closed-loop H2 norm {h2:.6g} exceeds the LMI certificate {h2_bound:.6g}")
    require_poles_in_band(poles, band)
