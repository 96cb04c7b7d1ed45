"""KPIs reduced block by block, many members at once: the figures of ``millsim.kpi.run_kpis`` without the traces.

A robustness sweep runs thousands of members and keeps none of their samples: ``KpiAccumulator.add`` folds
each advance of a ``BatchSimulation`` (its ``LaneBlock`` and the disturbances it ran through) into running
sums per member, looper and stand, and ``kpis(b)`` gives member ``b``'s report in the shape and with the
meaning of ``run_kpis`` (``tests/test_kpi_stream.py`` compares the two on the same runs). Memory is a few
floats per member, whatever the run's length.

Along the way it notes each member's first strip break and first excursion out of its looper's angle range
(``millsim.health``), over the whole run, not only the KPI window.

The fold is compiled (numba, plain IEEE arithmetic: no fast-math), since it reads every recorded sample and
must cost little beside the engine that wrote it: it reads the kernel's record buffer as it lies (a chunk's
members side by side), keeps its running figures member-innermost, and takes the members of a chunk in its
innermost loop, which the compiler turns into vector instructions. The H-infinity index needs ``|C x + H
u|^2`` with the paper's C and H of eq (19) (as ``run_kpis``); each of their rows weighs one entry of ``v = [x,
u]``, so that is ``sum_k w_k v_k^2`` with ``w`` the diagonal of ``M'M``, ``M = [C H]``.
"""

import math

import numba as nb
import numpy as np

from millsim.control.base import PAPER_C, PAPER_H
from millsim.health import angle_range_reason, strip_break_reason, strip_break_tension_pa
from millsim.kpi import SETTLING_BAND
from millsim.params import MillParams
from millsim.physics.mill import layout_of
from millsim.sim.rows import unsigned
from millsim.sim.slots import ROW
from millsim.units import CM_S, DEG, KNM, MPA

# the running figures of one looper of one member: acc[slot, looper, member]
(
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
    SETTLED_AT,  # the time of the sample after the last one outside the band (nan: none outside yet)
    PENDING,  # 1 while the last sample was outside the band
    LOOPER_SLOTS,
) = range(14)
STAND_SQ, STAND_PEAK, STAND_SLOTS = range(3)  # stands[slot, stand, member]
# a member's first strip break and first angle out of range: time, looper index, value (health[slot, member])
BREAK_T, BREAK_J, BREAK_VALUE, ANGLE_T, ANGLE_J, ANGLE_VALUE, HEALTH_SLOTS = range(7)


def _z_weights(C: np.ndarray, H: np.ndarray) -> np.ndarray:
    """The diagonal of ``M'M``, ``M = [C H]``: |C x + H u|^2 = sum_k w_k v_k^2 when M'M is diagonal."""
    M = np.hstack([C, H])
    Q = M.T @ M
    if np.any(Q - np.diag(np.diag(Q))):
        raise ValueError("kpi_stream: the rows of C and H must each weigh one entry of [x, u]")
    return np.diag(Q).copy()


Z_WEIGHTS = _z_weights(PAPER_C, PAPER_H)
# the paper's units per SI unit: multiplying by these instead of dividing by DEG, MPA, ... (within an ulp)
PER_DEG, PER_MPA, PER_KNM, PER_CM_S = 1 / DEG, 1 / MPA, 1 / KNM, 1 / CM_S


# what _fold reads of a member during a block, by looper: references, feed-forward, settling bands, limits
(
    C_THETA_REF,
    C_SIGMA_REF,
    C_TORQUE_FF,
    C_SPEED_FF,
    C_BAND_THETA,
    C_BAND_SIGMA,
    C_BREAK,
    C_THETA_MIN,
    C_THETA_MAX,
    C_SLOTS,
) = range(10)
LANES = ROW  # a chunk has at most ROW members (millsim.sim.rows.chunk_width)


