"""``millsim synth --controller NAME --json`` for every controller name: the same figures for all, measured
the same way (issue 11, item 4), checked here against the linear model ``millsim linearize`` prints and a
dense frequency sweep written in the test."""

import json

import numpy as np
import pytest

from millsim.control.base import LOOPER_CONTROLLERS, PAPER_C, PAPER_H
from services.cli import main
from tests.conftest import SCHEDULES

PAPER = str(SCHEDULES / "paper-table2.yaml")
MIXED = ("h2hinf", "ismc-h2hinf")


def _json(capsys, *args):
    main(list(args))
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def model():
    """The model synth designs on (looper 4 at Table 2's printed speeds), from ``millsim linearize``."""
    from services.analysis import linear_model_report

    report = linear_model_report(PAPER, 4, "auto")
    return {k: np.array(report[k]) for k in ("A", "B", "D")}


def _sweep_peak(A, B, C):
    """max over a dense grid of sigma_max(C (jw - A)^-1 B): a lower bound on the norm, by plain numpy."""
    omegas = np.concatenate([[0.0], np.logspace(-3, 4, 40001)])
    peak = 0.0
    for chunk in np.array_split(omegas, 40):
        G = C @ np.linalg.solve(
            1j * chunk[:, None, None] * np.eye(len(A)) - A, np.broadcast_to(B, (len(chunk), *B.shape))
        )
        peak = max(peak, float(np.linalg.svd(G, compute_uv=False).max()))
    return peak


@pytest.mark.slow
@pytest.mark.parametrize("name", LOOPER_CONTROLLERS)
def test_synth_reports_the_same_figures_for_every_controller(capsys, model, name):
    r = _json(capsys, "synth", PAPER, "--looper", "4", "--controller", name, "--json")
    K = np.array(r["K"])
    A_cl = model["A"] + model["B"] @ K
    poles = np.array([complex(*p) for p in r["poles"]])
    assert r["controller"] == name and r["operating_point"] == "printed"
    assert np.sort_complex(poles) == pytest.approx(np.sort_complex(np.linalg.eigvals(A_cl)), abs=1e-8)
    assert r["max_abs_K"] == np.abs(K).max()
    assert 0.9 < r["spectral_radius_delay_1"] < 1.0
    if name == "pid-angle-only":  # no tension measurement: p is integrated but never fed back
        assert r["gamma"] is None and "infinite" in r["gamma_undefined"]
        assert np.abs(poles).min() < 1e-9
        return
    peak = _sweep_peak(A_cl, model["D"], PAPER_C + PAPER_H @ K)
    assert peak <= r["gamma"] * (1 + 1e-6)
    assert peak >= r["gamma"] * (1 - 1e-3)
    assert ("h2_norm" in r) == (name in MIXED)
    if name in MIXED:
        low, high = r["pole_band_per_s"]
        assert low <= poles.real.min() and poles.real.max() <= high
        assert r["gamma"] <= r["gamma_max"] * (1 + 1e-3) and r["h2_norm"] <= r["h2_bound"] * (1 + 1e-3)
        assert r["gamma_max"] == pytest.approx(2.4 * r["gamma_opt"], rel=1e-12)


@pytest.mark.slow
def test_the_mixed_design_beats_the_pid_on_the_paper_criterion_and_sliding_changes_only_the_delay_figure(capsys):
    synth = lambda name: _json(capsys, "synth", PAPER, "--looper", "4", "--controller", name, "--json")
    pid, mixed, sliding = synth("pid"), synth("h2hinf"), synth("ismc-h2hinf")
    assert mixed["gamma"] < pid["gamma"]
    assert sliding["K"] == mixed["K"] and sliding["gamma"] == mixed["gamma"]
    assert sliding["spectral_radius_delay_1"] != mixed["spectral_radius_delay_1"]


def test_synth_prints_a_readable_summary_for_a_pid(capsys):
    main(["synth", PAPER, "--looper", "4", "--controller", "pid"])
    out = capsys.readouterr().out
    assert out.startswith("pid at looper 4") and "gamma_opt = -" in out and "K:" in out
