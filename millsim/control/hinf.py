"""H-infinity state feedback by the LMI of Lemma 1 (section 3.2 of the paper).

For ``x' = A x + B u + D w`` and ``z = C x + H u`` (eqs 18-19), Lemma 1 gives ``u = W X^-1 x``
from ``min rho`` subject to the bounded-real LMI, with ``gamma* = sqrt(rho*)`` (eq 20).

The infimum is approached only by gains that grow without bound: on eq (23) a plain ``min rho``
returns entries of ``K`` near 1e4 and a closed-loop pole near -2e5, which no actuator or fixed-step
simulator can use. :func:`synthesize_hinf` therefore solves twice: once for ``rho*``, then again
inside ``rho <= (1 + delta)^2 rho*`` for the smallest convex bound on ``|K|``. The returned
``gamma`` is measured on the closed loop by :func:`millsim.control.norms.hinf_norm`, not read
from the solver.
"""

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from millsim.control.cache import content_key, remembered
from millsim.control.norms import hinf_norm
from millsim.control.structure import BlockStructure
from millsim.errors import SynthesisError

# Margin that turns the strict inequalities of Lemma 1 into the non-strict ones a solver accepts.
LMI_MARGIN = 1e-7
# Slack allowed between the certified bound sqrt(rho) and the measured norm before the solver's
# answer is distrusted (interior-point solutions violate constraints by about the solver tolerance).
_CERTIFICATE_RTOL = 1e-3
_ACCEPTED_STATUSES = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
# Clarabel on one thread: its default (a thread per core) changes the plant-wide designs with the core
# count, so a baseline recorded on one machine would not hold on another; and on these small LMIs the
# threads' start-up costs more than they save (the looper's mixed design solves 2.2x faster on one).
_SOLVER_SETTINGS = {"CLARABEL": {"max_threads": 1}}


@dataclass(frozen=True)
class HinfResult:
    """Outcome of :func:`synthesize_hinf`.

    Attributes
    ----------
    K : numpy.ndarray
        State feedback ``u = K x`` of Lemma 1, shape (m, n).
    gamma_opt : float
        ``sqrt(rho*)``, the infimum of the LMI problem of Lemma 1 (eq 20).
    gamma : float
        Closed-loop H-infinity norm of ``T_zw`` with the returned ``K``, measured by
        :func:`millsim.control.norms.hinf_norm`.
    poles : numpy.ndarray
        Complex eigenvalues of ``A + B K``.
    status : str
        Solver status of the gain-bounding solve (``"optimal"`` or ``"optimal_inaccurate"``).
    message : str
        One line summarising the result.
    pole_band_per_s : tuple of float or None
        The band of real parts imposed on the poles, if any (then ``gamma_opt`` is the infimum inside it).
    """

    K: np.ndarray
    gamma_opt: float
    gamma: float
    poles: np.ndarray
    status: str
    message: str
    pole_band_per_s: tuple[float, float] | None = None