@nb.njit(cache=True, error_model="numpy")
def _fold(acc, stands, health, b0, lanes, rec, m, n, t, dt, inside, consts, stand_ff):
    """Fold the records ``rec`` (n_rec, record_size * width) of one chunk, members ``b0 .. b0 + lanes - 1``, into
    the running figures ``acc``, ``stands`` and ``health`` (slot, looper or stand, member).

    ``dt[i]`` weighs record i in the window's integrals (0 for the window's first), ``inside[i]`` says whether
    it is in the window; ``consts[slot, j, b]`` (``C_*``) and ``stand_ff[s, b]`` are member b's values during
    the block. A record holds, for every member of the chunk side by
    side, x, then u, then u0, u1 and s by component and looper (``kernel._record``).

    The running figures of the chunk are worked on in rows of ``LANES`` entries (slot by slot), a stride the
    compiler knows, so it can prove the slots apart and take the members' loop in vector instructions.
    """
    width = rec.shape[1] // ((4 * m + n) + (m + n) + 6 * m)
    mw, out = m * width, (5 * m + 2 * n) * width  # where u0, u1, s start
    work, hold = _rows(acc, b0, lanes), _rows(health.reshape(HEALTH_SLOTS, 1, -1), b0, lanes)
    cw, sw = _rows(consts, b0, lanes), _rows(stands, b0, lanes)
    w = Z_WEIGHTS
    for i in range(rec.shape[0]):
        r = rec[i]
        ti, dti = t[i], dt[i]
        for j in range(m):
            a, c = j * LOOPER_SLOTS * LANES, j * C_SLOTS * LANES
            for lane in range(lanes):
                x = j * width + lane  # this looper's angle in the record
                theta, sigma = r[unsigned(x)], r[unsigned(x + 2 * mw)]
                broke = sigma >= cw[_at(c, C_BREAK, lane)] and math.isnan(hold[_at(0, BREAK_T, lane)])
                swung = theta < cw[_at(c, C_THETA_MIN, lane)] or theta > cw[_at(c, C_THETA_MAX, lane)]
                swung = swung and math.isnan(hold[_at(0, ANGLE_T, lane)])
                _note(hold, BREAK_T, lane, broke, ti, j, sigma)
                _note(hold, ANGLE_T, lane, swung, ti, j, theta)
            if not inside[i]:
                continue
            for lane in range(lanes):
                x, y = j * width + lane, out + j * width + lane  # its state, its u0[:, 0]
                theta_ref, sigma_ref = cw[_at(c, C_THETA_REF, lane)], cw[_at(c, C_SIGMA_REF, lane)]
                d_theta = (r[unsigned(x)] - theta_ref) * PER_DEG
                d_sigma = (r[unsigned(x + 2 * mw)] - sigma_ref) * PER_MPA
                work[_at(a, THETA_SQ, lane)] += d_theta * d_theta
                work[_at(a, THETA_PEAK, lane)] = max(work[_at(a, THETA_PEAK, lane)], abs(d_theta))
                work[_at(a, SIGMA_SQ, lane)] += d_sigma * d_sigma
                work[_at(a, SIGMA_PEAK, lane)] = max(work[_at(a, SIGMA_PEAK, lane)], abs(d_sigma))
                q = work[_at(a, Q, lane)] + d_theta * dti
                p = work[_at(a, P, lane)] + d_sigma * dti
                work[_at(a, Q, lane)], work[_at(a, P, lane)] = q, p
                u1t, u1v = r[unsigned(y + 2 * mw)], r[unsigned(y + 3 * mw)]
                ut, uv = r[unsigned(y)] + u1t, r[unsigned(y + mw)] + u1v
                work[_at(a, TORQUE_SQ, lane)] += ut * ut
                work[_at(a, SPEED_SQ, lane)] += uv * uv
                work[_at(a, U1_SQ, lane)] += u1t * u1t + u1v * u1v
                torque = (r[unsigned(x + 3 * mw)] - cw[_at(c, C_TORQUE_FF, lane)]) * PER_KNM
                speed = (r[unsigned(x + 4 * mw)] - cw[_at(c, C_SPEED_FF, lane)]) * PER_CM_S  # the upstream stand's
                omega = r[unsigned(x + mw)] * PER_DEG
                z_sq = w[0] * q * q + w[1] * d_theta * d_theta + w[2] * omega * omega + w[3] * p * p
                z_sq += w[4] * d_sigma * d_sigma + w[5] * torque * torque + w[6] * speed * speed
                z_sq += w[7] * ut * ut + w[8] * uv * uv
                work[_at(a, Z_SQ, lane)] += z_sq * dti
                # settling: both deviations inside a band of 2 % of the references in force at this sample; a
                # sample after one outside may start the settled tail
                outside = abs(d_theta) > cw[_at(c, C_BAND_THETA, lane)] or abs(d_sigma) > cw[_at(c, C_BAND_SIGMA, lane)]
                settled = ti if work[_at(a, PENDING, lane)] == 1.0 else work[_at(a, SETTLED_AT, lane)]
                work[_at(a, SETTLED_AT, lane)] = math.inf if outside else settled
                work[_at(a, PENDING, lane)] = 1.0 if outside else 0.0
        for s in range(n if inside[i] else 0):
            for lane in range(lanes):
                dev = (
                    r[unsigned((5 * m + n + s) * width + lane)] - stand_ff[s, unsigned(b0 + lane)]
                )  # speed reference, less ff
                sa = s * STAND_SLOTS * LANES
                sw[_at(sa, STAND_SQ, lane)] += dev * dev
                sw[_at(sa, STAND_PEAK, lane)] = max(sw[_at(sa, STAND_PEAK, lane)], abs(dev))
    _unrows(work, acc, b0, lanes)
    _unrows(hold, health.reshape(HEALTH_SLOTS, 1, -1), b0, lanes)
    _unrows(sw, stands, b0, lanes)


