"""Tuning of the section-4.1 PID baselines on the nominal linear model, by a reproducible procedure.

Each scheme (``millsim.control.pid_schemes``: Figure 3's angle PID on the ATR with a tension PI on the
ASR, the swapped pairing, and the angle-only scheme with the LTCB) is a structured gain ``u0 = K x`` on
eq (21)'s augmented state. :func:`tune_pid` minimises the ITAE of a 1 deg ``theta_r`` step and a 1 MPa
``sigma_r`` step of the linear model by Nelder-Mead on log10 gains from fixed starts, subject to a peak
input sensitivity ``Ms <= 2`` at every tuned plant input and closed-loop poles with real parts in
``[-1000, -1 / horizon_s]`` 1/s. No random numbers and no disturbance scenario enter it: two runs on the
same model return identical gains. The README (section "PID baselines") gives the procedure step by step;
:mod:`millsim.control.pid_cost` holds the cost of one gain set.
"""

from dataclasses import dataclass, field

import numpy as np

from millsim.control.pid_cost import (
    MS_LIMIT,
    POLE_SPEED_LIMIT_PER_S,
    closed_loops,
    evaluate,
    itae,
    problem,
    sensitivity_peaks,
)
from millsim.control.pid_schemes import (
    ATR,
    N_INPUTS,
    N_STATES,
    PID_SCHEMES,
    PID_START_GAINS,
    fixed_gains,
    pid_gain_matrix,
    scheme_of,
)
from millsim.errors import SynthesisError

__all__ = ["GAIN_BOUNDS", "MS_LIMIT", "PID_SCHEMES", "POLE_SPEED_LIMIT_PER_S", "PidTuning", "pid_itae", "tune_pid"]

GAIN_BOUNDS = (1e-5, 1e2)  # every tuned gain, in its paper unit

_MAX_BACKOFFS = 30
_NM_SIMPLEX_STEPS_DECADES = (1.0, 0.3, 0.1)
_NM_OPTIONS = {"maxfev": 1000, "xatol": 1e-3, "fatol": 1e-7, "adaptive": False}


@dataclass(frozen=True)
class PidTuning:
    """A tuned PID scheme as a structured state-feedback gain.

    Attributes
    ----------
    scheme : str
        One of :data:`PID_SCHEMES`.
    K : numpy.ndarray
        Read-only gain matrix, shape (2, 7), mapping the paper-unit augmented state to
        ``[Delta T_u_ref (kN*m), Delta V_R_ref (cm/s)]``.
    gains : dict of str to float
        The scheme's gain magnitudes, named with their units (tuned ones and the fixed LTCB gain).
    itae : float
        ITAE of the scheme's unit reference steps, deg*s^2 plus MPa*s^2.
    robustness : dict of str to float
        The enforced constraints and their limits: ``ms_atr`` / ``ms_asr`` (dimensionless peak
        input sensitivity of each tuned loop) and ``ms_limit``; the slowest and fastest pole real
        parts and their limits, in 1/s. ``ms_atr_ltcb_reported`` (``"pid-angle-only"``) is the
        sensitivity peak of the fixed LTCB loop, reported, not enforced.
    poles : numpy.ndarray
        Closed-loop poles of ``A + B K`` in 1/s (read-only, sorted), without the unused
        integrator state ``p`` of ``"pid-angle-only"``.
    """

    scheme: str
    K: np.ndarray
    gains: dict[str, float]
    itae: float
    robustness: dict[str, float]
    poles: np.ndarray = field(repr=False)


