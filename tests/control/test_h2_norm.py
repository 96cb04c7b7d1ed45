"""H2 norm by the Lyapunov Gramian against closed forms and a frequency-domain integral."""

import numpy as np
import pytest
import scipy.integrate

from millsim.control.norms import frequency_response, h2_norm
from millsim.errors import SynthesisError


def h2_by_frequency_integral(A, B, C):
    """``sqrt((1/pi) int_0^inf ||G(j w)||_F^2 dw)`` by adaptive quadrature (Parseval), with ``w = tan(phi)``
    so the infinite range becomes ``[0, pi/2)``: a route that shares nothing with the Gramian."""

    def integrand(phi):
        w = np.tan(phi)
        g = frequency_response(A, B, C, omegas=[w])[0]
        return np.sum(np.abs(g) ** 2) / np.cos(phi) ** 2

    moduli = np.abs(np.linalg.eigvals(A))
    breaks = np.arctan(np.sort(moduli))  # the response changes fastest near the pole moduli
    value, _ = scipy.integrate.quad(integrand, 0.0, np.pi / 2, points=breaks, limit=500, epsabs=0.0, epsrel=1e-10)
    return float(np.sqrt(value / np.pi))


def _random_stable_system(seed, n=6, m=3, p=2):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.3) * np.eye(n)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n))


@pytest.mark.parametrize("a", [0.01, 1.0, 300.0])
def test_first_order_lag_has_norm_one_over_sqrt_2a(a):
    # int_0^inf exp(-2 a t) dt = 1 / (2 a)
    assert h2_norm([[-a]], [[1.0]], [[1.0]]) == pytest.approx(1.0 / np.sqrt(2.0 * a), rel=1e-12)


def test_second_order_closed_form():
    # wn^2 / (s^2 + 2 zeta wn s + wn^2) has ||G||_2^2 = wn / (4 zeta)
    zeta, wn = 0.2, 7.0
    A = [[0.0, 1.0], [-(wn**2), -2.0 * zeta * wn]]
    assert h2_norm(A, [[0.0], [wn**2]], [[1.0, 0.0]]) == pytest.approx(np.sqrt(wn / (4.0 * zeta)), rel=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_system_agrees_with_the_frequency_integral(seed):
    A, B, C = _random_stable_system(seed)
    assert h2_norm(A, B, C) == pytest.approx(h2_by_frequency_integral(A, B, C), rel=1e-6)


def test_unstable_system_is_refused():
    with pytest.raises(SynthesisError, match="not Hurwitz"):
        h2_norm([[0.5]], [[1.0]], [[1.0]])
