"""The LTI tools of the PID tuning against scipy: the matrix exponential and exact sampled responses."""

import numpy as np
import scipy.linalg

from millsim.control.lti import expm, sampled_free_response


def _looper_closed_loop():
    """A stable 7-state matrix with the spread of eq (21)'s closed loops (poles from -0.3 to -300 1/s)."""
    rng = np.random.default_rng(5)
    V = rng.standard_normal((7, 7))
    return V @ np.diag([-0.3, -1.2, -4.0, -18.0, -60.0, -150.0, -300.0]) @ np.linalg.inv(V)


def test_expm_agrees_with_scipy_to_rounding():
    A = _looper_closed_loop()
    for dt in (1e-3, 0.05, 1.0):
        want = scipy.linalg.expm(A * dt)
        np.testing.assert_allclose(expm(A * dt), want, rtol=1e-12, atol=1e-13 * np.abs(want).max())
    assert np.array_equal(expm(np.zeros((3, 3))), np.eye(3))


def test_sampled_free_response_is_the_recursion_x_next_equals_phi_x():
    A, dt = _looper_closed_loop(), 1e-3
    x0 = np.random.default_rng(6).standard_normal((7, 3))
    rows = np.array([1, 4])
    got = sampled_free_response(A, x0, rows, 3001, dt)
    phi, x, want = scipy.linalg.expm(A * dt), x0.copy(), []
    for _ in range(3001):
        want.append(x[rows].T)
        x = phi @ x
    want = np.array(want)
    assert got.shape == (3001, 3, 2)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-10 * np.abs(want).max())
