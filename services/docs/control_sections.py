"""The README's controller regions: every design measured the same way, the delay check that picks the live mill's
controller, what the paper's criterion measures, and the designs tried for the mixed H2/H-infinity defaults.

Everything here is computed at the paper's looper 4 at its trim, where the engine designs (``millsim synth
--at trim``), or at every looper of every shipped schedule, from ``services.analysis.synthesis_report``.
"""

from functools import cache
from pathlib import Path

import numpy as np

from millsim.control.base import LOOPER_CONTROLLERS, PAPER_C, PAPER_H, ControllerOptions
from millsim.control.norms import frequency_response
from millsim.errors import MillsimError
from services.analysis import linear_model_report, synthesis_report
from services.docs.markdown import SOLVER, Section, number, paragraph, table
from services.docs.regions import DocsError, Tolerance
from services.settings import LIVE_CONTROLLER

PAPER_LOOPER = 4
SHIPPED_SCHEDULES = ("paper-table2", "thin", "medium", "thick")
# the designs the nightly suite runs; the other PID pairings are measured in the synth table
SHIPPED_DESIGNS = ("pid", "hinf", "ismc-hinf", "h2hinf", "ismc-h2hinf")
DEVIATIONS = ("theta_rms_deg", "theta_peak_deg", "sigma_rms_mpa", "sigma_peak_mpa")
DISTURBANCE_BAND_RAD_S = (2.0, 20.0)  # where the paper's w_xi, w_omega sit (7, 10, 20 rad/s) and a decade below


@cache
def paper_synthesis(schedules: Path, name: str) -> dict:
    """``millsim synth paper-table2.yaml --looper 4 --at trim --controller NAME --json``."""
    return synthesis_report(schedules / "paper-table2.yaml", PAPER_LOOPER, "trim", name)


@cache
def paper_model(schedules: Path) -> dict:
    report = linear_model_report(schedules / "paper-table2.yaml", PAPER_LOOPER, "trim")
    return {k: np.array(report[k]) for k in ("A", "B", "D")} | {"states": report["states"]}


def _closed_loop(schedules: Path, name: str):
    m = paper_model(schedules)
    K = np.array(paper_synthesis(schedules, name)["K"])
    return m["A"] + m["B"] @ K, m, K


def dc_gain(schedules: Path, name: str) -> float | None:
    """sigma_max(T_zw(0)) on the paper's z; None when A + B K is singular (an integrator left open)."""
    A_cl, m, K = _closed_loop(schedules, name)
    if np.min(np.abs(np.linalg.eigvals(A_cl))) < 1e-9:
        return None
    T0 = (PAPER_C + PAPER_H @ K) @ np.linalg.solve(-A_cl, m["D"])
    return float(np.linalg.norm(T0, 2))


def band_gain(schedules: Path, name: str, source: str, output: str) -> tuple[float, float]:
    """min and max over the disturbance band of |output / source| in the paper's units; ``source`` is ``e_t``
    (matched torque noise, through B) or ``w_xi`` (through D)."""
    A_cl, m, _ = _closed_loop(schedules, name)
    column = m["B"][:, [0]] if source == "e_t" else m["D"][:, [1]]
    row = np.eye(len(m["states"]))[[m["states"].index(output)]]
    omegas = np.linspace(*DISTURBANCE_BAND_RAD_S, 181)
    gain = np.abs(frequency_response(A_cl, column, row, omegas=omegas)[:, 0, 0])
    return float(gain.min()), float(gain.max())


def _poles_real(report: dict) -> list[float]:
    return sorted({round(re, 9) for re, _ in report["poles"]}, reverse=True)


def synth_controllers_section(schedules: Path) -> Section:
    """Every controller name on the paper's looper, measured by the same routines."""

    def render() -> str:
        rows = []
        for name in LOOPER_CONTROLLERS:
            r = paper_synthesis(schedules, name)
            real = _poles_real(r)
            rows.append(
                [
                    f"`{name}`",
                    number(r["gamma"], missing="∞"),
                    number(dc_gain(schedules, name), missing="∞"),
                    number(r["max_abs_K"], 3),
                    number(real[0], 3),
                    number(real[-1], 4),
                    f"{r['spectral_radius_delay_1']:.5f}",
                    number(r.get("h2_norm"), 4),
                ]
            )
        headers = ["controller", "γ = ‖T_zw‖∞", "σ̄(T_zw(0))", "max \\|K\\|", "slowest pole (1/s)"]
        headers += ["fastest pole (1/s)", "ρ at d = 1", "H2 norm"]
        return table(headers, rows)

    return Section("synth-controllers", render, tolerance=SOLVER)


