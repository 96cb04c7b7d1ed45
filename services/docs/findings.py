"""What the README says about the scenario tables, written from the same runs: how the controllers compare on
the paper's looper, what the paper's phases change, and every place in the nightly suite where the mixed design
does worse than the paper's designs or the PID.

Each section takes ``simulated(path)``, the (cached) ``simulate --json`` report of a scenario file, so the prose
and the tables beside it come from one run.
"""

from collections.abc import Callable
from pathlib import Path

from millsim.scenario import load_scenario
from services.docs.markdown import Section, number, paragraph, table
from services.docs.regions import Tolerance
from services.regress.baselines import DEFAULT_TOLERANCES

Simulated = Callable[[Path], dict]
LOOPER = "4"
DEVIATIONS = ("theta_rms_deg", "theta_peak_deg", "sigma_rms_mpa", "sigma_peak_mpa")
EFFORTS = ("torque_effort_rms_knm", "speed_effort_rms_cm_s")
MIXED = "ismc-h2hinf"
PEERS = ("pid", "hinf", "ismc-hinf")  # what the mixed design is compared with: the baseline and the paper's designs
KPI_WORDS = {
    "theta_rms_deg": "θ rms",
    "theta_peak_deg": "θ peak",
    "sigma_rms_mpa": "σ rms",
    "sigma_peak_mpa": "σ peak",
    "torque_effort_rms_knm": "torque effort rms",
    "speed_effort_rms_cm_s": "speed effort rms",
}
# the PID's sigma peak on paper-fig5 by a closed loop millsim did not compute (control-notes, "Signal time"), by
# the time origin of the signals
INDEPENDENT_PID_SIGMA_PEAK_MPA = {"start": 0.284, "absolute": 0.390}
PROSE = Tolerance(rel=0.05, abs=0.005)  # the KPI tolerances of the baselines, for ratios of them


def _looper4(report: dict, controller: str) -> dict:
    return report["results"][controller]["loopers"][LOOPER]


def _ratios(report: dict, controller: str, reference: str, kpis=DEVIATIONS) -> list[float]:
    a, b = _looper4(report, controller), _looper4(report, reference)
    return [a[k] / b[k] for k in kpis]


def _span_pct(ratios: list[float]) -> str:
    """How much smaller than 1 the ratios are, as a range of percentages ('1–4 %')."""
    better = sorted(100.0 * (1.0 - r) for r in ratios)
    return f"{better[0]:.0f}–{better[-1]:.0f} %"


def paper_fig5_findings(path: Path, simulated: Simulated) -> Section:
    def render() -> str:
        r = simulated(path)
        pid_theta, _, pid_sigma, _ = _ratios(r, "pid", "hinf")
        mixed = _ratios(r, MIXED, "pid")
        effort = _ratios(r, MIXED, "pid", EFFORTS)
        index = {c: _looper4(r, c)["hinf_index"] for c in ("hinf", "ismc-hinf")}
        larger = "larger" if index["ismc-hinf"] > index["hinf"] else "smaller"
        ismc = _ratios(r, "ismc-hinf", "hinf")
        ismc_mixed = [abs(1.0 - x) for x in _ratios(r, MIXED, "h2hinf")]
        return paragraph(
            f"**Where we differ from the paper.** The paper's claim that both H∞ controllers beat the PID does not "
            f"hold here: the tuned PID (Nelder–Mead on ITAE under Ms ≤ 2, see Controllers) has {pid_theta:.2f} of "
            f"`hinf`'s θ rms and {pid_sigma:.2f} of its σ rms. The reason is the paper's criterion (see Controllers). "
            f"The mixed design `{MIXED}` does beat the PID on every deviation: θ rms, θ peak, σ rms and σ peak are "
            + ", ".join(f"{x:.2f}" for x in mixed)
            + f" of the PID's, at {effort[0]:.2f} times its torque effort and {effort[1]:.2f} times its speed effort "
            f"(rms). What does hold of the paper: the H∞ index of ISMC+H∞ is slightly {larger} than that of H∞ alone "
            f"({index['ismc-hinf']:.4g} against {index['hinf']:.4g}), as in Figure 7, and ISMC+H∞ is only "
            f'{_span_pct(ismc)} better than H∞ on the deviations, not "greatly reduced": the deviations are '
            f"dominated by w_ξ and w_ω, which are unmatched, and by eq (17) ISMC leaves the response to unmatched "
            f"disturbances as the linear design has it; it removes the part due to the matched noise e_t, e_v. ISMC "
            f"moves the mixed design's deviations by at most {100 * max(ismc_mixed):.1f} %. The scenario averages "
            f"{len(r['results']['pid']['seeds'])} noise seeds, since a single realisation moves the peaks. No "
            f"parameter was tuned towards the paper's figures."
        )

    return Section("findings:paper-fig5", render, tolerance=PROSE)