def pid_itae(A, B, scheme, gains, *, horizon_s=3.0, dt_s=1e-3):
    """ITAE of a scheme's unit reference steps for given gains (the tuning cost, unconstrained).

    Parameters
    ----------
    A, B : array_like
        Augmented paper-unit model, shapes (7, 7) and (7, 2).
    scheme : str
        One of :data:`PID_SCHEMES`.
    gains : mapping of str to float
        Gain magnitudes, as for :func:`pid_gain_matrix`.
    horizon_s, dt_s : float
        Horizon and sampling step of the exact discretisation, s.

    Returns
    -------
    float
        ITAE in deg*s^2 plus MPa*s^2, or ``inf`` when the closed loop is not stable.
    """
    prob = problem(*_check_model(A, B, horizon_s, dt_s), scheme_of(scheme), horizon_s, dt_s)
    Kr = np.ascontiguousarray(pid_gain_matrix(scheme, gains)[:, prob.keep])
    loops, eigenvalues = closed_loops(prob, Kr, np.zeros(0, dtype=int))
    if eigenvalues[0].real.max() >= 0.0:
        return float("inf")
    return itae(prob, Kr, loops[0])


def tune_pid(A, B, scheme="pid", *, horizon_s=3.0, dt_s=1e-3):
    """Tune a section-4.1 PID scheme on the nominal linear model (the README gives the procedure).

    The cost is an ITAE of exact samples of the linear model (the closed loop discretised with the
    matrix exponential over ``horizon_s`` at ``dt_s``, the integral by the trapezoid rule); about
    1000-1500 evaluations (``millsim.control.pid_cost``, compiled), about 0.1 s per scheme on a looper model.

    Parameters
    ----------
    A : array_like
        Augmented paper-unit system matrix of eq (21), shape (7, 7).
    B : array_like
        Input matrix for ``[Delta T_u_ref, Delta V_R_ref]``, shape (7, 2).
    scheme : str
        One of :data:`PID_SCHEMES`.
    horizon_s, dt_s : float
        Horizon and sampling step of the exact step responses, s.

    Returns
    -------
    PidTuning
        Gains, K, ITAE, enforced margins and closed-loop poles.

    Raises
    ------
    SynthesisError
        For an unknown scheme, a malformed model, or when no feasible gains are found.
    """
    spec = scheme_of(scheme)
    A, B = _check_model(A, B, horizon_s, dt_s)
    prob = problem(A, B, spec, horizon_s, dt_s)
    fixed = fixed_gains(scheme, A)
    x0 = _feasible_start(scheme, prob, fixed)
    gains = _full_gains(spec, _search(prob, scheme, x0, fixed), fixed)
    K = pid_gain_matrix(scheme, gains)
    ev = evaluate(prob, K)
    if ev.violation > 0.0:
        raise SynthesisError(f"controller: tuning of scheme {scheme!r} ended infeasible (violation {ev.violation:.3g})")
    poles = np.sort_complex(ev.poles)
    K.setflags(write=False)
    poles.setflags(write=False)
    return PidTuning(scheme, K, gains, ev.itae, _robustness(prob, K, ev, horizon_s), poles)


