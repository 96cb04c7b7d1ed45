"""KPIs reduced block by block, many members at once: the figures of ``millsim.kpi.run_kpis`` without the traces.

A robustness sweep runs thousands of members and keeps none of their samples: ``KpiAccumulator.add`` folds
each advance of a ``BatchSimulation`` (its ``LaneBlock`` and the disturbances it ran through) into running
sums per member, looper and stand, and ``kpis(b)`` gives member ``b``'s report in the shape and with the
meaning of ``run_kpis`` (``tests/test_kpi_stream.py`` compares the two on the same runs). Memory is a few
floats per member, whatever the run's length.

Along the way it notes each member's first strip break and first excursion out of its looper's angle range
(``millsim.health``), over the whole run, not only the KPI window.

The fold is compiled (numba, plain IEEE arithmetic: no fast-math), since it reads every recorded sample and
must cost little beside the engine that wrote it. The H-infinity index needs ``|C x + H u|^2``; with ``v =
[x, u]`` and ``M = [C H]`` that is ``v' (M'M) v``, summed over the nonzero entries of ``M'M`` only (nine for
the paper's weights).
"""

import math

import numba as nb
import numpy as np

from millsim.control.base import PAPER_C, PAPER_H
from millsim.health import angle_range_reason, strip_break_reason, strip_break_tension_pa
from millsim.kpi import SETTLING_BAND
from millsim.params import MillParams
from millsim.physics.mill import layout_of
from millsim.units import CM_S, DEG, KNM, MPA

# the running figures of one looper of one member
(
    N,  # samples in the window
    THETA_SQ,
    THETA_PEAK,
    SIGMA_SQ,
    SIGMA_PEAK,
    Q,  # the integral states of eq (7), from the window start
    P,
    Z_SQ,  # int |z|^2 dt
    W_SQ,  # int |w|^2 dt
    TORQUE_SQ,
    SPEED_SQ,
    U1_SQ,
    T_FIRST,
    T_LAST,
    SETTLED_AT,  # the time of the sample after the last one outside the band (nan: none outside yet)
    PENDING,  # 1 while the last sample was outside the band
    LOOPER_SLOTS,
) = range(17)
STAND_N, STAND_SQ, STAND_PEAK, STAND_SLOTS = range(4)
# a member's first strip break and first angle out of range: time, looper index, value
BREAK_T, BREAK_J, BREAK_VALUE, ANGLE_T, ANGLE_J, ANGLE_VALUE, HEALTH_SLOTS = range(7)


def _quadratic_terms(C: np.ndarray, H: np.ndarray) -> np.ndarray:
    """The nonzero entries (a, b, coefficient) of ``M'M`` with ``M = [C H]``, the upper triangle doubled."""
    M = np.hstack([C, H])
    Q = M.T @ M
    a, b = np.nonzero(np.triu(Q))
    return np.column_stack([a, b, np.where(a == b, 1.0, 2.0) * Q[a, b]])


