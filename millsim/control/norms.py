"""H-infinity and H2 norms of a stable state-space system, independent of any LMI solver.

The norm ``||C (sI - A)^-1 B + D||_inf`` of eq (20) is computed by the two-step algorithm of
Boyd-Balakrishnan and Bruinsma-Steinbuch: a level ``gamma`` is exceeded somewhere on the
imaginary axis exactly when the Hamiltonian matrix of ``gamma`` has an imaginary eigenvalue, and
the midpoints between those crossing frequencies give a better lower bound. It is used to check
what the synthesis in :mod:`millsim.control.hinf` promises, so it must not share code with it.
"""

import numpy as np

from millsim.errors import SynthesisError

_MAX_ITERATIONS = 100
# Relative size of the real part below which a Hamiltonian eigenvalue counts as imaginary. Loose
# on purpose: a spurious crossing is verified by a frequency evaluation and rejected; a missed one
# would under-report the norm.
_IMAGINARY_TOL = 1e-6


def frequency_response(A, B, C, D=None, *, omegas):
    """Evaluate ``G(j w) = C (j w I - A)^-1 B + D`` of eq (20) on a set of frequencies.

    Parameters
    ----------
    A, B, C : array_like
        State-space matrices, shapes (n, n), (n, m) and (p, n).
    D : array_like, optional
        Feed-through, shape (p, m); zero when omitted.
    omegas : array_like
        Angular frequencies in rad per unit of the system's time.

    Returns
    -------
    numpy.ndarray
        Complex array of shape (len(omegas), p, m).
    """
    A, B, C, D = _as_system(A, B, C, D)
    omegas = np.atleast_1d(np.asarray(omegas, dtype=float))
    n = A.shape[0]
    pencils = 1j * omegas[:, None, None] * np.eye(n) - A  # one resolvent per frequency, batched
    return C @ np.linalg.solve(pencils, np.broadcast_to(B, (len(omegas),) + B.shape)) + D


def peak_gain_sweep(A, B, C, D=None, *, omegas):
    """Largest singular value of ``G(j w)`` over a frequency grid: a lower bound on the norm.

    Meant as a cross-check of :func:`hinf_norm`; it misses peaks between grid points.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices as in :func:`frequency_response`.
    omegas : array_like
        Angular frequencies, for example ``numpy.logspace(-3, 4, 20001)``.

    Returns
    -------
    float
        ``max_w sigma_max(G(j w))`` over the grid.
    """
    response = frequency_response(A, B, C, D, omegas=omegas)
    return float(np.max(np.linalg.svd(response, compute_uv=False)))


def hinf_norm(A, B, C, D=None, *, rtol=1e-7):
    """H-infinity norm of ``C (sI - A)^-1 B + D``, the quantity minimised in eq (20).

    Parameters
    ----------
    A, B, C : array_like
        State-space matrices, shapes (n, n), (n, m) and (p, n). ``A`` must be Hurwitz.
    D : array_like, optional
        Feed-through, shape (p, m); zero when omitted.
    rtol : float
        Relative accuracy: the true norm lies in ``[g, g (1 + 2 rtol)]`` for the returned ``g``.

    Returns
    -------
    float
        The norm (a lower bound within ``rtol``).

    Raises
    ------
    SynthesisError
        If ``A`` is not Hurwitz (the norm is then infinite or not an L2 gain), or on bad shapes.

    Examples
    --------
    >>> round(hinf_norm([[-2.0]], [[1.0]], [[1.0]]), 6)
    0.5
    """
    A, B, C, D = _as_system(A, B, C, D)
    _require_hurwitz(A)
    lower = _initial_lower_bound(A, B, C, D)
    if lower == 0.0:
        return 0.0  # zero at DC, at every pole modulus and on a wide grid: G is zero
    for _ in range(_MAX_ITERATIONS):
        level = (1.0 + 2.0 * rtol) * lower
        crossings = _crossing_frequencies(A, B, C, D, level)
        if crossings.size == 0:
            return lower
        candidates = np.concatenate([crossings, 0.5 * (crossings[1:] + crossings[:-1])])
        peak = peak_gain_sweep(A, B, C, D, omegas=candidates)
        if peak <= (1.0 + rtol) * lower:
            return lower  # the crossings were rounding artefacts: nothing on the axis exceeds level
        lower = peak
    raise SynthesisError(f"hinf_norm: no convergence in {_MAX_ITERATIONS} iterations at rtol={rtol}")