@nb.njit(cache=True, error_model="numpy")
def _fold_w_sq(w_sq, dist, rows, w_cols, columns, dt, inside):
    """Add ``int |w|^2 dt`` over the window's records to ``w_sq`` (looper, member): member b's disturbances are
    column ``columns[b]`` of ``dist`` (n_periods, n_disturbances, sources), record i's row ``rows[i]``. Apart
    from ``_fold``, whose members' loop then reads nothing but the records and stays in vector instructions
    (a gather from ``dist`` kept it scalar); the terms and their order are the same."""
    for b in range(columns.size):
        col = columns[b]
        for j in range(w_sq.shape[0]):
            total = w_sq[j, b]
            for i in range(rows.size):
                if inside[i]:
                    w_omega, w_xi = (
                        dist[rows[i], w_cols[0] + j, col] * PER_KNM,
                        dist[rows[i], w_cols[1] + j, col] * PER_CM_S,
                    )
                    total += (w_omega * w_omega + w_xi * w_xi) * dt[i]
            w_sq[j, b] = total


@nb.njit(inline="always")
def _at(base, slot, lane):
    return unsigned(base + slot * LANES + lane)


@nb.njit(inline="always")
def _note(hold, slot, lane, happened, ti, j, value):
    """The first time, looper and value of a failure (slots ``slot``, ``slot + 1``, ``slot + 2``)."""
    t_at, j_at, value_at = _at(0, slot, lane), _at(0, slot + 1, lane), _at(0, slot + 2, lane)
    hold[t_at] = ti if happened else hold[t_at]
    hold[j_at] = j if happened else hold[j_at]
    hold[value_at] = value if happened else hold[value_at]


@nb.njit(inline="always")
def _rows(table, b0, lanes):
    """Members ``b0 ...`` of ``table`` (slot, entry, member) as rows of LANES entries, entry by entry, slot by slot."""
    slots, entries = table.shape[0], table.shape[1]
    rows = np.zeros(entries * slots * LANES)
    for e in range(entries):
        for k in range(slots):
            for lane in range(lanes):
                rows[(e * slots + k) * LANES + lane] = table[k, e, b0 + lane]
    return rows


@nb.njit(inline="always")
def _unrows(rows, table, b0, lanes):
    """``_rows`` undone: the rows written back into ``table``."""
    slots, entries = table.shape[0], table.shape[1]
    for e in range(entries):
        for k in range(slots):
            for lane in range(lanes):
                table[k, e, b0 + lane] = rows[(e * slots + k) * LANES + lane]