@nb.njit(cache=True, error_model="numpy")
def _fold(acc, stands, health, b0, counts, t, x, u, u0, u1, refs, dist, rows, w_cols, limits, window_start, terms):
    """Fold the records of one chunk (members ``b0 ...``, lane first) into the running figures.

    ``refs[b]`` is member b's [theta_ref (m), sigma_ref (m), speed_ff (n), torque_ff (m)] during the block,
    ``limits[b]`` its [strip break tension, theta_min, theta_max] by looper; ``rows[i]`` the row of ``dist``
    (n_periods, n_disturbances, members) of record ``i`` and ``w_cols`` its w_omega and w_xi columns.
    """
    width, m, n = x.shape[0], acc.shape[1], stands.shape[1]
    v = np.zeros(9)
    for lane in range(min(width, counts.size - b0)):
        b = b0 + lane
        for i in range(counts[b]):
            ti = t[i]
            inside = ti >= window_start
            for j in range(m):
                theta, sigma = x[lane, i, j], x[lane, i, 2 * m + j]
                if sigma >= limits[b, 0, j] and math.isnan(health[b, BREAK_T]):
                    health[b, BREAK_T], health[b, BREAK_J], health[b, BREAK_VALUE] = ti, j, sigma
                if (theta < limits[b, 1, j] or theta > limits[b, 2, j]) and math.isnan(health[b, ANGLE_T]):
                    health[b, ANGLE_T], health[b, ANGLE_J], health[b, ANGLE_VALUE] = ti, j, theta
                if not inside:
                    continue
                a = acc[b, j]
                dt = 0.0 if a[N] == 0.0 else ti - a[T_LAST]
                if a[N] == 0.0:
                    a[T_FIRST] = ti
                a[N] += 1.0
                a[T_LAST] = ti
                _fold_looper(a, dt, x[lane, i], u0[lane, i, j], u1[lane, i, j], refs[b], j, m, n, v, terms)
                w_omega = dist[rows[i], w_cols[0] + j, b] / KNM
                w_xi = dist[rows[i], w_cols[1] + j, b] / CM_S
                a[W_SQ] += (w_omega * w_omega + w_xi * w_xi) * dt
            for s in range(n if inside else 0):
                dev = u[lane, i, m + s] - refs[b, 2 * m + s]
                stands[b, s, STAND_N] += 1.0
                stands[b, s, STAND_SQ] += dev * dev
                stands[b, s, STAND_PEAK] = max(stands[b, s, STAND_PEAK], abs(dev))


@nb.njit(inline="always")
def _fold_looper(a, dt, xi, u0, u1, refs, j, m, n, v, terms):
    """One window sample of looper ``j`` (state ``xi``, controller outputs ``u0``, ``u1``) into ``a``."""
    theta_ref, sigma_ref = refs[j], refs[m + j]
    speed_ff, torque_ff = refs[2 * m + j], refs[2 * m + n + j]
    d_theta = (xi[j] - theta_ref) / DEG
    d_sigma = (xi[2 * m + j] - sigma_ref) / MPA
    a[THETA_SQ] += d_theta * d_theta
    a[THETA_PEAK] = max(a[THETA_PEAK], abs(d_theta))
    a[SIGMA_SQ] += d_sigma * d_sigma
    a[SIGMA_PEAK] = max(a[SIGMA_PEAK], abs(d_sigma))
    a[Q] += d_theta * dt
    a[P] += d_sigma * dt
    ut, uv = u0[0] + u1[0], u0[1] + u1[1]
    a[TORQUE_SQ] += ut * ut
    a[SPEED_SQ] += uv * uv
    a[U1_SQ] += u1[0] * u1[0] + u1[1] * u1[1]
    v[0], v[1], v[2], v[3], v[4] = a[Q], d_theta, xi[m + j] / DEG, a[P], d_sigma
    v[5], v[6], v[7], v[8] = (xi[3 * m + j] - torque_ff) / KNM, (xi[4 * m + j] - speed_ff) / CM_S, ut, uv
    z_sq = 0.0
    for r in range(terms.shape[0]):
        z_sq += terms[r, 2] * v[int(terms[r, 0])] * v[int(terms[r, 1])]
    a[Z_SQ] += z_sq * dt
    # settling: both deviations inside a band of 2 % of the references in force at this sample
    outside = abs(d_theta) > SETTLING_BAND * theta_ref / DEG or abs(d_sigma) > SETTLING_BAND * sigma_ref / MPA
    if a[PENDING] == 1.0:  # the last sample was outside: this one may be the first of the settled tail
        a[SETTLED_AT], a[PENDING] = a[T_LAST], 0.0  # T_LAST: this sample's time
    if outside:
        a[SETTLED_AT], a[PENDING] = math.inf, 1.0