def absolute_time_findings(relative: Path, absolute: Path, simulated: Simulated) -> Section:
    def render() -> str:
        rel, ab = simulated(relative), simulated(absolute)
        peak = lambda r, c: _looper4(r, c)["sigma_peak_mpa"]
        changes = [abs(_looper4(ab, c)[k] / _looper4(rel, c)[k] - 1.0) for c in rel["results"] for k in DEVIATIONS]
        reference = INDEPENDENT_PID_SIGMA_PEAK_MPA
        return paragraph(
            f"With the paper's phases the PID's σ peak is {peak(ab, 'pid'):.3f} MPa, against {peak(rel, 'pid'):.3f} "
            f"on paper-fig5 (an independent closed loop found {reference['absolute']:.3f} and "
            f"{reference['start']:.3f}, /work/shared/control-notes.md); `{MIXED}`'s is {peak(ab, MIXED):.3f} against "
            f"{peak(rel, MIXED):.3f}, still below the PID's. Over the five controllers and four deviations the "
            f"phases move a KPI by up to {100 * max(changes):.0f} %: a reproduction of the paper's figures should "
            f"use `time_origin: absolute`."
        )

    return Section("findings:paper-fig5-absolute", render, tolerance=PROSE)


def matched_bias_findings(path: Path, simulated: Simulated) -> Section:
    def render() -> str:
        r = simulated(path)
        rms = lambda c, ref: [_ratios(r, c, ref)[i] for i in (0, 2)]
        paper, mixed = rms("ismc-hinf", "hinf"), rms(MIXED, "h2hinf")
        pid = _ratios(r, MIXED, "pid")
        return paragraph(
            f"ISMC+H∞ has {paper[0]:.2f} of H∞'s θ rms and {paper[1]:.2f} of its σ rms: here the sliding term does "
            f"what it is for. On the mixed design it does the same ({mixed[0]:.2f} and {mixed[1]:.2f} of "
            f"`h2hinf`'s), and `{MIXED}` has "
            + ", ".join(f"{x:.3f}" for x in pid)
            + " of the PID's θ rms, θ peak, σ rms and σ peak."
        )

    return Section("findings:matched-bias", render, tolerance=PROSE)


def mixed_design_losses(scenarios: Path, simulated: Simulated) -> Section:
    """Every looper KPI of every nightly scenario where ismc-h2hinf does worse than the best of the PID and the
    paper's designs by more than the baselines' tolerance (deviations against all three, efforts against the PID)."""

    def render() -> str:
        rows, windup = [], []
        for path in sorted(scenarios.glob("*.yaml")):
            scenario = load_scenario(path)
            names = [c.label for c in scenario.controller_sets()]
            if MIXED in names and set(PEERS) & set(names):
                rows += _losses(path.stem, simulated(path), [n for n in PEERS if n in names])
                windup += _saturated_commands(scenario, simulated(path), [n for n in PEERS if n in names])
        headers = ["scenario", "looper", "KPI", MIXED, "best of the others", "ratio"]
        return "\n\n".join([table(headers, rows), *windup])

    columns = {MIXED: PROSE, "best of the others": PROSE, "ratio": PROSE}
    return Section("mixed-losses", render, columns=columns)


def _losses(scenario: str, report: dict, peers: list[str]) -> list[list[str]]:
    rows = []
    results = report["results"]
    for looper, mine in results[MIXED]["loopers"].items():
        for kpi in DEVIATIONS + EFFORTS:
            against = peers if kpi in DEVIATIONS else [p for p in peers if p == "pid"]
            values = {p: results[p]["loopers"][looper][kpi] for p in against}
            if not values:
                continue
            best = min(values, key=values.__getitem__)
            tolerance = Tolerance(**DEFAULT_TOLERANCES[kpi])
            if mine[kpi] > values[best] and not tolerance.holds(mine[kpi], values[best]):
                rows.append(
                    [
                        scenario,
                        looper,
                        KPI_WORDS[kpi],
                        number(mine[kpi], 3),
                        f"{number(values[best], 3)} ({best})",
                        f"{mine[kpi] / values[best]:.2f}",
                    ]
                )
    return rows


def _saturated_commands(scenario, report: dict, peers: list[str]) -> list[str]:
    """For each ASR saturation of the scenario: the speed command of the mixed design against the limit."""
    out = []
    for event in (e for e in scenario.events if e.kind == "asr-saturation"):
        looper = str(event.looper)
        command = lambda name, looper=looper: report["results"][name]["loopers"][looper]["speed_effort_rms_cm_s"]
        others = ", ".join(f"`{p}` {command(p):.3g}" for p in peers)
        out.append(
            paragraph(
                f"Under the ASR saturation of {scenario.name} (looper {looper}'s speed correction held within "
                f"{100 * event.speed_correction_limit_m_s:g} cm/s) the mixed design's speed command reaches "
                f"{command(MIXED):.4g} cm/s rms ({others}): its integrators wind up against the limit, and no design "
                f"here has anti-windup."
            )
        )
    return out
