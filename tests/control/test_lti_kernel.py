"""The compiled twins of the PID tuning's figures against their numpy references in millsim.control.lti."""

import numpy as np
import pytest

from millsim.control import lti, lti_kernel


def _closed_loop(seed, poles):
    """A stable matrix with the given real poles and a pair ``-1.15 +- 18.1j`` (eq (21)'s lightly damped mode)."""
    rng = np.random.default_rng(seed)
    n = len(poles) + 2
    V = rng.standard_normal((n, n))
    D = np.zeros((n, n))
    D[:2, :2] = [[-1.15, 18.1], [-18.1, -1.15]]
    D[2:, 2:] = np.diag(poles)
    return V @ D @ np.linalg.inv(V)


@pytest.mark.parametrize(("dt", "atol"), [(1e-3, 1e-14), (0.05, 1e-12), (1.0, 1e-10)])
def test_expm_is_the_numpy_expm_to_rounding(dt, atol):
    A = _closed_loop(1, [-0.3, -4.0, -60.0, -300.0, -900.0]) * dt
    want = lti.expm(A)
    # squaring magnifies the rounding of the scaled series (a different order of sums) with each squaring
    # of a matrix of norm 1e3 dt
    np.testing.assert_allclose(lti_kernel.expm(A, 0.5, 16), want, rtol=0.0, atol=atol * np.abs(want).max())
    assert np.array_equal(lti_kernel.expm(np.zeros((3, 3)), 0.5, 16), np.eye(3))


@pytest.mark.parametrize("n_samples", [3001, 1000, 11])
def test_weighted_abs_response_reduces_the_sampled_free_response(n_samples):
    A, dt = _closed_loop(2, [-0.3, -4.0, -60.0, -300.0, -900.0]), 1e-3
    rng = np.random.default_rng(3)
    x0, rows = rng.standard_normal((7, 2)), np.array([1, 4])
    offset = rng.standard_normal((2, 2))
    weights = rng.uniform(0.0, 1.0, n_samples)
    samples = lti.sampled_free_response(A, x0, rows, n_samples, dt)
    want = float(np.sum(weights * np.abs(samples + offset[None]).sum(axis=(1, 2))))
    m = 1 << int(np.ceil(0.5 * np.log2(n_samples)))
    blocks = np.zeros(m * -(-n_samples // m))
    blocks[:n_samples] = weights
    got = lti_kernel.weighted_abs_response(A, x0, rows, offset, dt, blocks.reshape(-1, m))
    assert got == pytest.approx(want, rel=1e-12)


def test_sensitivity_peaks_are_the_numpy_input_sensitivity_peaks():
    rng = np.random.default_rng(4)
    A = _closed_loop(5, [-0.5, -3.0, -25.0, -100.0, -400.0])
    B = rng.standard_normal((7, 2))
    for _ in range(20):
        K = 0.3 * rng.standard_normal((2, 7))
        poles = np.linalg.eigvals(A + B @ K)
        if poles.real.max() >= 0.0:
            continue
        mus = np.array([np.linalg.eigvals(A + np.outer(B[:, 1 - i], K[1 - i])) for i in (0, 1)], dtype=complex)
        got = lti_kernel.sensitivity_peaks(
            mus, poles.astype(complex), lti.MS_LOG_GRID, lti.MS_GRID, lti.MS_UNIT, lti.MS_PEAKS_REFINED, 2
        )
        want = [lti.input_sensitivity_peak(A, B, K, i, poles) for i in (0, 1)]
        np.testing.assert_allclose(got, want, rtol=1e-12)


def test_closed_loops_are_the_numpy_sums_exactly():
    rng = np.random.default_rng(6)
    A, B, K = rng.standard_normal((7, 7)), rng.standard_normal((7, 2)), rng.standard_normal((2, 7))
    loops = lti_kernel.closed_loops(A, B, K, np.array([0, 1]))
    assert np.array_equal(loops[1], A + np.outer(B[:, 1], K[1]))
    assert np.array_equal(loops[2], A + np.outer(B[:, 0], K[0]))
    np.testing.assert_allclose(loops[0], A + B @ K, rtol=1e-15, atol=1e-15)
