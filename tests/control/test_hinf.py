"""Lemma 1 synthesis on the paper's plant of eq (23): near-optimal index with usable gains."""

import dataclasses

import numpy as np
import pytest

from millsim.control.hinf import ClosedLoop, HinfResult, closed_loop, synthesize_hinf
from millsim.control.norms import hinf_norm
from millsim.errors import SynthesisError


@pytest.fixture(scope="module")
def eq23_design(eq23_plant):
    p = eq23_plant
    return synthesize_hinf(p.A, p.B, p.D, p.C, p.H)


def test_gamma_opt_is_the_lemma1_infimum(eq23_design, gamma_star_eq23):
    assert eq23_design.gamma_opt == pytest.approx(gamma_star_eq23, rel=5e-3)


def test_gamma_is_within_half_a_percent_of_gamma_opt(eq23_design):
    assert eq23_design.gamma_opt * (1.0 - 1e-4) <= eq23_design.gamma  # nothing beats the infimum
    assert eq23_design.gamma <= eq23_design.gamma_opt * 1.005


def test_gamma_is_the_measured_closed_loop_norm(eq23_plant, eq23_design):
    loop = closed_loop(eq23_plant.A, eq23_plant.B, eq23_plant.D, eq23_plant.C, eq23_plant.H, eq23_design.K)
    assert eq23_design.gamma == pytest.approx(hinf_norm(loop.A, loop.B, loop.C), rel=1e-9)


def test_gains_stay_bounded(eq23_design):
    # A plain min rho returns entries near 1e4; the paper's eq (24) stays below 1.21.
    assert eq23_design.K.shape == (2, 7)
    assert np.max(np.abs(eq23_design.K)) <= 10.0


def test_closed_loop_is_stable_without_a_stiff_pole(eq23_plant, eq23_design):
    p, K = eq23_plant, eq23_design.K
    poles = np.sort_complex(eq23_design.poles)
    np.testing.assert_allclose(poles, np.sort_complex(np.linalg.eigvals(p.A + p.B @ K)), rtol=1e-9)
    assert np.max(poles.real) < 0.0
    assert np.min(poles.real) > -1000.0


def test_synthesis_is_deterministic(eq23_plant, eq23_design):
    p = eq23_plant
    again = synthesize_hinf(p.A, p.B, p.D, p.C, p.H)
    np.testing.assert_array_equal(again.K, eq23_design.K)


def test_result_is_a_frozen_record(eq23_design):
    assert isinstance(eq23_design, HinfResult)
    assert eq23_design.status in ("optimal", "optimal_inaccurate")
    with pytest.raises(dataclasses.FrozenInstanceError):
        eq23_design.gamma = 0.0


def test_unstabilisable_pair_is_refused():
    # The unstable mode x1' = x1 is not reached by u; Lemma 1's LMI is infeasible.
    A = np.diag([1.0, -1.0])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(SynthesisError, match="status"):
        synthesize_hinf(A, B, np.eye(2), np.eye(2), np.zeros((2, 1)))


def test_closed_loop_applies_the_feedback():
    A, B, D = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.eye(2)
    C, H, K = np.eye(2), np.array([[0.0], [2.0]]), np.array([[-1.0, -3.0]])
    loop = closed_loop(A, B, D, C, H, K)
    assert isinstance(loop, ClosedLoop)
    np.testing.assert_array_equal(loop.A, [[0.0, 1.0], [-1.0, -3.0]])
    np.testing.assert_array_equal(loop.C, [[1.0, 0.0], [-2.0, -5.0]])
    np.testing.assert_array_equal(loop.B, D)


def test_mismatched_shapes_are_refused(eq23_plant):
    p = eq23_plant
    with pytest.raises(SynthesisError, match="H has shape"):
        synthesize_hinf(p.A, p.B, p.D, p.C, p.H[:8])
    with pytest.raises(SynthesisError, match="K has shape"):
        closed_loop(p.A, p.B, p.D, p.C, p.H, np.zeros((7, 2)))