class KpiAccumulator:
    """Running KPIs of the members of one batch, folded in advance by advance (``add``).

    ``params[b]`` is member b's mill (its angle ranges and strip break tensions); ``window_start_s`` where the
    KPI window starts (``Scenario.window_start_s``).
    """

    def __init__(self, params: list[MillParams], window_start_s: float):
        first = params[0]
        self.looper_numbers, self.stand_names = first.looper_numbers, first.stands.names
        self.layout = layout_of(first)
        self.params = params
        self.window_start_s = window_start_s - 1e-12  # as run_kpis: a sample at the start is in
        limits = [[strip_break_tension_pa(p), p.loopers.theta_min_rad, p.loopers.theta_max_rad] for p in params]
        self.limits = np.ascontiguousarray(np.moveaxis(np.array(limits), 0, -1))
        self.loopers = np.zeros((LOOPER_SLOTS, first.n_loopers, len(params)))
        self.loopers[SETTLED_AT] = np.nan
        self.stands = np.zeros((STAND_SLOTS, first.n_stands, len(params)))
        self.health = np.full((HEALTH_SLOTS, len(params)), np.nan)
        self._consts: np.ndarray | None = None  # the members' references during the blocks (references_changed)
        self._stand_ff = np.empty(0)
        self.samples = 0  # in the window so far (the same for every member still running)
        self.t_first = self.t_last = math.nan

    def add(self, lanes, dist: np.ndarray, k0: int, period_s: float, banks) -> None:
        """Fold one advance: its ``LaneBlock``, the disturbances it ran through (``dist``, from period ``k0``)
        and each member's controller table during it (``banks[b]``, for the references and feed-forward, read at
        the first ``add`` and after ``references_changed``).

        Members that stopped fold what the block holds for them, which is not theirs: their outcome is the
        engine's status, not these figures."""
        m, n = self.layout.n_loopers, self.layout.n_stands
        if self._consts is None:
            self._consts, self._stand_ff = self._references(banks)
        consts, stand_ff = self._consts, self._stand_ff
        t = lanes.k * period_s
        inside = t >= self.window_start_s  # the window is a tail of the run
        # a window sample's weight in the integrals: the time since the window sample before it (0 for the first)
        previous = np.concatenate(([self.t_last], t[:-1]))
        previous_inside = np.concatenate(([not math.isnan(self.t_last)], inside[:-1]))
        dt = np.where(previous_inside, t - previous, 0.0)
        w_cols = (self.layout.w_omega.start, self.layout.w_xi.start)
        _fold_w_sq(self.loopers[W_SQ], dist, lanes.k - k0, w_cols, lanes.columns, dt, inside)
        for c in range(lanes.records.shape[0]):
            b0 = c * lanes.width
            count = min(lanes.width, len(self.params) - b0)
            _fold(
                self.loopers,
                self.stands,
                self.health,
                b0,
                count,
                lanes.records[c],
                m,
                n,
                t,
                dt,
                inside,
                consts,
                stand_ff,
            )
        if inside.any():
            self.samples += int(inside.sum())
            self.t_first = self.t_first if not math.isnan(self.t_first) else float(t[inside][0])
            self.t_last = float(t[inside][-1])

    def references_changed(self) -> None:
        """Say that a member's references or feed-forward changed (a setpoint event): the next ``add`` reads them
        from the controller tables again instead of the copy it keeps between blocks."""
        self._consts = None

    def _references(self, banks) -> tuple[np.ndarray, np.ndarray]:
        m = self.layout.n_loopers
        consts = np.empty((C_SLOTS, m, len(banks)))
        consts[C_THETA_REF] = np.array([b.theta_ref for b in banks]).T
        consts[C_SIGMA_REF] = np.array([b.sigma_ref for b in banks]).T
        consts[C_TORQUE_FF] = np.array([b.torque_ff for b in banks]).T
        stand_ff = np.ascontiguousarray(np.array([b.speed_ff for b in banks]).T)
        consts[C_SPEED_FF] = stand_ff[:m]  # looper j's upstream stand is stand j
        consts[C_BAND_THETA] = SETTLING_BAND * consts[C_THETA_REF] / DEG  # as run_kpis computes its bands
        consts[C_BAND_SIGMA] = SETTLING_BAND * consts[C_SIGMA_REF] / MPA
        consts[C_BREAK : C_THETA_MAX + 1] = self.limits
        return consts, stand_ff

    def kpis(self, b: int) -> dict:
        """Member ``b``'s KPIs, as ``millsim.kpi.run_kpis`` reports them."""
        loopers = {str(n): self._looper_report(self.loopers[:, j, b]) for j, n in enumerate(self.looper_numbers)}
        stands = {name: self._stand_report(self.stands[:, i, b]) for i, name in enumerate(self.stand_names)}
        return {"loopers": loopers, "stands": stands}

    def failure(self, b: int) -> tuple[str, str]:
        """("strip-break" or "angle-range", its one line) for the first of the two in member ``b``'s run, or
        ("ok", "")."""
        h = self.health[:, b]
        found = [
            (t, kind) for t, kind in ((h[BREAK_T], "strip-break"), (h[ANGLE_T], "angle-range")) if not math.isnan(t)
        ]
        if not found:
            return "ok", ""
        t, kind = min(found)
        p = self.params[b]
        if kind == "strip-break":
            j = int(h[BREAK_J])
            return kind, strip_break_reason(p.looper_numbers[j], h[BREAK_VALUE], t, self.limits[0, j, b])
        return kind, angle_range_reason(p.looper_numbers[int(h[ANGLE_J])], h[ANGLE_VALUE], t, p)

    def _looper_report(self, a: np.ndarray) -> dict:
        n = self.samples
        index = math.sqrt(a[Z_SQ] / a[W_SQ]) if a[W_SQ] > 0 else math.nan
        if math.isnan(a[SETTLED_AT]):  # never outside the band
            settling: float | None = 0.0
        else:
            settling = None if a[PENDING] else float(a[SETTLED_AT] - self.t_first)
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

    def _stand_report(self, a: np.ndarray) -> dict:
        return {"speed_effort_rms_m_s": _rms(a[STAND_SQ], self.samples), "speed_effort_peak_m_s": float(a[STAND_PEAK])}


def _rms(sum_sq: float, count: float) -> float:
    return math.sqrt(sum_sq / count) if count else 0.0