def _check_model(A, B, horizon_s, dt_s):
    """Return ``(A, B)`` as float arrays or raise SynthesisError on a bad model or horizon."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.shape != (N_STATES, N_STATES) or B.shape != (N_STATES, N_INPUTS):
        raise SynthesisError(f"controller: A, B must be 7x7 and 7x2; got {A.shape} and {B.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise SynthesisError("controller: A or B has a non-finite entry")
    if not (horizon_s > 0.0 and dt_s > 0.0 and horizon_s / dt_s >= 10.0):
        raise SynthesisError(f"controller: horizon_s = {horizon_s}, dt_s = {dt_s}; need 0 < 10 dt_s <= horizon_s")
    return A, B


def _full_gains(spec, log_gains, fixed):
    """Map log10 tuned gains plus fixed gains to a named dict."""
    gains = {term.name: float(10.0**v) for term, v in zip(spec.tuned, log_gains)}
    gains.update(fixed)
    return gains


def _feasible_start(scheme, prob, fixed):
    """Log10 starting gains: the first feasible point of ``_start_candidates`` on this model."""
    spec = prob.scheme
    x_fixed = np.log10([PID_START_GAINS[scheme][term.name] for term in spec.tuned])
    for x0 in _start_candidates(x_fixed):
        K = pid_gain_matrix(scheme, _full_gains(spec, x0, fixed))
        if evaluate(prob, K).violation == 0.0:
            return x0
    raise SynthesisError(f"controller: no feasible starting gains for scheme {scheme!r}")


def _start_candidates(x_fixed):
    """The fixed start (log10 gains), then halved (at most 30 times), then doubled (at most 30 times), all
    within ``GAIN_BOUNDS``.

    Halving comes first, so every model that found a start that way before doublings were added finds the
    same one. Doubling is for a start too slow for the pole limit: at looper 1 of the shipped schedules the
    fixed start leaves a pole near -0.26 1/s, which halving only slows further.

    >>> [round(float(x[0]), 3) for x in _start_candidates(np.log10([4.0]))][:3]
    [0.602, 0.301, 0.0]
    """
    lo, hi = np.log10(GAIN_BOUNDS)
    octave = np.log10(2.0)
    for x0, step, count in ((x_fixed, -octave, _MAX_BACKOFFS + 1), (x_fixed + octave, octave, _MAX_BACKOFFS)):
        for _ in range(count):
            if x0.min() < lo or x0.max() > hi:
                break
            yield x0
            x0 = x0 + step  # step by step, as the halving always went: the same floats, so the same starts


def _search(prob, scheme, x0, fixed):
    """Nelder-Mead in log10 gain space from ``x0``, restarted with shrinking simplices.

    Each run starts from the best point so far with an axis-aligned simplex of 1, 0.3 and 0.1 decades:
    the first, wide one leaves the local minimum near the start (on eq (21) the Figure-3 scheme has one
    with a slow tension integral and over five times the ITAE), the later ones polish. On eq (21) the
    ``"pid"`` result is within 0.03 % of the ITAE a long differential-evolution run reaches.
    """
    import scipy.optimize  # 0.2 s to import: a run whose tunings are all in the design cache never pays it

    spec = prob.scheme
    fixed_K = pid_gain_matrix(scheme, {**{term.name: 0.0 for term in spec.tuned}, **fixed})

    def cost(x):
        K = fixed_K.copy()  # pid_gain_matrix(scheme, _full_gains(spec, x, fixed)) without its checks of the names
        for term, v in zip(spec.tuned, x):
            K[term.row, term.col] = term.sign * float(10.0**v)
        return evaluate(prob, K).cost

    lo, hi = np.log10(GAIN_BOUNDS)
    best_x, best_cost = x0, cost(x0)
    for step in _NM_SIMPLEX_STEPS_DECADES:
        away = np.where(best_x + step <= hi, step, -step)  # step back from an upper bound
        simplex = np.clip(np.vstack([best_x, best_x + np.diag(away)]), lo, hi)
        options = {**_NM_OPTIONS, "initial_simplex": simplex}
        res = scipy.optimize.minimize(
            cost, best_x, method="Nelder-Mead", bounds=[(lo, hi)] * len(best_x), options=options
        )
        if res.fun < best_cost:
            best_x, best_cost = res.x, float(res.fun)
    return best_x


def _robustness(prob, K, ev, horizon_s):
    """The enforced margins of a feasible evaluation, named with units.

    In ``"pid-angle-only"`` the ATR loop carries only the fixed LTCB gain, which by design cancels the
    looper stiffness: its Ms is reported (``ms_atr_ltcb_reported``), not enforced, since no tuned gain
    sits in that loop (on eq (21) a scan of the two ASR gains found no stabilising pair that brings it
    below 2.25).
    """
    out = {f"ms_{label}": value for label, value in ev.ms.items()}
    out["ms_limit"] = MS_LIMIT
    out["slowest_pole_real_per_s"] = float(ev.poles.real.max())
    out["slowest_pole_limit_per_s"] = -1.0 / horizon_s
    out["fastest_pole_real_per_s"] = float(ev.poles.real.min())
    out["fastest_pole_limit_per_s"] = -POLE_SPEED_LIMIT_PER_S
    if prob.scheme.fixed:
        _, eigenvalues = closed_loops(prob, np.ascontiguousarray(K[:, prob.keep]), np.array([ATR]))
        out["ms_atr_ltcb_reported"] = float(sensitivity_peaks(eigenvalues[1:], ev.poles)[0])
    return out