def criterion_section(schedules: Path, paper_fig5_report) -> Section:
    """What the paper's criterion measures and what it does not, with every figure computed."""

    def render() -> str:
        hinf, pid = paper_synthesis(schedules, "hinf"), paper_synthesis(schedules, "pid")
        dc = [dc_gain(schedules, name) for name in ("pid", "hinf", "h2hinf")]
        slow = _poles_real(hinf)
        hinf_et, pid_et = (band_gain(schedules, n, "e_t", "theta") for n in ("hinf", "pid"))
        hinf_xi, pid_xi = (band_gain(schedules, n, "w_xi", "sigma") for n in ("hinf", "pid"))
        index = paper_fig5_report()["results"]["pid"]["loopers"][str(PAPER_LOOPER)]["hinf_index"]
        low, high = DISTURBANCE_BAND_RAD_S
        return paragraph(
            f"With the integral states q and p in x, no controller that stabilises the loop gets σ̄(T_zw(0)) below "
            f"5√2 = {5 * np.sqrt(2):.5g}: {dc[0]:.5g} for the PID, {dc[1]:.5g} for `hinf`, {dc[2]:.5g} for `h2hinf`. "
            f"At DC the actuators must cancel w, and C, H under eq (24) weight T_u, u_t, V_R and u_v by 5, so "
            f"γ* = {hinf['gamma_opt']:.5g} is a floor set by actuator effort at DC; it does not measure how well θ "
            f"and σ are held. The paper's design, the smallest \\|K\\| that reaches γ*, is the most sluggish "
            f"controller at that floor: its slowest closed-loop poles are {slow[0]:.2f} and {slow[1]:.2f} 1/s, and "
            f"over {low:g}–{high:g} rad/s |θ/e_t| is {hinf_et[0]:.2f}–{hinf_et[1]:.2f} deg per kN·m (the tuned PID: "
            f"{pid_et[0]:.2f}–{pid_et[1]:.2f}) and |σ/w_ξ| {hinf_xi[0]:.2f}–{hinf_xi[1]:.2f} MPa per cm/s (the PID: "
            f"{pid_xi[0]:.2f}–{pid_xi[1]:.2f}). The tuned PID's own norm on the same z is {pid['gamma']:.3g}, "
            f"{pid['gamma'] / hinf['gamma']:.2g} times `hinf`'s, yet it holds θ and σ far closer (paper-fig5 "
            f"below). The H∞ index of Figure 7, √(∫‖z‖²/∫‖w‖²) over one run, is not the norm either: on "
            f"paper-fig5 the PID's index is {index:.3g}, its norm {pid['gamma']:.3g}."
        )

    return Section("criterion", render, tolerance=Tolerance(rel=0.05, abs=0.005))


@cache
def shipped_figures(schedules: Path, name: str) -> tuple[list[tuple[str, int, dict]], list[tuple[str, int, str]]]:
    """``synth --at trim`` of ``name`` at every looper of every shipped schedule: the reports, and where no
    design exists (schedule, looper, reason)."""
    reports, failures = [], []
    for schedule in SHIPPED_SCHEDULES:
        for looper in range(1, 7):
            try:
                reports.append(
                    (schedule, looper, synthesis_report(schedules / f"{schedule}.yaml", looper, "trim", name))
                )
            except MillsimError as exc:
                failures.append((schedule, looper, str(exc)))
    return reports, failures


def deviation_ratios(reports: list[dict], name: str, reference: str = "pid") -> list[float]:
    """The ratios of ``name``'s looper-4 deviation KPIs to ``reference``'s, over the given reports."""
    at = lambda report, controller: report["results"][controller]["loopers"][str(PAPER_LOOPER)]
    return [at(r, name)[k] / at(r, reference)[k] for r in reports for k in DEVIATIONS]