@dataclass(frozen=True)
class ClosedLoop:
    """Closed loop ``x' = A x + B w``, ``z = C x`` of eqs (18)-(19) under ``u = K x`` (eq 20).

    Attributes
    ----------
    A : numpy.ndarray
        ``A + B K``.
    B : numpy.ndarray
        The disturbance matrix ``D`` of eq (18).
    C : numpy.ndarray
        ``C + H K``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray


def closed_loop(A, B, D, C, H, K):
    """Closed loop from ``w`` to ``z`` of eq (20) under the state feedback ``u = K x``.

    Parameters
    ----------
    A, B, D, C, H : array_like
        Plant of eqs (18)-(19), shapes (n, n), (n, m), (n, q), (p, n), (p, m).
    K : array_like
        State feedback, shape (m, n).

    Returns
    -------
    ClosedLoop
        ``(A + B K, D, C + H K)``; its H-infinity norm is the index of eq (20).

    Examples
    --------
    An integrator ``x' = u + w`` under ``u = -2 x``, weighting the state and the input in ``z``:

    >>> loop = closed_loop([[0.0]], [[1.0]], [[1.0]], [[1.0], [0.0]], [[0.0], [1.0]], [[-2.0]])
    >>> loop.A.tolist(), loop.C.tolist()
    ([[-2.0]], [[1.0], [-2.0]])
    >>> round(hinf_norm(loop.A, loop.B, loop.C), 6)  # sqrt(5) / |j w + 2|, largest at w = 0
    1.118034
    """
    A, B, D, C, H = validated_plant(A, B, D, C, H)
    K = np.asarray(K, dtype=float)
    if K.shape != (B.shape[1], A.shape[0]):
        raise SynthesisError(f"K has shape {K.shape}, expected {(B.shape[1], A.shape[0])}")
    return ClosedLoop(A=A + B @ K, B=D, C=C + H @ K)


def synthesize_hinf(A, B, D, C, H, *, gamma_tolerance=0.001, solver="CLARABEL", structure=None, pole_band_per_s=None):
    """H-infinity state feedback of Lemma 1 with bounded gains.

    Parameters
    ----------
    A, B, D, C, H : array_like
        Plant of eqs (18)-(19), shapes (n, n), (n, m), (n, q), (p, n), (p, m).
    gamma_tolerance : float
        ``delta``: the returned controller is certified to reach ``gamma <= (1 + delta) gamma_opt``,
        and spends that slack on keeping ``|K|`` small.
    solver : str
        cvxpy solver name for both semidefinite programs.
    structure : millsim.control.structure.BlockStructure, optional
        The block pattern ``K`` must have (a decentralised feedback); every state and input by default.
    pole_band_per_s : tuple of float, optional
        ``(re_min, re_max)``: keep the real parts of the closed-loop poles in this band (both solves).

    Returns
    -------
    HinfResult
        Gain, certified and measured indices, closed-loop poles, solver status.

    Raises
    ------
    SynthesisError
        If the LMI is infeasible (for example ``(A, B)`` not stabilisable), the solver fails, the
        closed loop is unstable or its measured norm breaks the LMI certificate.
    """
    if not gamma_tolerance > 0.0:
        raise SynthesisError(f"gamma_tolerance = {gamma_tolerance}, must be > 0")
    plant = validated_plant(A, B, D, C, H)
    structure = structure or BlockStructure.full(*plant[1].shape)
    band = None if pole_band_per_s is None else checked_band(pole_band_per_s)
    rho_opt = minimise_rho(plant, solver, structure, band)
    rho_cap = (1.0 + gamma_tolerance) ** 2 * rho_opt
    K, status = _minimise_gain_bound(plant, rho_cap, solver, structure, band)
    loop = closed_loop(*plant, K)
    poles = np.linalg.eigvals(loop.A)
    gamma = hinf_norm(loop.A, loop.B, loop.C)  # raises SynthesisError if A + B K is not Hurwitz
    _require_certificate_holds(gamma, rho_cap)
    if band is not None:
        require_poles_in_band(poles, band)
    gamma_opt = float(np.sqrt(rho_opt))
    message = (
        f"gamma = {gamma:.6g} (gamma_opt = {gamma_opt:.6g}), max|K| = {np.max(np.abs(K)):.4g}, "
        f"fastest pole {np.min(poles.real):.4g}"
    )
    return HinfResult(
        K=K, gamma_opt=gamma_opt, gamma=gamma, poles=poles, status=status, message=message, pole_band_per_s=band
    )


def _require_certificate_holds(gamma, rho_cap):
    """Raise if the measured norm breaks the bound ``gamma < sqrt(rho)`` that the LMI certifies."""
    if gamma > np.sqrt(rho_cap) * (1.0 + _CERTIFICATE_RTOL):
        raise SynthesisError(
            f"closed-loop norm {gamma:.6g} exceeds the LMI certificate sqrt(rho) = {np.sqrt(rho_cap):.6g}"
        )


def validated_plant(A, B, D, C, H):
    """Return the plant of eqs (18)-(19) as float arrays, refusing inconsistent shapes."""
    A, B, D, C, H = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, D, C, H))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    expected = {"A": (n, n), "B": (n, m), "D": (n, D.shape[1]), "C": (p, n), "H": (p, m)}
    for name, matrix in zip("ABDCH", (A, B, D, C, H)):
        if matrix.shape != expected[name]:
            raise SynthesisError(f"{name} has shape {matrix.shape}, expected {expected[name]}")
    return A, B, D, C, H


def lemma1_constraints(plant, X, W, rho):
    """Constraints (i) and (ii) of Lemma 1, with a margin standing in for strictness."""
    A, B, D, C, H = plant
    n, q, p = A.shape[0], D.shape[1], C.shape[0]
    AXBW = A @ X + B @ W
    CXHW = C @ X + H @ W
    lmi = cp.bmat(
        [
            [AXBW + AXBW.T, D, CXHW.T],
            [D.T, -np.eye(q), np.zeros((q, p))],
            [CXHW, np.zeros((p, q)), -rho * np.eye(p)],
        ]
    )
    lmi = (lmi + lmi.T) / 2  # symmetric by construction; said explicitly so cvxpy sees it too
    size = n + q + p
    return [lmi << -LMI_MARGIN * np.eye(size), X >> LMI_MARGIN * np.eye(n)]


def checked_band(band):
    """``(re_min, re_max)`` as floats, or a one-line SynthesisError unless ``re_min < re_max < 0``."""
    re_min, re_max = (float(v) for v in band)
    if not re_min < re_max < 0.0:
        raise SynthesisError(f"pole_band_per_s = ({re_min:g}, {re_max:g}), must satisfy re_min < re_max < 0")
    return re_min, re_max


def pole_band_constraints(plant, X, W, band):
    """Every pole of ``A + B K`` with its real part in ``[re_min, re_max]``: two LMI regions of the
    Chilali-Gahinet kind, the half-planes ``Re s < re_max`` and ``Re s > re_min``, on the same ``X``."""
    A, B = plant[0], plant[1]
    n = A.shape[0]
    M = A @ X + B @ W
    re_min, re_max = band
    return [
        (M + M.T) / 2 - re_max * X << -LMI_MARGIN * np.eye(n),
        (M + M.T) / 2 - re_min * X >> LMI_MARGIN * np.eye(n),
    ]


def require_poles_in_band(poles, band):
    """Raise if a measured pole lies outside the band the LMIs certify (beyond the solver's tolerance)."""
    slack = 1.0 + _CERTIFICATE_RTOL
    re_min, re_max = band
    real = np.asarray(poles).real
    if np.min(real) < re_min * slack or np.max(real) > re_max / slack:
        raise SynthesisError(
            f"closed-loop poles span [{np.min(real):.6g}, {np.max(real):.6g}] 1/s, "
            f"outside the band [{re_min:g}, {re_max:g}]"
        )


def _band(plant, X, W, band):
    return [] if band is None else pole_band_constraints(plant, X, W, band)


def solve_problem(problem, solver, stage):
    """Solve and return the status, or raise a one-line SynthesisError."""
    try:
        problem.solve(solver=solver, **_SOLVER_SETTINGS.get(solver.upper(), {}))
    except cp.SolverError as error:
        first_line = str(error).splitlines()[0]
        raise SynthesisError(f"{stage}: solver {solver} failed: {first_line}") from error
    if problem.status not in _ACCEPTED_STATUSES:
        raise SynthesisError(f"{stage}: solver status {problem.status!r}, expected 'optimal' (is (A, B) stabilisable?)")
    return problem.status


def minimise_rho(plant, solver, structure=None, band=None):
    """``rho*`` of Lemma 1: the square of the optimal index gamma* of eq (20), for feedbacks of ``structure``
    (every state and input by default) with their poles in ``band`` (anywhere by default). Solved once per
    process for each: an H-infinity and a mixed design of one looper both start from the same one."""
    structure = structure or BlockStructure.full(*plant[1].shape)
    key = content_key(f"rho*|{solver}|{structure}|{band}", plant)
    return remembered(key, lambda: _solve_rho(plant, solver, structure, band))


def _solve_rho(plant, solver, structure, band):
    X, W = structure.variables()
    rho = cp.Variable()
    problem = cp.Problem(cp.Minimize(rho), lemma1_constraints(plant, X, W, rho) + _band(plant, X, W, band))
    solve_problem(problem, solver, "Lemma 1 min rho")
    return float(rho.value)


def _minimise_gain_bound(plant, rho_cap, solver, structure, band):
    """Feedback ``K = W X^-1`` of Lemma 1 with ``rho <= rho_cap`` and the smallest bound on |K|.

    ``X >= I / kappa_x`` and ``W^T W <= kappa_w I`` (both Schur complements, so linear in the
    variables) give ``||K||_2 <= kappa_x sqrt(kappa_w)``; their sum is minimised as a convex proxy.
    """
    X, W = structure.variables()
    rho = cp.Variable()
    n, m = plant[1].shape
    kappa_x, kappa_w = cp.Variable(), cp.Variable()
    bounds = [
        rho <= rho_cap,
        cp.bmat([[kappa_x * np.eye(n), np.eye(n)], [np.eye(n), X]]) >> 0,
        cp.bmat([[kappa_w * np.eye(n), W.T], [W, np.eye(m)]]) >> 0,
    ]
    constraints = lemma1_constraints(plant, X, W, rho) + _band(plant, X, W, band) + bounds
    problem = cp.Problem(cp.Minimize(kappa_x + kappa_w), constraints)
    status = solve_problem(problem, solver, "Lemma 1 gain bound")
    return structure.gain(X.value, W.value), status
