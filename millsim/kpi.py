"""Key performance indicators of a run, per looper and per stand, over the window after the disturbance starts.

Deviations are from the references in force at each sample. The settling time is the time from the
window start after which both the angle and the tension stay inside a band of 2 % of their references
(null if they are outside it at the end). The H-infinity index is Figure 7's
``sqrt(int |z|^2 dt / int |w|^2 dt)`` with ``z = C x + H u`` in the paper's units and ``w = (w_omega, w_xi)``.
"""

import numpy as np

from millsim.control.base import PAPER_C, PAPER_H
from millsim.sim.result import SimResult
from millsim.units import CM_S, DEG, KNM, MPA

SETTLING_BAND = 0.02


def _rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else 0.0


def _peak(a) -> float:
    return float(np.max(np.abs(a))) if a.size else 0.0


def settling_time_s(t, dev_theta, dev_sigma, band_theta, band_sigma, t0) -> float | None:
    """Time after t0 from which both deviations stay inside their bands; None if not settled at the end."""
    outside = (np.abs(dev_theta) > band_theta) | (np.abs(dev_sigma) > band_sigma)
    if not outside.any():
        return 0.0
    last = np.flatnonzero(outside)[-1]
    if last == t.size - 1:
        return None
    return float(t[last + 1] - t0)


def penalty_and_disturbance(r: SimResult, j: int, window):
    """z = C x + H u (eq 19, paper units) and w = (w_omega, w_xi) of looper j over the window (a boolean mask or
    a slice of the samples)."""
    t = r.t_s[window]
    d_theta = (r.theta_rad[window, j] - r.theta_ref_rad[window, j]) / DEG
    d_sigma = (r.sigma_pa[window, j] - r.sigma_ref_pa[window, j]) / MPA
    dt = np.diff(t, prepend=t[0]) if t.size else t
    # the integral states of eq (7), rebuilt from the recorded deviations
    x = np.column_stack(
        [
            np.cumsum(d_theta * dt),
            d_theta,
            r.omega_rad_s[window, j] / DEG,
            np.cumsum(d_sigma * dt),
            d_sigma,
            (r.torque_nm[window, j] - r.torque_ff_nm[window, j]) / KNM,
            (r.speed_m_s[window, j] - r.speed_ff_m_s[window, j]) / CM_S,
        ]
    )
    u = r.u0[window, j] + r.u1[window, j]
    return x @ PAPER_C.T + u @ PAPER_H.T, r.w_paper[window, j]


def hinf_index_trace(t, z, w) -> np.ndarray:
    """Figure 7: sqrt(int_t0^t |z|^2 / int_t0^t |w|^2) at every sample (nan before any disturbance)."""
    dt = np.diff(t, prepend=t[0])
    num = np.cumsum(np.sum(z**2, axis=1) * dt)
    den = np.cumsum(np.sum(w**2, axis=1) * dt)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, np.sqrt(num / np.where(den > 0, den, 1.0)), np.nan)


def looper_kpis(r: SimResult, j: int, window) -> dict:
    t = r.t_s[window]
    d_theta = (r.theta_rad[window, j] - r.theta_ref_rad[window, j]) / DEG
    d_sigma = (r.sigma_pa[window, j] - r.sigma_ref_pa[window, j]) / MPA
    u = r.u0[window, j] + r.u1[window, j]
    z, w = penalty_and_disturbance(r, j, window)
    index = hinf_index_trace(t, z, w)
    t0 = t[0] if t.size else 0.0
    return {
        "theta_rms_deg": _rms(d_theta),
        "theta_peak_deg": _peak(d_theta),
        "sigma_rms_mpa": _rms(d_sigma),
        "sigma_peak_mpa": _peak(d_sigma),
        "settling_time_s": settling_time_s(
            t,
            d_theta,
            d_sigma,
            SETTLING_BAND * r.theta_ref_rad[window, j] / DEG,
            SETTLING_BAND * r.sigma_ref_pa[window, j] / MPA,
            t0,
        ),
        "hinf_index": float(index[-1]) if index.size and np.isfinite(index[-1]) else None,
        "torque_effort_rms_knm": _rms(u[:, 0]),
        "speed_effort_rms_cm_s": _rms(u[:, 1]),
        "u1_rms": _rms(r.u1[window, j]),
    }


def stand_kpis(r: SimResult, i: int, window) -> dict:
    """Speed effort of a stand: how far its ASR reference moved from the trim."""
    dev = r.speed_ref_m_s[window, i] - r.speed_ff_m_s[window, i]
    return {"speed_effort_rms_m_s": _rms(dev), "speed_effort_peak_m_s": _peak(dev)}


def run_kpis(r: SimResult, window_start_s: float) -> dict:
    """KPIs of every looper (keyed by number) and stand (keyed by name) after ``window_start_s``."""
    # the samples from the window start on: a slice of the tail (the times ascend), not a mask to copy through
    window = slice(int(np.searchsorted(r.t_s, window_start_s - 1e-12)), None)
    return {
        "loopers": {str(n): looper_kpis(r, j, window) for j, n in enumerate(r.looper_numbers)},
        "stands": {name: stand_kpis(r, i, window) for i, name in enumerate(r.stand_names)},
    }


def mean_kpis(reports: list[dict]) -> dict:
    """Mean of each KPI over several runs (seeds); a KPI that is null in any run stays null."""

    def mean(values):
        return None if any(v is None for v in values) else float(np.mean(values))

    first = reports[0]
    return {
        group: {key: {k: mean([r[group][key][k] for r in reports]) for k in first[group][key]} for key in first[group]}
        for group in ("loopers", "stands")
    }