class KpiAccumulator:
    """Running KPIs of the members of one batch, folded in advance by advance (``add``).

    ``params[b]`` is member b's mill (its angle ranges and strip break tensions); ``window_start_s`` where the
    KPI window starts (``Scenario.window_start_s``); the H-infinity index weights C and H default to the
    paper's (eq 19).
    """

    def __init__(self, params: list[MillParams], window_start_s: float, C=PAPER_C, H=PAPER_H):
        first = params[0]
        self.looper_numbers, self.stand_names = first.looper_numbers, first.stands.names
        self.layout = layout_of(first)
        self.params = params
        self.window_start_s = window_start_s - 1e-12  # as run_kpis: a sample at the start is in
        self.limits = np.array(
            [[strip_break_tension_pa(p), p.loopers.theta_min_rad, p.loopers.theta_max_rad] for p in params]
        )
        self.loopers = np.zeros((len(params), first.n_loopers, LOOPER_SLOTS))
        self.loopers[..., SETTLED_AT] = np.nan
        self.stands = np.zeros((len(params), first.n_stands, STAND_SLOTS))
        self.health = np.full((len(params), HEALTH_SLOTS), np.nan)
        self._terms = _quadratic_terms(np.asarray(C, dtype=float), np.asarray(H, dtype=float))

    def add(self, lanes, dist: np.ndarray, k0: int, period_s: float, banks) -> None:
        """Fold one advance: its ``LaneBlock``, the disturbances it ran through (``dist``, from period ``k0``)
        and each member's controller table during it (``banks[b]``, for the references and feed-forward)."""
        refs = np.array([np.concatenate((b.theta_ref, b.sigma_ref, b.speed_ff, b.torque_ff)) for b in banks])
        t = lanes.k * period_s
        rows = lanes.k - k0
        w_cols = np.array([self.layout.w_omega.start, self.layout.w_xi.start])
        for c, (x, u, u0, u1, _s) in enumerate(lanes.chunks):
            _fold(
                self.loopers,
                self.stands,
                self.health,
                c * lanes.width,
                lanes.counts,
                t,
                x,
                u,
                u0,
                u1,
                refs,
                dist,
                rows,
                w_cols,
                self.limits,
                self.window_start_s,
                self._terms,
            )

    def kpis(self, b: int) -> dict:
        """Member ``b``'s KPIs, as ``millsim.kpi.run_kpis`` reports them."""
        return {
            "loopers": {str(n): _looper_report(self.loopers[b, j]) for j, n in enumerate(self.looper_numbers)},
            "stands": {name: _stand_report(self.stands[b, i]) for i, name in enumerate(self.stand_names)},
        }

    def failure(self, b: int) -> tuple[str, str]:
        """("strip-break" or "angle-range", its one line) for the first of the two in member ``b``'s run, or
        ("ok", "")."""
        h = self.health[b]
        found = [(h[BREAK_T], "strip-break"), (h[ANGLE_T], "angle-range")]
        found = [(t, kind) for t, kind in found if not math.isnan(t)]
        if not found:
            return "ok", ""
        t, kind = min(found)
        p = self.params[b]
        if kind == "strip-break":
            j = int(h[BREAK_J])
            return kind, strip_break_reason(p.looper_numbers[j], h[BREAK_VALUE], t, self.limits[b, 0, j])
        return kind, angle_range_reason(p.looper_numbers[int(h[ANGLE_J])], h[ANGLE_VALUE], t, p)


def _rms(sum_sq: float, count: float) -> float:
    return math.sqrt(sum_sq / count) if count else 0.0


def _looper_report(a: np.ndarray) -> dict:
    n = a[N]
    index = math.sqrt(a[Z_SQ] / a[W_SQ]) if a[W_SQ] > 0 else math.nan
    if math.isnan(a[SETTLED_AT]):  # never outside the band
        settling: float | None = 0.0
    else:
        settling = None if a[PENDING] else float(a[SETTLED_AT] - a[T_FIRST])
    return {
        "theta_rms_deg": _rms(a[THETA_SQ], n),
        "theta_peak_deg": float(a[THETA_PEAK]),
        "sigma_rms_mpa": _rms(a[SIGMA_SQ], n),
        "sigma_peak_mpa": float(a[SIGMA_PEAK]),
        "settling_time_s": settling,
        "hinf_index": index if math.isfinite(index) else None,
        "torque_effort_rms_knm": _rms(a[TORQUE_SQ], n),
        "speed_effort_rms_cm_s": _rms(a[SPEED_SQ], n),
        "u1_rms": _rms(a[U1_SQ], 2 * n),
    }


def _stand_report(a: np.ndarray) -> dict:
    return {"speed_effort_rms_m_s": _rms(a[STAND_SQ], a[STAND_N]), "speed_effort_peak_m_s": float(a[STAND_PEAK])}
