"""Mixed H2/H-infinity synthesis on the paper's plant of eq (23): what the LMIs certify, measured independently."""

import dataclasses

import numpy as np
import pytest

from millsim.control.base import ControllerOptions
from millsim.control.h2hinf import H2HinfResult, h2_inputs, performance_output, synthesize_h2hinf
from millsim.control.hinf import closed_loop, synthesize_hinf
from millsim.control.norms import h2_norm, peak_gain_sweep
from millsim.errors import SynthesisError
from tests.control.test_h2_norm import h2_by_frequency_integral

DEFAULTS = ControllerOptions()
SWEEP = np.logspace(-3, 4, 40001)


def _output(options=DEFAULTS):
    # the state order of eq (21): q, theta, omega, p, sigma, T_u, V_R
    weights = {0: options.h2_weight_q, 1: options.h2_weight_theta, 3: options.h2_weight_p, 4: options.h2_weight_sigma}
    return performance_output(7, 2, weights, options.h2_input_weight)


def _design(plant, **kwargs):
    E, F = _output()
    options = {"gamma_max_factor": DEFAULTS.gamma_max_factor, "pole_band_per_s": DEFAULTS.pole_band_per_s}
    return synthesize_h2hinf(plant.A, plant.B, plant.D, plant.C, plant.H, E, F, **(options | kwargs))


@pytest.fixture(scope="module")
def design(eq23_plant):
    return _design(eq23_plant)


def test_gamma_opt_is_the_lemma1_infimum(design, gamma_star_eq23):
    assert design.gamma_opt == pytest.approx(gamma_star_eq23, rel=5e-3)
    assert design.gamma_max == pytest.approx(DEFAULTS.gamma_max_factor * design.gamma_opt, rel=1e-12)


def test_hinf_norm_is_below_the_bound_and_agrees_with_a_sweep(eq23_plant, design):
    p = eq23_plant
    loop = closed_loop(p.A, p.B, p.D, p.C, p.H, design.K)
    swept = peak_gain_sweep(loop.A, loop.B, loop.C, omegas=SWEEP)
    assert swept == pytest.approx(design.gamma, rel=1e-3)
    assert design.gamma_opt < design.gamma <= design.gamma_max


def test_h2_norm_is_below_its_certificate_and_agrees_with_a_frequency_integral(eq23_plant, design):
    p = eq23_plant
    E, F = _output()
    A_cl = p.A + p.B @ design.K
    assert h2_by_frequency_integral(A_cl, h2_inputs(p.B, p.D), E + F @ design.K) == pytest.approx(
        design.h2_norm, rel=1e-6
    )
    assert design.h2_norm <= design.h2_bound


def test_poles_are_those_of_the_closed_loop_and_inside_the_band(eq23_plant, design):
    p = eq23_plant
    np.testing.assert_allclose(
        np.sort_complex(design.poles), np.sort_complex(np.linalg.eigvals(p.A + p.B @ design.K)), rtol=1e-9
    )
    re_min, re_max = DEFAULTS.pole_band_per_s
    assert re_min <= np.min(design.poles.real) and np.max(design.poles.real) <= re_max


def test_the_band_is_what_keeps_the_poles_slow(eq23_plant):
    # without the -300 1/s edge the optimum moves poles to about -900 1/s, which one period of delay destabilises
    wide = _design(eq23_plant, pole_band_per_s=(-1000.0, -0.5))
    narrow = _design(eq23_plant, pole_band_per_s=(-100.0, -2.0))
    assert np.min(wide.poles.real) < -300.0
    assert np.min(narrow.poles.real) >= -100.0 and np.max(narrow.poles.real) <= -2.0
    assert wide.h2_bound <= narrow.h2_bound  # a larger feasible set never costs H2


def test_a_looser_hinf_bound_never_costs_h2(eq23_plant):
    bounds = [_design(eq23_plant, gamma_max_factor=f).h2_bound for f in (1.5, 2.4, 5.0)]
    assert bounds[0] >= bounds[1] * (1 - 1e-4) >= bounds[2] * (1 - 1e-4)
    assert bounds[0] > bounds[2] * 1.05  # and the bound is active at 1.5 gamma*


def test_regulates_far_better_than_the_paper_criterion_in_h2(eq23_plant, design):
    p = eq23_plant
    E, F = _output()
    paper = synthesize_hinf(p.A, p.B, p.D, p.C, p.H)
    paper_h2 = h2_norm(p.A + p.B @ paper.K, h2_inputs(p.B, p.D), E + F @ paper.K)
    assert design.h2_norm < 0.2 * paper_h2


def test_synthesis_is_deterministic(eq23_plant, design):
    np.testing.assert_array_equal(_design(eq23_plant).K, design.K)


def test_result_is_a_frozen_record(design):
    assert isinstance(design, H2HinfResult)
    assert design.status in ("optimal", "optimal_inaccurate")
    assert design.pole_band_per_s == DEFAULTS.pole_band_per_s
    with pytest.raises(dataclasses.FrozenInstanceError):
        design.gamma = 0.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pole_band_per_s": (-0.5, -300.0)}, "pole_band_per_s"),
        ({"pole_band_per_s": (-300.0, 0.0)}, "pole_band_per_s"),
        ({"gamma_max_factor": 1.0}, "gamma_max_factor"),
    ],
)
def test_bad_options_are_refused_in_one_line(eq23_plant, kwargs, match):
    with pytest.raises(SynthesisError, match=match) as info:
        _design(eq23_plant, **kwargs)
    assert "\n" not in str(info.value)


def test_mismatched_performance_output_is_refused(eq23_plant):
    p = eq23_plant
    with pytest.raises(SynthesisError, match="performance output"):
        synthesize_h2hinf(p.A, p.B, p.D, p.C, p.H, np.eye(6), np.zeros((6, 2)))


def test_infeasible_constraints_are_refused_naming_them(eq23_plant):
    # every pole faster than -120 1/s needs gains whose effort breaks ||T_zw|| <= 2.4 gamma*
    with pytest.raises(SynthesisError, match=r"poles in \[-300, -120\] 1/s: solver status 'infeasible'"):
        _design(eq23_plant, pole_band_per_s=(-300.0, -120.0))
