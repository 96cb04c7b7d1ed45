"""The section-4.1 PID baselines: structure, tuning procedure and margins on the eq (21) model.

Every check that repeats what :mod:`millsim.control.pid` (with :mod:`millsim.control.lti`) computes does
so by another route: the step responses by a plain zero-order-hold recursion with ``scipy.linalg.expm``, the sensitivity
peaks by a dense sweep of the loop transfer ``-K_i (jwI - A - B_j K_j)^-1 B_i``.
"""

import numpy as np
import pytest
import scipy.linalg

from millsim.control.pid import PID_SCHEMES, PidTuning, pid_itae, tune_pid
from millsim.control.pid_schemes import pid_gain_matrix, pid_start_gains
from millsim.errors import SynthesisError

Q, TH, OM, P, SG, TU, VR = range(7)
ATR, ASR = 0, 1
HORIZON_S, DT_S = 3.0, 1e-3
MS_LIMIT = 2.0
OMEGAS = np.logspace(-3.0, 5.0, 40001)


def _eq21_model():
    A = np.zeros((7, 7))
    A[Q, TH] = A[TH, OM] = A[P, SG] = 1.0
    A[OM, [TH, SG, TU]] = [-97.3, -153.0, 332.0]
    A[SG, [OM, SG, VR]] = [1.52, -3.27, -21.7]
    A[TU, TU], A[VR, VR] = -100.0, -25.0
    B = np.zeros((7, 2))
    B[TU, ATR], B[VR, ASR] = 100.0, 25.0
    return A, B


A21, B21 = _eq21_model()


@pytest.fixture(scope="module")
def tunings():
    return {scheme: tune_pid(A21, B21, scheme) for scheme in PID_SCHEMES}


def _live_states(scheme):
    """States that take part in the loop: angle-only never feeds back p, a pure integrator."""
    return [i for i in range(7) if not (scheme == "pid-angle-only" and i == P)]


def _tuned_inputs(scheme):
    return [ASR] if scheme == "pid-angle-only" else [ATR, ASR]


def _loop_ms(A, B, K, i):
    """Peak of |1/(1 + L_i(jw))|, L_i the loop broken at input i with the other loop closed."""
    j = 1 - i
    Aj = A + np.outer(B[:, j], K[j])
    M = 1j * OMEGAS[:, None, None] * np.eye(7) - Aj
    rhs = np.broadcast_to(B[:, i].astype(complex), (len(OMEGAS), 7))[..., None]
    L = -(np.linalg.solve(M, rhs)[..., 0] @ K[i])
    return float(np.max(np.abs(1.0 / (1.0 + L))))


def _step_response(K, scheme, r):
    """theta - theta_r and sigma - sigma_r after a reference step r, by a plain ZOH recursion.

    The regulators act on errors; the LTCB of the angle-only scheme on the measured angle.
    """
    E = np.zeros((7, 2))
    E[TH, 0] = E[SG, 1] = 1.0
    F = np.zeros((7, 2))
    F[Q, 0] = F[P, 1] = -1.0
    K_on_error = K.copy()
    if scheme == "pid-angle-only":
        K_on_error[ATR, TH] = 0.0
    keep = _live_states(scheme)
    Acl = (A21 + B21 @ K)[np.ix_(keep, keep)]
    b = ((F - B21 @ K_on_error @ E) @ r)[keep]
    n = len(keep)
    big = scipy.linalg.expm(np.block([[Acl, b[:, None]], [np.zeros((1, n + 1))]]) * DT_S)
    phi, gamma = big[:n, :n], big[:n, n]
    x = np.zeros(n)
    out = []
    for _ in range(int(round(HORIZON_S / DT_S)) + 1):
        out.append([x[keep.index(TH)] - r[0], x[keep.index(SG)] - r[1]])
        x = phi @ x + gamma
    return np.arange(len(out)) * DT_S, np.array(out)


def _itae_by_recursion(K, scheme):
    steps = [np.eye(2)[0]] if scheme == "pid-angle-only" else [np.eye(2)[0], np.eye(2)[1]]
    total = 0.0
    for r in steps:
        t, e = _step_response(K, scheme, r)
        y = t * np.abs(e).sum(axis=1)
        total += DT_S * (y.sum() - 0.5 * (y[0] + y[-1]))
    return total


