"""H-infinity norm by Hamiltonian bisection against closed forms and a dense frequency sweep."""

import numpy as np
import pytest

from millsim.control.norms import frequency_response, hinf_norm, peak_gain_sweep
from millsim.errors import SynthesisError

# Dense enough that a peak no sharper than the test systems' is resolved to 1e-3.
SWEEP = np.logspace(-4, 4, 40001)


def _random_stable_system(seed, n=6, m=2, p=3):
    """Random (A, B, C, D) with the spectral abscissa of A shifted to -0.5."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m))


@pytest.mark.parametrize("a", [0.01, 1.0, 250.0])
def test_first_order_lag_has_norm_one_over_a(a):
    assert hinf_norm([[-a]], [[1.0]], [[1.0]]) == pytest.approx(1.0 / a, rel=1e-6)


def test_resonance_peak_is_found_between_poles():
    # wn^2 / (s^2 + 2 zeta wn s + wn^2) peaks at 1 / (2 zeta sqrt(1 - zeta^2)) near w = wn.
    zeta, wn = 0.01, 3.0
    A = [[0.0, 1.0], [-(wn**2), -2.0 * zeta * wn]]
    expected = 1.0 / (2.0 * zeta * np.sqrt(1.0 - zeta**2))
    assert hinf_norm(A, [[0.0], [wn**2]], [[1.0, 0.0]]) == pytest.approx(expected, rel=1e-6)


def test_feedthrough_sets_the_norm_at_infinity():
    # 1/(s+1) - 2 has |G| = 1 at DC and tends to 2 as w grows.
    assert hinf_norm([[-1.0]], [[1.0]], [[1.0]], [[-2.0]]) == pytest.approx(2.0, rel=1e-6)


def test_all_pass_has_unit_norm():
    # (s - 1)/(s + 1) = 1 - 2/(s + 1): every frequency is a crossing of the level 1.
    assert hinf_norm([[-1.0]], [[1.0]], [[-2.0]], [[1.0]]) == pytest.approx(1.0, rel=1e-6)


def test_zero_system_has_zero_norm():
    assert hinf_norm(-np.eye(3), np.zeros((3, 2)), np.ones((1, 3))) == 0.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_stable_system_agrees_with_sweep(seed):
    A, B, C, D = _random_stable_system(seed)
    norm = hinf_norm(A, B, C, D)
    sweep = peak_gain_sweep(A, B, C, D, omegas=SWEEP)
    assert sweep == pytest.approx(norm, rel=1e-3)
    # The sweep is a lower bound of the sup, and the norm lies within 2 rtol below the sup.
    assert sweep <= norm * (1.0 + 1e-6)


def test_paper_gain_reaches_the_index_the_notes_report(eq23_plant, eq24_gain):
    p, K = eq23_plant, eq24_gain
    A_cl, C_cl = p.A + p.B @ K, p.C + p.H @ K
    norm = hinf_norm(A_cl, p.D, C_cl)
    assert norm == pytest.approx(7.072, abs=5e-4)
    assert peak_gain_sweep(A_cl, p.D, C_cl, omegas=SWEEP) == pytest.approx(norm, rel=1e-3)


def test_frequency_response_matches_transfer_function():
    # 1/(s + 2) at w = 0, 2: 1/2 and 1/(2 + 2j).
    response = frequency_response([[-2.0]], [[1.0]], [[1.0]], omegas=[0.0, 2.0])
    np.testing.assert_allclose(response[:, 0, 0], [0.5, 1.0 / (2.0 + 2.0j)], rtol=1e-12)


@pytest.mark.parametrize("A", [[[0.5]], [[0.0]]], ids=["unstable", "integrator"])
def test_non_hurwitz_a_is_refused(A):
    with pytest.raises(SynthesisError, match="not Hurwitz"):
        hinf_norm(A, [[1.0]], [[1.0]])


def test_open_loop_paper_plant_is_refused(eq23_plant):
    # q and p are integrators of the tracking errors: the open loop has no finite L2 gain.
    with pytest.raises(SynthesisError, match="not Hurwitz"):
        hinf_norm(eq23_plant.A, eq23_plant.D, eq23_plant.C)


def test_inconsistent_shapes_are_refused():
    with pytest.raises(SynthesisError, match="shapes"):
        hinf_norm(-np.eye(2), np.ones((3, 1)), np.ones((1, 2)))
