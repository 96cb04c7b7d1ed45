"""The physics against the paper's own numbers: Table 2's slips and the entries of eq (21)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from millsim.errors import UnknownLooper
from millsim.physics.linearize import looper_model, mill_model
from millsim.physics.mill import layout_of, rhs
from millsim.physics.trim import isolated_looper, printed_operating_point, trim_mill
from tests.conftest import SCHEDULES

# eq (21) as printed (paper units, state order [q, theta, omega, p, sigma, T_u, V_R])
EQ21_A = np.array(
    [
        [0, 1, 0, 0, 0, 0, 0],
        [0, 0, 1, 0, 0, 0, 0],
        [0, -97.3, 0, 0, -153, 332, 0],
        [0, 0, 0, 0, 1, 0, 0],
        [0, 0, 1.52, 0, -3.27, 0, -21.7],
        [0, 0, 0, 0, 0, -100, 0],
        [0, 0, 0, 0, 0, 0, -25],
    ]
)
EQ21_B = np.zeros((7, 2))
EQ21_B[5, 0], EQ21_B[6, 1] = 100, 25
EQ21_D = np.zeros((7, 2))
EQ21_D[2, 0], EQ21_D[4, 1] = 332, 20.69


def _agree(ours, paper, rel=0.02):
    ours, paper = np.asarray(ours), np.asarray(paper)
    assert np.array_equal(ours == 0, paper == 0), "zero pattern differs from eq (21)"
    nz = paper != 0
    assert np.all(np.abs(ours[nz] - paper[nz]) <= rel * np.abs(paper[nz])), (ours[nz], paper[nz])


def test_linearize_cli_reproduces_eq21():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "services.cli",
            "linearize",
            str(SCHEDULES / "paper-table2.yaml"),
            "--looper",
            "4",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    report = json.loads(out.stdout)
    assert report["states"] == ["q", "theta", "omega", "p", "sigma", "T_u", "V_R"]
    assert report["units"]["sigma"] == "MPa" and report["units"]["V_R"] == "cm/s"
    _agree(report["A"], EQ21_A)
    _agree(report["B"], EQ21_B)
    # eq (21)/(23) print +20.69 for w_xi, eq (22) prints -20.69; model (5) gives the minus sign
    D = np.array(report["D"])
    assert D[4, 1] < 0
    _agree(np.abs(D), EQ21_D)


def test_table2_slips_from_the_neutral_point_formula(paper_params):
    segment = isolated_looper(paper_params, 4)
    op = trim_mill(segment)
    assert op.forward_slip[0] == pytest.approx(0.0495, abs=5e-4)  # Table 2 prints 0.05
    assert op.backward_slip[1] == pytest.approx(0.200, abs=1e-3)  # Table 2 prints 0.2


def test_trim_is_an_equilibrium_of_the_whole_mill(paper_params, medium_params):
    for p in (paper_params, medium_params):
        op = trim_mill(p)
        dx = rhs(0.0, op.x, op.u, np.zeros(layout_of(p).n_disturbances), p)
        assert np.max(np.abs(dx)) < 1e-6


def test_table2_speeds_are_not_a_steady_state(paper_params):
    """paper-notes: with the printed speeds tension climbs at about 1000 MPa/s."""
    segment = isolated_looper(paper_params, 4)
    op = trim_mill(segment)
    x = printed_operating_point(segment, op, 6.058, 8.596)
    dsigma = rhs(0.0, x, op.u, np.zeros(layout_of(segment).n_disturbances), segment)[layout_of(segment).sigma]
    assert 800e6 < dsigma[0] < 1200e6


def test_complex_step_agrees_with_central_differences(medium_params):
    """An independent check of the Jacobian: central differences of the same rhs at a coarse tolerance."""
    p = medium_params
    op = trim_mill(p)
    model = mill_model(p, op.x, op.u)
    lay = layout_of(p)
    d0 = np.zeros(lay.n_disturbances)
    h = 1e-6 * np.maximum(np.abs(op.x), 1.0)
    fd = np.array(
        [(rhs(0, op.x + e, op.u, d0, p) - rhs(0, op.x - e, op.u, d0, p)) / (2 * e[k]) for k, e in enumerate(np.diag(h))]
    ).T
    from millsim.physics.linearize import si_jacobians

    a, _, _ = si_jacobians(p, op.x, op.u)
    assert np.allclose(a, fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(a)))
    assert model.A.shape == (lay.n_states + 2 * lay.n_loopers,) * 2


def test_isolated_model_equals_the_looper_block_of_the_mill_model(paper_params):
    """Looper 4's own model and its diagonal block in the coupled model share the local dynamics."""
    segment = isolated_looper(paper_params, 4)
    op = trim_mill(segment)
    local = looper_model(segment, op.x, op.u)
    full_op = trim_mill(paper_params)
    full = mill_model(paper_params, full_op.x, full_op.u)
    idx = [full.states.index(f"{s}_4") for s in ("q", "theta", "omega", "p", "sigma", "T_u")] + [
        full.states.index("V_R_F4")
    ]
    assert np.allclose(full.A[np.ix_(idx, idx)], local.A, rtol=1e-9, atol=1e-9)


def test_coupling_terms_are_present_in_the_mill_model(paper_params):
    op = trim_mill(paper_params)
    full = mill_model(paper_params, op.x, op.u)
    s3, s2, s4 = (full.states.index(f"sigma_{k}") for k in (3, 2, 4))
    assert full.A[s3, s2] != 0 and full.A[s3, s4] != 0


def test_a_looper_outside_the_mill_or_segment_is_refused_with_its_range(paper_params):
    with pytest.raises(UnknownLooper, match=r"^looper: 9 is not a looper of this mill \(1\.\.6\)$"):
        isolated_looper(paper_params, 9)
    segment = isolated_looper(paper_params, 4)
    with pytest.raises(UnknownLooper, match=r"^looper: 3 is not a looper of this mill \(4\.\.4\)$"):
        isolated_looper(segment, 3)
    assert isolated_looper(segment, 4).looper_numbers == (4,)  # a segment's own looper is its segment again
