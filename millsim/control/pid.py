"""The conventional PID looper-tension schemes of section 4.1, tuned by a reproducible procedure.

Every millsim controller acts on the augmented deviation state of eq (21) in the paper's units,
``x = [q, theta, omega, p, sigma, T_u, V_R]`` (deg*s, deg, deg/s, MPa*s, MPa, kN*m, cm/s; ``q``
and ``p`` are the integrals of the angle and tension errors), and returns ``u0 = K x`` with
``u0 = [Delta T_u_ref (kN*m), Delta V_R_ref (cm/s)]``, the corrections of the ATR (torque) and
ASR (upstream-stand speed) references. A PID scheme is therefore a structured 2x7 gain matrix:
the proportional term sits in the ``theta`` or ``sigma`` column, the integral term in the ``q``
or ``p`` column and the derivative term, taken on the measurement, in the ``omega`` column
(``omega = d theta / dt`` is measured, so no derivative filter is needed).

Schemes
-------
All gains in ``PidTuning.gains`` are non-negative magnitudes named with their units; the signs
below make each loop a negative feedback on the nominal model (a torque increase raises the
looper, a speed increase of the upstream stand lowers the tension and raises the looper).

``"pid"`` (Figure 3)
    Angle PID on the ATR input, tension PI on the ASR input::

        Delta T_u_ref = -(kp_theta * dtheta + ki_theta * q + kd_theta * omega)
        Delta V_R_ref = +(kp_sigma * dsigma + ki_sigma * p)

``"pid-swapped"``
    The pairing swapped: tension PI on the ATR input, angle PID on the ASR input::

        Delta T_u_ref = -(kp_sigma * dsigma + ki_sigma * p)
        Delta V_R_ref = -(kp_theta * dtheta + ki_theta * q + kd_theta * omega)

``"pid-angle-only"``
    No tension measurement. The LTCB (looper torque calculation block) sets the torque that
    balances the load at ``sigma_r``; linearised, that is the fixed gain
    ``k_ltcb = dT_load/dtheta = -A[2, 1] / A[2, 5]`` (kN*m/deg) on ``dtheta``, read off the model.
    The angle is held by a PI on the ASR input; ``p`` is not fed back::

        Delta T_u_ref = +k_ltcb * dtheta
        Delta V_R_ref = -(kp_theta * dtheta + ki_theta * q)

Tuning procedure (:func:`tune_pid`)
-----------------------------------
The procedure is deterministic: a fixed start, a fixed simplex method, fixed tolerances, and no
random numbers; two runs on the same model return identical gains.

1. Model. The nominal linear model ``(A, B)`` of eq (21) with unit reference steps
   ``r = [d theta_r (deg), d sigma_r (MPa)]``: the regulators act on the errors
   ``theta - theta_r`` and ``sigma - sigma_r`` and the integrators follow
   ``q' = dtheta - r_theta`` and ``p' = dsigma - r_sigma``, so
   ``x' = (A + B K) x + (F - B K E) r``, with ``E r`` placing ``r`` in the ``theta`` and ``sigma``
   rows and ``F r`` placing ``-r`` in the ``q`` and ``p`` rows. No trim feed-forward is modelled
   and no disturbance scenario is ever used. The one exception is the LTCB of
   ``"pid-angle-only"``: it computes the load torque at the *measured* angle, so in the step model
   its gain acts on ``theta``, not on ``theta - theta_r`` (acting on the error, a ``theta_r`` step
   would kick the torque the wrong way and leave ``sigma`` off ``sigma_r`` for good). In
   ``u0 = K x`` with ``x`` taken about the trim at the current references the two agree, provided
   the trim torque ``T_u*`` is that of the current ``theta_r`` (``T_u* + k_ltcb (theta -
   theta_r) ~ T_load(theta, sigma_r)``). An integrator state the scheme does not feed back (``p``
   in ``"pid-angle-only"``) is a pure integrator at ``s = 0`` that nothing depends on; it is
   dropped before the analysis and ``PidTuning.poles`` are those of the remaining states.
2. Cost. ITAE, ``sum over steps and errors of integral_0^T t |e(t)| dt``, of a 1 deg ``theta_r``
   step and, where tension is fed back, a 1 MPa ``sigma_r`` step; the errors are ``theta -
   theta_r`` (deg) and ``sigma - sigma_r`` (MPa), both in every step. (``"pid-angle-only"`` has no
   ``sigma_r`` step: without a tension measurement its tension follows ``sigma_r`` only through
   the LTCB's feed-forward, which a state-feedback K cannot express.) The responses are exact
   samples of the linear model: the closed loop is discretised with the matrix exponential
   ``Phi = expm(Acl dt)`` (``horizon_s = 3`` s at ``dt_s = 1`` ms by default; see :func:`_expm`
   for why it is not scipy's routine) and the integral is the trapezoid rule on those samples.
3. Constraints. A gain set is feasible when
   (a) every closed-loop pole has a real part between ``-1000`` 1/s and ``-1 / horizon_s``: every
   mode decays by at least ``e`` within the horizon, so the finite-horizon ITAE cannot hide a
   slow, nearly cancelled mode (without this bound the angle PI of ``"pid-angle-only"``, whose
   plant is already type 1 once the LTCB cancels the looper stiffness, lets its integral action
   fade to a pole near ``-0.01`` 1/s);
   (b) every tuned gain lies in ``[1e-5, 1e2]`` in its paper unit;
   (c) at every plant input whose loop has tuned gains, the loop broken there with the other loop
   closed has an input sensitivity peak ``Ms = max_w |1 / (1 + L(j w))| <= 2``.
   Ms is chosen over separate gain and phase margins because one number bounds both (``Ms <= 2``
   guarantees a gain margin of at least 6 dB and a phase margin of at least 29 deg), it also
   catches a near-approach of ``-1`` away from the crossovers, which the lightly damped
   looper/tension mode (open loop ``-1.15 +- 18.1j`` 1/s on eq (21)) makes likely, and it stays
   well defined when a loop has several crossovers or is conditionally stable. ``Ms`` is
   evaluated on 601 log-spaced frequencies from 1e-2 to 1e4 rad/s and refined twice on 41-point
   grids around the four largest grid peaks. In ``"pid-angle-only"`` the ATR loop carries only
   the fixed LTCB gain, which by design cancels the looper stiffness; its ``Ms`` is reported
   (``ms_atr_ltcb_reported``) but not enforced, since no tuned gain sits in that loop (on eq (21)
   a scan of the two ASR gains found no stabilising pair that brings it below 2.25).
4. Search. Nelder-Mead over ``log10`` of the tuned gains within the bounds of (b), from the
   fixed starting gains of :data:`PID_START_GAINS` (if these are infeasible on the given model,
   all are halved until they are feasible, at most 30 times, else SynthesisError). Infeasible
   points cost ``1e9 (1 + violation)``, more than any feasible point. The search runs three
   times, each from the best point so far with an axis-aligned initial simplex of 1, 0.3 and 0.1
   decades (``xatol = 1e-3`` decades, ``fatol = 1e-7``, at most 1000 evaluations each): the
   first, wide simplex leaves the local minimum near the start (on eq (21) the Figure-3 scheme
   has one with a slow tension integral and over five times the ITAE), the later ones polish.
   On eq (21) the ``"pid"`` result is within 0.03 % of the ITAE a long differential-evolution
   run reaches. Cost: about 1000-1500 evaluations, a few seconds per scheme.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from millsim.errors import SynthesisError

PID_SCHEMES = ("pid", "pid-swapped", "pid-angle-only")

MS_LIMIT = 2.0  # peak input sensitivity at each tuned plant input
POLE_SPEED_LIMIT_PER_S = 1000.0  # no closed-loop pole faster than -1000 1/s
GAIN_BOUNDS = (1e-5, 1e2)  # every tuned gain, in its paper unit

_Q, _TH, _OM, _P, _SG, _TU, _VR = range(7)
_ATR, _ASR = 0, 1
_INPUT_LABELS = ("atr", "asr")
_N_STATES, _N_INPUTS = 7, 2

_MS_LOG_GRID = np.linspace(-2.0, 4.0, 601)  # log10 rad/s
_MS_GRID = 10.0**_MS_LOG_GRID
_MS_PEAKS_REFINED = 4
_MS_REFINE_LEVELS = 2
_MS_REFINE_POINTS = 41
_MS_UNIT = np.linspace(0.0, 1.0, _MS_REFINE_POINTS)
_EXPM_SCALED_NORM = 0.5
_EXPM_TERMS = 16
_INFEASIBLE_COST = 1e9
_MAX_BACKOFFS = 30
_NM_SIMPLEX_STEPS_DECADES = (1.0, 0.3, 0.1)
_NM_OPTIONS = {"maxfev": 1000, "xatol": 1e-3, "fatol": 1e-7, "adaptive": False}


@dataclass(frozen=True)
class _Term:
    """One gain entry of K: ``K[row, col] = sign * gains[name]``."""

    name: str
    row: int
    col: int
    sign: float


@dataclass(frozen=True)
class _Scheme:
    """Structure of one PID scheme and the experiments it is tuned on."""

    tuned: tuple[_Term, ...]
    fixed: tuple[_Term, ...]
    steps: tuple[int, ...]  # stepped references: 0 = theta_r, 1 = sigma_r
    errors: tuple[int, ...]  # state indices whose error enters the ITAE
    unused: tuple[int, ...]  # integrator states the scheme does not feed back


_SCHEMES = {
    "pid": _Scheme(
        tuned=(
            _Term("kp_theta_knm_per_deg", _ATR, _TH, -1.0),
            _Term("ki_theta_knm_per_deg_s", _ATR, _Q, -1.0),
            _Term("kd_theta_knm_s_per_deg", _ATR, _OM, -1.0),
            _Term("kp_sigma_cm_s_per_mpa", _ASR, _SG, +1.0),
            _Term("ki_sigma_cm_s_per_mpa_s", _ASR, _P, +1.0),
        ),
        fixed=(),
        steps=(0, 1),
        errors=(_TH, _SG),
        unused=(),
    ),
    "pid-swapped": _Scheme(
        tuned=(
            _Term("kp_sigma_knm_per_mpa", _ATR, _SG, -1.0),
            _Term("ki_sigma_knm_per_mpa_s", _ATR, _P, -1.0),
            _Term("kp_theta_cm_s_per_deg", _ASR, _TH, -1.0),
            _Term("ki_theta_cm_s_per_deg_s", _ASR, _Q, -1.0),
            _Term("kd_theta_cm_per_deg", _ASR, _OM, -1.0),
        ),
        fixed=(),
        steps=(0, 1),
        errors=(_TH, _SG),
        unused=(),
    ),
    "pid-angle-only": _Scheme(
        tuned=(
            _Term("kp_theta_cm_s_per_deg", _ASR, _TH, -1.0),
            _Term("ki_theta_cm_s_per_deg_s", _ASR, _Q, -1.0),
        ),
        fixed=(_Term("k_ltcb_knm_per_deg", _ATR, _TH, +1.0),),
        steps=(0,),
        errors=(_TH, _SG),
        unused=(_P,),
    ),
}

# Round hand-picked gains, feasible on eq (21) (the swapped pairing has a narrow feasible set).
PID_START_GAINS = {
    "pid": {
        "kp_theta_knm_per_deg": 0.3,
        "ki_theta_knm_per_deg_s": 0.3,
        "kd_theta_knm_s_per_deg": 0.03,
        "kp_sigma_cm_s_per_mpa": 0.3,
        "ki_sigma_cm_s_per_mpa_s": 1.0,
    },
    "pid-swapped": {
        "kp_sigma_knm_per_mpa": 0.01,
        "ki_sigma_knm_per_mpa_s": 0.2,
        "kp_theta_cm_s_per_deg": 0.1,
        "ki_theta_cm_s_per_deg_s": 0.2,
        "kd_theta_cm_per_deg": 0.001,
    },
    "pid-angle-only": {
        "kp_theta_cm_s_per_deg": 0.05,
        "ki_theta_cm_s_per_deg_s": 0.01,
    },
}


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


@dataclass(frozen=True)
class _Problem:
    """The reduced reference-step model of one scheme on one model.

    ``x' = (A + B K) x + (F - B (K * on_error) E) r`` for the stepped references ``r``: the
    regulator terms act on errors, the LTCB on the measured angle (``on_error`` is 0 there).
    ``rows`` pick the tracked states of the reduced state, whose errors are ``x[rows] - D r``.
    """

    scheme: _Scheme
    A: np.ndarray
    B: np.ndarray
    keep: np.ndarray
    E: np.ndarray
    F: np.ndarray
    rows: np.ndarray
    D: np.ndarray
    on_error: np.ndarray


@dataclass(frozen=True)
class _Evaluation:
    """Feasibility and cost of one gain set."""

    cost: float
    itae: float
    violation: float
    ms: dict[str, float]
    poles: np.ndarray


def _scheme(name):
    """Return the structure of scheme ``name`` or raise SynthesisError."""
    if name not in _SCHEMES:
        expected = ", ".join(PID_SCHEMES)
        raise SynthesisError(f"controller: unknown scheme {name!r}; expected one of {expected}")
    return _SCHEMES[name]


def pid_gain_matrix(scheme, gains):
    """Assemble the structured 2x7 gain matrix of a PID scheme.

    Parameters
    ----------
    scheme : str
        One of :data:`PID_SCHEMES`.
    gains : mapping of str to float
        Gain magnitudes named as in :data:`PID_START_GAINS`; ``"pid-angle-only"`` also needs
        ``k_ltcb_knm_per_deg``. The scheme's signs are applied here.

    Returns
    -------
    numpy.ndarray
        K, shape (2, 7), in paper units, zero outside the scheme's structure.

    Raises
    ------
    SynthesisError
        For an unknown scheme, a missing or unexpected gain, or a non-finite gain.
    """
    spec = _scheme(scheme)
    terms = spec.tuned + spec.fixed
    names = {term.name for term in terms}
    missing = sorted(names - set(gains))
    extra = sorted(set(gains) - names)
    if missing or extra:
        raise SynthesisError(
            f"controller: gains for scheme {scheme!r} must be exactly {sorted(names)}; "
            f"missing {missing}, unexpected {extra}"
        )
    K = np.zeros((_N_INPUTS, _N_STATES))
    for term in terms:
        value = float(gains[term.name])
        if not np.isfinite(value):
            raise SynthesisError(f"controller: gain {term.name} = {value} is not finite")
        K[term.row, term.col] = term.sign * value
    return K


def ltcb_gain(A):
    """Linearised LTCB gain ``dT_load/dtheta`` in kN*m/deg, read off the model.

    Parameters
    ----------
    A : array_like
        Augmented paper-unit system matrix, shape (7, 7).

    Returns
    -------
    float
        ``-A[2, 1] / A[2, 5]``: ``A[omega, theta] = -(dT_load/dtheta)/J``, ``A[omega, T_u] = 1/J``.

    Raises
    ------
    SynthesisError
        When ``A[2, 5]`` is zero.
    """
    A = np.asarray(A, dtype=float)
    if A[_OM, _TU] == 0.0:
        raise SynthesisError("controller: A[2, 5] (looper torque gain) = 0; no LTCB gain")
    return float(-A[_OM, _TH] / A[_OM, _TU])


def pid_start_gains(A, scheme):
    """The fixed starting gains of a scheme, with the LTCB gain of ``A`` where the scheme has one.

    Parameters
    ----------
    A : array_like
        Augmented paper-unit system matrix, shape (7, 7).
    scheme : str
        One of :data:`PID_SCHEMES`.

    Returns
    -------
    dict of str to float
        Gains accepted by :func:`pid_gain_matrix` (before any halving :func:`tune_pid` applies).
    """
    _scheme(scheme)
    return {**PID_START_GAINS[scheme], **_fixed_gains(scheme, A)}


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
    prob = _problem(*_check_model(A, B, horizon_s, dt_s), _scheme(scheme))
    Kr = pid_gain_matrix(scheme, gains)[:, prob.keep]
    if np.linalg.eigvals(prob.A + prob.B @ Kr).real.max() >= 0.0:
        return float("inf")
    return _itae(prob, Kr, horizon_s, dt_s)


def tune_pid(A, B, scheme="pid", *, horizon_s=3.0, dt_s=1e-3):
    """Tune a section-4.1 PID scheme on the nominal linear model (procedure in the module doc).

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
    spec = _scheme(scheme)
    A, B = _check_model(A, B, horizon_s, dt_s)
    prob = _problem(A, B, spec)
    fixed = _fixed_gains(scheme, A)
    x0 = _feasible_start(scheme, prob, fixed, horizon_s, dt_s)
    gains = _full_gains(spec, _search(prob, scheme, x0, fixed, horizon_s, dt_s), fixed)
    K = pid_gain_matrix(scheme, gains)
    ev = _evaluate(prob, K, horizon_s, dt_s)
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
    if A.shape != (_N_STATES, _N_STATES) or B.shape != (_N_STATES, _N_INPUTS):
        raise SynthesisError(f"controller: A, B must be 7x7 and 7x2; got {A.shape} and {B.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise SynthesisError("controller: A or B has a non-finite entry")
    if not (horizon_s > 0.0 and dt_s > 0.0 and horizon_s / dt_s >= 10.0):
        raise SynthesisError(f"controller: horizon_s = {horizon_s}, dt_s = {dt_s}; need 0 < 10 dt_s <= horizon_s")
    return A, B


def _problem(A, B, spec):
    """Drop the scheme's unused integrator states and build the reference-step model."""
    keep = np.array([i for i in range(_N_STATES) if i not in spec.unused])
    for i in spec.unused:
        if np.any(A[keep, i] != 0.0):
            raise SynthesisError(f"controller: state {i} is not a pure integrator in A")
    steps = list(spec.steps)
    E = np.zeros((_N_STATES, 2))
    E[[_TH, _SG], [0, 1]] = 1.0
    F = np.zeros((_N_STATES, 2))
    F[[_Q, _P], [0, 1]] = -1.0
    rows = np.array([int(np.flatnonzero(keep == i)[0]) for i in spec.errors])
    E, F = E[keep][:, steps], F[keep][:, steps]
    on_error = np.ones((_N_INPUTS, _N_STATES))
    for term in spec.fixed:
        on_error[term.row, term.col] = 0.0
    return _Problem(spec, A[np.ix_(keep, keep)], B[keep], keep, E, F, rows, E[rows], on_error[:, keep])


def _full_gains(spec, log_gains, fixed):
    """Map log10 tuned gains plus fixed gains to a named dict."""
    gains = {term.name: float(10.0**v) for term, v in zip(spec.tuned, log_gains)}
    gains.update(fixed)
    return gains


def _fixed_gains(scheme, A):
    """Gains the scheme does not tune, computed from the model."""
    return {"k_ltcb_knm_per_deg": ltcb_gain(A)} if scheme == "pid-angle-only" else {}


def _expm(M):
    """Matrix exponential by scaling and squaring of a 16-term Taylor series (numpy only).

    After scaling to ``||M / 2^s||_1 <= 1/2`` the truncation error is below 1e-17, so the result
    agrees with ``scipy.linalg.expm`` to rounding. It is used instead of scipy's because that
    routes through scipy's own OpenBLAS, whose thread pool contends with numpy's: on a busy
    two-core machine one 7x7 call was measured at 15 ms against 0.05 ms here.
    """
    norm = float(np.abs(M).sum(axis=0).max())
    squarings = max(0, int(np.ceil(np.log2(norm / _EXPM_SCALED_NORM)))) if norm > 0.0 else 0
    X = M / 2.0**squarings
    term = np.eye(M.shape[0])
    result = term.copy()
    for k in range(1, _EXPM_TERMS + 1):
        term = term @ X / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def _step_errors(prob, Kr, horizon_s, dt_s):
    """Exact sampled errors of the unit reference steps, shape (N+1, n_steps, n_err).

    ``e_k = C Phi^k (x_0 - x_ss) + C x_ss - D r`` with ``Phi = expm(Acl dt)`` and ``x_0 = 0``.
    Writing ``k = m j + i``, the rows ``C Phi^i`` (``i < m``) and the block states
    ``Phi^(m j) (x_0 - x_ss)`` are each stacked by doubling, and one product gives every sample.
    """
    n_samples = int(round(horizon_s / dt_s)) + 1
    Acl = prob.A + prob.B @ Kr
    x_ss = -np.linalg.solve(Acl, prob.F - prob.B @ ((Kr * prob.on_error) @ prob.E))
    n, n_steps, n_err = Acl.shape[0], x_ss.shape[1], len(prob.rows)
    m = 1 << int(np.ceil(0.5 * np.log2(n_samples)))
    n_blocks = -(-n_samples // m)
    rows, power = np.eye(n)[prob.rows], _expm(Acl * dt_s)
    while rows.shape[0] < m * n_err:
        rows, power = np.concatenate([rows, rows @ power]), power @ power
    states = -x_ss
    while states.shape[1] < n_blocks * n_steps:
        states, power = np.concatenate([states, power @ states], axis=1), power @ power
    samples = (rows @ states[:, : n_blocks * n_steps]).reshape(m, n_err, n_blocks, n_steps)
    samples = samples.transpose(2, 0, 3, 1).reshape(m * n_blocks, n_steps, n_err)[:n_samples]
    return samples + (x_ss[prob.rows] - prob.D).T[None]


def _itae(prob, Kr, horizon_s, dt_s):
    """Trapezoid ITAE of the sampled step errors, summed over steps and errors."""
    errors = np.abs(_step_errors(prob, Kr, horizon_s, dt_s))
    errors = errors.reshape(errors.shape[0], -1).sum(axis=1)
    t = np.arange(errors.shape[0]) * dt_s
    weights = np.full(errors.shape[0], dt_s)
    weights[[0, -1]] *= 0.5
    return float(np.sum(weights * t * errors))


def _sensitivity(mu, lam, omegas):
    """``|S(j w)| = prod |j w - mu_k| / |j w - lam_k|`` on an array of frequencies."""
    s = 1j * np.asarray(omegas)[:, None]
    return np.abs(np.prod((s - mu[None, :]) / (s - lam[None, :]), axis=1))


def _peak_sensitivity(A, B, Kr, i, lam):
    """Ms at plant input ``i`` with the other loop closed, by grid search and local regridding.

    With ``L_i = -K_i (sI - A_j)^-1 B_i`` and ``A_j = A + B_j K_j`` (loop ``j`` closed), the
    determinant identity ``1 + L_i = det(sI - A - B K) / det(sI - A_j)`` gives
    ``S_i = 1 / (1 + L_i)`` as a ratio of pole products (``lam`` are the poles of ``A + B K``).
    """
    j = 1 - i
    mu = np.linalg.eigvals(A + np.outer(B[:, j], Kr[j]))
    s = _sensitivity(mu, lam, _MS_GRID)
    best = float(s.max())
    interior = np.flatnonzero((s[1:-1] >= s[:-2]) & (s[1:-1] >= s[2:])) + 1
    peaks = interior[np.argsort(s[interior])[::-1][:_MS_PEAKS_REFINED]]
    lo, hi = _MS_LOG_GRID[peaks - 1], _MS_LOG_GRID[peaks + 1]
    for _ in range(_MS_REFINE_LEVELS):
        grid = lo[:, None] + (hi - lo)[:, None] * _MS_UNIT[None, :]
        local = _sensitivity(mu, lam, 10.0 ** grid.ravel()).reshape(grid.shape)
        best = max(best, float(local.max(initial=0.0)))
        m = np.argmax(local, axis=1)
        rows = np.arange(len(m))
        lo = grid[rows, np.maximum(m - 1, 0)]
        hi = grid[rows, np.minimum(m + 1, _MS_REFINE_POINTS - 1)]
    return best


def _tuned_inputs(spec):
    """Plant inputs whose loop carries at least one tuned gain."""
    return sorted({term.row for term in spec.tuned})


def _evaluate(prob, K, horizon_s, dt_s):
    """Constraint violation, Ms and ITAE of one gain matrix (ITAE only when feasible)."""
    Kr = K[:, prob.keep]
    poles = np.linalg.eigvals(prob.A + prob.B @ Kr)
    slowest, fastest = float(poles.real.max()), float(poles.real.min())
    if slowest >= 0.0:
        violation = 2.0 + slowest
        return _Evaluation(_INFEASIBLE_COST * (1.0 + violation), np.inf, violation, {}, poles)
    violation = max(0.0, slowest + 1.0 / horizon_s) * horizon_s
    violation += max(0.0, -POLE_SPEED_LIMIT_PER_S - fastest) / POLE_SPEED_LIMIT_PER_S
    if violation > 0.0:
        return _Evaluation(_INFEASIBLE_COST * (1.0 + violation), np.inf, violation, {}, poles)
    ms = {_INPUT_LABELS[i]: _peak_sensitivity(prob.A, prob.B, Kr, i, poles) for i in _tuned_inputs(prob.scheme)}
    violation = sum(max(0.0, v - MS_LIMIT) for v in ms.values())
    if violation > 0.0:
        return _Evaluation(_INFEASIBLE_COST * (1.0 + violation), np.inf, violation, ms, poles)
    itae = _itae(prob, Kr, horizon_s, dt_s)
    return _Evaluation(itae, itae, 0.0, ms, poles)


def _feasible_start(scheme, prob, fixed, horizon_s, dt_s):
    """Log10 starting gains: the fixed start, halved until feasible on this model."""
    spec = prob.scheme
    x0 = np.log10([PID_START_GAINS[scheme][term.name] for term in spec.tuned])
    for _ in range(_MAX_BACKOFFS + 1):
        if x0.min() < np.log10(GAIN_BOUNDS[0]):
            break
        K = pid_gain_matrix(scheme, _full_gains(spec, x0, fixed))
        if _evaluate(prob, K, horizon_s, dt_s).violation == 0.0:
            return x0
        x0 = x0 - np.log10(2.0)
    raise SynthesisError(f"controller: no feasible starting gains for scheme {scheme!r}")


def _search(prob, scheme, x0, fixed, horizon_s, dt_s):
    """Nelder-Mead in log10 gain space from ``x0``, restarted with shrinking simplices."""
    spec = prob.scheme

    def cost(x):
        K = pid_gain_matrix(scheme, _full_gains(spec, x, fixed))
        return _evaluate(prob, K, horizon_s, dt_s).cost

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
    """The enforced margins of a feasible evaluation, named with units."""
    out = {f"ms_{label}": value for label, value in ev.ms.items()}
    out["ms_limit"] = MS_LIMIT
    out["slowest_pole_real_per_s"] = float(ev.poles.real.max())
    out["slowest_pole_limit_per_s"] = -1.0 / horizon_s
    out["fastest_pole_real_per_s"] = float(ev.poles.real.min())
    out["fastest_pole_limit_per_s"] = -POLE_SPEED_LIMIT_PER_S
    if prob.scheme.fixed:
        Kr = K[:, prob.keep]
        out["ms_atr_ltcb_reported"] = _peak_sensitivity(prob.A, prob.B, Kr, _ATR, ev.poles)
    return out