def delay_check_rows(schedules: Path, comparison_reports) -> list[dict]:
    """Per shipped design: where it can be designed, its worst spectral radius with one period of delay, and its
    deviation ratios to the PID on the paper's looper (paper-fig5 and matched-bias): the worst and the
    geometric mean."""
    rows = []
    for name in SHIPPED_DESIGNS:
        reports, failures = shipped_figures(schedules, name)
        worst = max(reports, key=lambda item: item[2]["spectral_radius_delay_1"])
        ratios = deviation_ratios(comparison_reports(), name)
        rows.append(
            {
                "name": name,
                "designed": len(reports),
                "failures": failures,
                "worst_radius": worst[2]["spectral_radius_delay_1"],
                "worst_at": f"{worst[0]} {worst[1]}",
                "passes": not failures and worst[2]["spectral_radius_delay_1"] < 1.0,
                "worst_ratio": max(ratios),
                "mean_ratio": float(np.exp(np.mean(np.log(ratios)))),
            }
        )
    return rows


def best_delay_safe(rows: list[dict]) -> str:
    """The rule the live mill's controller follows: stable with a period of delay at every shipped looper and at
    or below the PID on every deviation of the paper's looper (issue 11's bar), then the smallest geometric mean
    of the deviation ratios to the PID."""
    eligible = [r for r in rows if r["passes"] and r["worst_ratio"] <= 1.0]
    if not eligible:
        raise DocsError("delay check: no shipped design is stable with a period of delay and at or below the PID")
    return min(eligible, key=lambda r: r["mean_ratio"])["name"]


def _missing(failures: list[tuple[str, int, str]]) -> str:
    """Where no design exists, grouped by reason: ' (no feasible ...: looper 1 of paper-table2, medium)'."""
    by_reason: dict[str, list[str]] = {}
    for schedule, looper, reason in failures:
        by_reason.setdefault(reason.removeprefix("controller: "), []).append(f"looper {looper} of {schedule}")
    return "".join(f" ({reason}: {', '.join(where)})" for reason, where in by_reason.items())


def delay_check_section(schedules: Path, comparison_reports) -> Section:
    """The delay check over the shipped loopers, and the controller it picks for the live mill."""

    def render() -> str:
        rows = delay_check_rows(schedules, comparison_reports)
        best = best_delay_safe(rows)
        if best != LIVE_CONTROLLER:
            raise DocsError(f"services.settings.LIVE_CONTROLLER is {LIVE_CONTROLLER}, the delay check picks {best}")
        n = len(SHIPPED_SCHEDULES) * 6
        body = []
        for r in rows:
            body.append(
                [
                    f"`{r['name']}`" + (" (live mill)" if r["name"] == best else ""),
                    f"{r['designed']} of {n}" + _missing(r["failures"]),
                    f"{r['worst_radius']:.5f} ({r['worst_at']})",
                    "yes" if r["passes"] else ("no" if not r["failures"] else "not everywhere designed"),
                    f"{r['worst_ratio']:.3g}",
                    f"{r['mean_ratio']:.3g}",
                ]
            )
        headers = ["controller", "loopers designed", "largest ρ at d = 1 (where)", "stable at d = 1 everywhere"]
        headers += ["worst ratio to pid", "geometric mean ratio"]
        return table(headers, body)

    ratio = Tolerance(rel=0.05)
    columns = {"largest ρ at d = 1 (where)": Tolerance(abs=1e-5), "worst ratio to pid": ratio}
    columns["geometric mean ratio"] = ratio
    return Section("delay-check", render, columns=columns)


def mixed_defaults_section(schedules: Path) -> Section:
    """The mixed design's default options, as ``ControllerOptions`` holds them."""

    def render() -> str:
        o = ControllerOptions()
        gamma_opt = paper_synthesis(schedules, "h2hinf")["gamma_opt"]
        low, high = o.pole_band_per_s
        headers = ["z₂ weight of q (1/(deg·s))", "θ (1/deg)", "p (1/(MPa·s))", "σ (1/MPa)", "each input"]
        headers += ["γ_max", "pole band (1/s)"]
        row = [f"{w:g}" for w in (o.h2_weight_q, o.h2_weight_theta, o.h2_weight_p, o.h2_weight_sigma)]
        row += [
            f"{o.h2_input_weight:g}",
            f"{o.gamma_max_factor:g} γ* ({o.gamma_max_factor * gamma_opt:.4g} on the paper's looper)",
        ]
        row += [f"[{low:g}, {high:g}]"]
        return table(headers, [row])

    return Section("mixed-defaults", render, tolerance=SOLVER)