@pytest.mark.parametrize("scheme", PID_SCHEMES)
def test_tuned_closed_loop_is_stable_within_the_pole_bounds(tunings, scheme):
    tuning = tunings[scheme]
    assert isinstance(tuning, PidTuning) and tuning.scheme == scheme
    keep = _live_states(scheme)
    poles = np.linalg.eigvals((A21 + B21 @ tuning.K)[np.ix_(keep, keep)])
    assert poles.real.max() <= -1.0 / HORIZON_S + 1e-9
    assert poles.real.min() >= -1000.0
    np.testing.assert_allclose(np.sort_complex(poles), tuning.poles, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("scheme", PID_SCHEMES)
def test_tuned_loops_meet_the_sensitivity_peak_by_an_independent_sweep(tunings, scheme):
    tuning = tunings[scheme]
    for i in _tuned_inputs(scheme):
        ms = _loop_ms(A21, B21, tuning.K, i)
        assert ms <= MS_LIMIT * (1.0 + 1e-4), f"input {i}: Ms = {ms}"
        assert ms == pytest.approx(tuning.robustness[("ms_atr", "ms_asr")[i]], rel=1e-4)
    assert tuning.robustness["ms_limit"] == MS_LIMIT


def test_angle_only_reports_the_ltcb_loop_it_does_not_enforce(tunings):
    tuning = tunings["pid-angle-only"]
    assert "ms_atr" not in tuning.robustness
    ms = _loop_ms(A21, B21, tuning.K, ATR)
    assert ms == pytest.approx(tuning.robustness["ms_atr_ltcb_reported"], rel=1e-4)


@pytest.mark.parametrize("scheme", PID_SCHEMES)
def test_reported_itae_matches_a_plain_recursion_and_beats_the_start(tunings, scheme):
    tuning = tunings[scheme]
    assert tuning.itae == pytest.approx(_itae_by_recursion(tuning.K, scheme), rel=1e-8)
    start = pid_start_gains(A21, scheme)
    start_itae = _itae_by_recursion(pid_gain_matrix(scheme, start), scheme)
    assert pid_itae(A21, B21, scheme, start) == pytest.approx(start_itae, rel=1e-8)
    assert tuning.itae < 0.9 * start_itae


def test_tuning_is_deterministic(tunings):
    again = tune_pid(A21, B21, "pid")
    assert np.array_equal(again.K, tunings["pid"].K)
    assert again.gains == tunings["pid"].gains
    assert again.itae == tunings["pid"].itae


def test_gain_matrix_structure_follows_each_scheme(tunings):
    allowed = {
        "pid": {(ATR, Q), (ATR, TH), (ATR, OM), (ASR, P), (ASR, SG)},
        "pid-swapped": {(ATR, P), (ATR, SG), (ASR, Q), (ASR, TH), (ASR, OM)},
        "pid-angle-only": {(ATR, TH), (ASR, Q), (ASR, TH)},
    }
    for scheme, cells in allowed.items():
        K = tunings[scheme].K
        assert K.shape == (2, 7)
        assert {tuple(c) for c in np.argwhere(K != 0.0)} <= cells
        assert all(K[c] != 0.0 for c in cells if c[1] != OM), scheme
    assert tunings["pid-angle-only"].K[ATR, TH] == pytest.approx(97.3 / 332.0)
    assert tunings["pid-angle-only"].gains["k_ltcb_knm_per_deg"] == pytest.approx(97.3 / 332.0)


def test_gain_matrix_places_named_gains_with_the_scheme_signs():
    K = pid_gain_matrix(
        "pid",
        {
            "kp_theta_knm_per_deg": 1.0,
            "ki_theta_knm_per_deg_s": 2.0,
            "kd_theta_knm_s_per_deg": 3.0,
            "kp_sigma_cm_s_per_mpa": 4.0,
            "ki_sigma_cm_s_per_mpa_s": 5.0,
        },
    )
    expected = np.zeros((2, 7))
    expected[ATR, [Q, TH, OM]] = [-2.0, -1.0, -3.0]
    expected[ASR, [P, SG]] = [5.0, 4.0]
    np.testing.assert_array_equal(K, expected)


def test_figure3_pid_settles_a_one_degree_angle_step_within_the_horizon(tunings):
    t, e = _step_response(tunings["pid"].K, "pid", np.array([1.0, 0.0]))
    outside = np.flatnonzero((np.abs(e[:, 0]) > 0.02) | (np.abs(e[:, 1]) > 0.02))
    settle_s = t[outside[-1] + 1]
    assert settle_s < 0.5 * HORIZON_S, f"settles at {settle_s} s"
    assert np.abs(e[-1]).max() < 1e-3


def test_unknown_scheme_is_refused_with_one_line():
    message = "controller: unknown scheme 'foo'; expected one of pid, pid-swapped, pid-angle-only"
    with pytest.raises(SynthesisError) as excinfo:
        tune_pid(A21, B21, "foo")
    assert str(excinfo.value) == message
    with pytest.raises(SynthesisError, match="unknown scheme 'foo'"):
        pid_gain_matrix("foo", {})


def test_bad_gains_and_bad_models_are_refused():
    with pytest.raises(SynthesisError, match="missing"):
        pid_gain_matrix("pid-angle-only", {"kp_theta_cm_s_per_deg": 1.0})
    with pytest.raises(SynthesisError, match="7x7 and 7x2"):
        tune_pid(A21[:6, :6], B21[:6], "pid")