def h2_norm(A, B, C):
    """H2 norm of ``C (sI - A)^-1 B`` from the controllability Gramian, independent of any LMI solver.

    ``A P + P A' + B B' = 0`` and ``||G||_2^2 = trace(C P C')``: the energy of the impulse responses,
    summed over the inputs.

    Parameters
    ----------
    A, B, C : array_like
        State-space matrices, shapes (n, n), (n, m) and (p, n). ``A`` must be Hurwitz.

    Returns
    -------
    float
        The norm.

    Raises
    ------
    SynthesisError
        If ``A`` is not Hurwitz (the norm is then infinite), or on bad shapes.

    Examples
    --------
    >>> round(h2_norm([[-2.0]], [[1.0]], [[1.0]]), 6)  # integral of exp(-4 t) is 1/4
    0.5
    """
    import scipy.linalg  # 0.17 s to import: a pool worker whose designs are all in the design cache never needs it

    A, B, C, _ = _as_system(A, B, C, None)
    _require_hurwitz(A)
    gramian = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    return float(np.sqrt(max(np.trace(C @ gramian @ C.T), 0.0)))


def _as_system(A, B, C, D):
    """Return float arrays with checked, consistent shapes (zero ``D`` when omitted)."""
    A, B, C = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C))
    n = A.shape[0]
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n:
        raise SynthesisError(f"state-space shapes: A {A.shape}, B {B.shape}, C {C.shape} do not fit a square A")
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.atleast_2d(np.asarray(D, float))
    if D.shape != (C.shape[0], B.shape[1]):
        expected = (C.shape[0], B.shape[1])
        raise SynthesisError(f"state-space shapes: D {D.shape}, expected {expected}")
    return A, B, C, D


def _require_hurwitz(A):
    """Raise unless every eigenvalue of ``A`` has a negative real part."""
    abscissa = float(np.max(np.linalg.eigvals(A).real))
    if not abscissa < 0.0:
        raise SynthesisError(f"A is not Hurwitz: largest real part of eig(A) = {abscissa:.6g}, limit < 0")


def _initial_lower_bound(A, B, C, D):
    """Lower bound from ``w = 0``, infinity and the moduli of the poles (Bruinsma-Steinbuch).

    The bisection needs a positive start, so a zero bound is retried on a grid spanning the poles.
    """
    moduli = np.abs(np.linalg.eigvals(A))  # near-resonances sit close to |pole|
    at_poles = peak_gain_sweep(A, B, C, D, omegas=np.append(moduli, 0.0))
    lower = max(at_poles, float(np.linalg.norm(D, 2)))
    if lower == 0.0:
        span = np.log10([moduli.min(), moduli.max()])
        grid = np.logspace(span[0] - 2, span[1] + 2, 200)
        lower = peak_gain_sweep(A, B, C, D, omegas=grid)
    return lower


def _crossing_frequencies(A, B, C, D, level):
    """Sorted non-negative ``w`` where some singular value of ``G(j w)`` equals ``level``.

    They are the imaginary eigenvalues of the Hamiltonian of ``level`` (Boyd-Balakrishnan).
    """
    eigenvalues = np.linalg.eigvals(_hamiltonian(A, B, C, D, level))
    scale = np.abs(eigenvalues) + np.finfo(float).eps * np.linalg.norm(A, 1)
    on_axis = eigenvalues[np.abs(eigenvalues.real) <= _IMAGINARY_TOL * scale]
    return np.unique(np.abs(on_axis.imag))


def _hamiltonian(A, B, C, D, level):
    """Hamiltonian whose imaginary eigenvalues are the frequencies where ``sigma = level``."""
    p, m = D.shape
    R = level**2 * np.eye(m) - D.T @ D  # positive definite since level > sigma_max(D)
    R_inv = np.linalg.inv(R)
    A_h = A + B @ R_inv @ D.T @ C
    top = np.hstack([A_h, B @ R_inv @ B.T])
    bottom = np.hstack([-C.T @ (np.eye(p) + D @ R_inv @ D.T) @ C, -A_h.T])
    return np.vstack([top, bottom])
