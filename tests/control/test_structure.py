"""Block-structured LMI variables: a decentralised feedback is exactly decentralised, and never beats a full one."""

import numpy as np
import pytest

from millsim.control.hinf import synthesize_hinf
from millsim.control.structure import BlockStructure
from millsim.errors import SynthesisError


def _two_coupled_loopers(eq23_plant, coupling):
    """Two copies of the paper's looper of eq (23), the second's speed leaking into the first's tension."""
    p = eq23_plant
    z7, z72, z92 = np.zeros((7, 7)), np.zeros((7, 2)), np.zeros((9, 2))
    A = np.block([[p.A, z7], [z7, p.A]])
    A[4, 7 + 6] = coupling  # sigma_1' gets the V_R of the second looper, as a downstream stand does
    B = np.block([[p.B, z72], [z72, p.B]])
    D = np.block([[p.D, z72], [z72, p.D]])
    C = np.block([[p.C, np.zeros((9, 7))], [np.zeros((9, 7)), p.C]])
    H = np.block([[p.H, z92], [z92, p.H]])
    return A, B, D, C, H


TWO_BLOCKS = BlockStructure(14, 4, (tuple(range(7)), tuple(range(7, 14))), ((0, 1), (2, 3)))


def test_a_decentralised_design_is_zero_off_its_blocks_and_no_better_than_a_full_one(eq23_plant):
    plant = _two_coupled_loopers(eq23_plant, 21.7)
    decentralised = synthesize_hinf(*plant, structure=TWO_BLOCKS)
    full = synthesize_hinf(*plant)
    assert np.all(decentralised.K[~TWO_BLOCKS.mask()] == 0.0)  # exactly: W X^-1 is taken block by block
    assert np.any(full.K[~TWO_BLOCKS.mask()] != 0.0)  # the full design does use the other looper's states
    assert decentralised.gamma_opt >= full.gamma_opt * (1 - 1e-6)


def test_the_full_structure_is_the_default(eq23_plant):
    p = eq23_plant
    default = synthesize_hinf(p.A, p.B, p.D, p.C, p.H)
    full = synthesize_hinf(p.A, p.B, p.D, p.C, p.H, structure=BlockStructure.full(7, 2))
    np.testing.assert_array_equal(default.K, full.K)


def test_a_pole_band_holds_in_the_paper_criterion(eq23_plant):
    p = eq23_plant
    banded = synthesize_hinf(p.A, p.B, p.D, p.C, p.H, pole_band_per_s=(-50.0, -1.0))
    real = banded.poles.real
    assert real.min() >= -50.0 * 1.001 and real.max() <= -1.0 / 1.001
    assert banded.pole_band_per_s == (-50.0, -1.0)


@pytest.mark.parametrize(
    ("states", "inputs", "match"),
    [
        (((0,), (1,)), ((0,),), "2 state blocks but 1 input blocks"),
        (((0,), (0, 1)), ((0,), ()), "do not partition the 2 states"),
        (((0,), (1,)), ((0,), (0,)), "do not partition the 1 inputs"),
    ],
)
def test_a_structure_that_is_not_a_partition_is_refused(states, inputs, match):
    with pytest.raises(SynthesisError, match=match):
        BlockStructure(2, 1, states, inputs)
