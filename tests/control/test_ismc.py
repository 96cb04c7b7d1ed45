"""The sampled integral sliding mode (millsim.control.ismc) on the paper's linear looper, eq (23) under
the H-infinity gain of eq (24), discretised exactly (zero-order hold by scipy's expm): what eqs (17) and
(25)-(26) promise, a matched disturbance rejected and an unmatched one left to the nominal controller."""

import numpy as np
import pytest
import scipy.linalg

from millsim.control.ismc import SlidingSurface, sliding_term

DT_S, SECONDS = 1e-3, 4.0
RHO, EPSILON = 1.2, 0.05


def _run(plant, K, *, matched, unmatched, sliding):
    """x' = A x + B (u + matched) + D unmatched from t = 0.5 s, u = K x + u1; returns x (k, 7) and s (k, 2)."""
    A, B, D = plant.A, plant.B, plant.D
    n = A.shape[0]
    big = np.zeros((n + 4, n + 4))
    big[:n, :n], big[:n, n : n + 2], big[:n, n + 2 :] = A, B, D
    step = scipy.linalg.expm(big * DT_S)
    phi, gamma_b, gamma_d = step[:n, :n], step[:n, n : n + 2], step[:n, n + 2 :]
    surface = SlidingSurface(A, B)
    x = np.zeros(n)
    u_nom = np.zeros(2)
    xs, ss = [], []
    for k in range(int(SECONDS / DT_S)):
        on = k * DT_S >= 0.5
        u0 = K @ x
        s = surface.sample(x, u_nom, DT_S) if sliding else np.zeros(2)
        u1 = sliding_term(s, RHO, EPSILON) if sliding else np.zeros(2)
        xs.append(x), ss.append(s)
        x = phi @ x + gamma_b @ (u0 + u1 + on * matched) + gamma_d @ (on * unmatched)
        u_nom = u0  # what reached the actuators (no clamps here) less u1
    return np.array(xs), np.array(ss)


def _deviation_rms(x):
    """RMS of theta (deg) and sigma (MPa) after the disturbance starts."""
    after = x[int(0.5 / DT_S) :]
    return float(np.sqrt(np.mean(after[:, 1] ** 2 + after[:, 4] ** 2)))


def test_a_matched_disturbance_is_rejected(eq23_plant, eq24_gain):
    matched = np.array([0.5, 0.3])  # kN*m on the torque reference, cm/s on the speed reference
    nominal, s_off = _run(eq23_plant, eq24_gain, matched=matched, unmatched=np.zeros(2), sliding=False)
    sliding, s_on = _run(eq23_plant, eq24_gain, matched=matched, unmatched=np.zeros(2), sliding=True)
    assert _deviation_rms(nominal) > 0.05  # the disturbance is felt under H-infinity alone
    assert _deviation_rms(sliding) < 0.2 * _deviation_rms(nominal)
    assert not s_off.any() and np.abs(s_on).max() < 0.1  # the surface is held in the boundary layer


def test_an_unmatched_disturbance_is_left_to_the_nominal_controller(eq23_plant, eq24_gain):
    unmatched = np.array([0.5, -0.4])  # w_omega kN*m, w_xi cm/s
    nominal, _ = _run(eq23_plant, eq24_gain, matched=np.zeros(2), unmatched=unmatched, sliding=False)
    sliding, s = _run(eq23_plant, eq24_gain, matched=np.zeros(2), unmatched=unmatched, sliding=True)
    assert _deviation_rms(nominal) > 0.05
    # eq (17): G D = 0, so the surface moves only by the trapezoidal rule's sampling error (1e-6 here,
    # against 0.04 for the matched disturbance above) and the response stays the nominal controller's
    assert np.abs(s).max() < 1e-5
    np.testing.assert_allclose(sliding, nominal, atol=1e-4 * np.abs(nominal).max())


def test_the_surface_starts_at_zero_and_restarts_after_a_stop(eq23_plant):
    surface = SlidingSurface(eq23_plant.A, eq23_plant.B)
    x = np.arange(7.0)
    assert np.array_equal(surface.sample(x, np.zeros(2), DT_S), np.zeros(2))
    moved = surface.sample(x + 1.0, np.zeros(2), DT_S)
    assert np.abs(moved).max() > 0.0
    surface.stop()
    assert np.array_equal(surface.sample(x + 5.0, np.ones(2), DT_S), np.zeros(2))


def test_the_sliding_term_is_bounded_by_rho():
    s = np.array([30.0, -40.0])
    assert np.linalg.norm(sliding_term(s, RHO, EPSILON)) == pytest.approx(RHO * 50.0 / 50.05)
    assert np.array_equal(sliding_term(np.zeros(2), RHO, EPSILON), np.zeros(2))
