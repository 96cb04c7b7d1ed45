"""The structure of the section-4.1 PID schemes: which gain sits where in the 2x7 state feedback, with which sign.

A PID scheme acts on the augmented deviation state of eq (21) in the paper's units, ``x = [q, theta,
omega, p, sigma, T_u, V_R]``, and returns ``u0 = K x = [Delta T_u_ref (kN*m), Delta V_R_ref (cm/s)]``:
the proportional term sits in the ``theta`` or ``sigma`` column, the integral term in the ``q`` or ``p``
column and the derivative term, taken on the measured ``omega``, in the ``omega`` column. Gains are
non-negative magnitudes named with their units; the signs make each loop a negative feedback on the
nominal model. The schemes are described in the README (section "PID baselines"); ``millsim.control.pid``
tunes them.
"""

from dataclasses import dataclass

import numpy as np

from millsim.errors import SynthesisError

PID_SCHEMES = ("pid", "pid-swapped", "pid-angle-only")

I_Q, I_THETA, I_OMEGA, I_P, I_SIGMA, I_TU, I_VR = range(7)
ATR, ASR = 0, 1
INPUT_LABELS = ("atr", "asr")
N_STATES, N_INPUTS = 7, 2


@dataclass(frozen=True)
class Term:
    """One gain entry of K: ``K[row, col] = sign * gains[name]``."""

    name: str
    row: int
    col: int
    sign: float


@dataclass(frozen=True)
class Scheme:
    """Structure of one PID scheme and the experiments it is tuned on."""

    tuned: tuple[Term, ...]
    fixed: tuple[Term, ...]
    steps: tuple[int, ...]  # stepped references: 0 = theta_r, 1 = sigma_r
    errors: tuple[int, ...]  # state indices whose error enters the ITAE
    unused: tuple[int, ...]  # integrator states the scheme does not feed back


SCHEMES = {
    "pid": Scheme(
        tuned=(
            Term("kp_theta_knm_per_deg", ATR, I_THETA, -1.0),
            Term("ki_theta_knm_per_deg_s", ATR, I_Q, -1.0),
            Term("kd_theta_knm_s_per_deg", ATR, I_OMEGA, -1.0),
            Term("kp_sigma_cm_s_per_mpa", ASR, I_SIGMA, +1.0),
            Term("ki_sigma_cm_s_per_mpa_s", ASR, I_P, +1.0),
        ),
        fixed=(),
        steps=(0, 1),
        errors=(I_THETA, I_SIGMA),
        unused=(),
    ),
    "pid-swapped": Scheme(
        tuned=(
            Term("kp_sigma_knm_per_mpa", ATR, I_SIGMA, -1.0),
            Term("ki_sigma_knm_per_mpa_s", ATR, I_P, -1.0),
            Term("kp_theta_cm_s_per_deg", ASR, I_THETA, -1.0),
            Term("ki_theta_cm_s_per_deg_s", ASR, I_Q, -1.0),
            Term("kd_theta_cm_per_deg", ASR, I_OMEGA, -1.0),
        ),
        fixed=(),
        steps=(0, 1),
        errors=(I_THETA, I_SIGMA),
        unused=(),
    ),
    "pid-angle-only": Scheme(
        tuned=(
            Term("kp_theta_cm_s_per_deg", ASR, I_THETA, -1.0),
            Term("ki_theta_cm_s_per_deg_s", ASR, I_Q, -1.0),
        ),
        fixed=(Term("k_ltcb_knm_per_deg", ATR, I_THETA, +1.0),),
        steps=(0,),
        errors=(I_THETA, I_SIGMA),
        unused=(I_P,),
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


def scheme_of(name):
    """Return the structure of scheme ``name`` or raise SynthesisError."""
    if name not in SCHEMES:
        expected = ", ".join(PID_SCHEMES)
        raise SynthesisError(f"controller: unknown scheme {name!r}; expected one of {expected}")
    return SCHEMES[name]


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
    spec = scheme_of(scheme)
    terms = spec.tuned + spec.fixed
    names = {term.name for term in terms}
    missing = sorted(names - set(gains))
    extra = sorted(set(gains) - names)
    if missing or extra:
        raise SynthesisError(
            f"controller: gains for scheme {scheme!r} must be exactly {sorted(names)}; "
            f"missing {missing}, unexpected {extra}"
        )
    K = np.zeros((N_INPUTS, N_STATES))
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
    if A[I_OMEGA, I_TU] == 0.0:
        raise SynthesisError("controller: A[2, 5] (looper torque gain) = 0; no LTCB gain")
    return float(-A[I_OMEGA, I_THETA] / A[I_OMEGA, I_TU])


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
        Gains accepted by :func:`pid_gain_matrix` (before :func:`millsim.control.pid.tune_pid` halves or doubles
        them for a feasible start).
    """
    scheme_of(scheme)
    return {**PID_START_GAINS[scheme], **fixed_gains(scheme, A)}


def fixed_gains(scheme, A):
    """Gains the scheme does not tune, computed from the model."""
    return {"k_ltcb_knm_per_deg": ltcb_gain(A)} if scheme == "pid-angle-only" else {}
