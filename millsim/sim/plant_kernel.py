"""The compiled plant: a chunk's working state, the stage dx/dt of the coupled mill, and RK4.

``millsim.physics.mill.rhs`` is the readable reference this module is tested against (tests/sim/test_kernel.py).
The arithmetic follows it with exact rewrites for speed:

* sin(theta +/- angle) is expanded with the strip angles' sines and cosines (no arctan);
* sin and cos of the looper angle are computed once per step; the later stages turn them by the
  stage's small angle increment (``trig.rotate``, angle addition);
* the forward slip S_f = (R/h) gamma^2 = tan^2(phi), so 1 + S_f = 1 / cos^2(phi);
* what depends only on the gauges and resistances (the tension-free neutral angle, sqrt(h/R),
  sections, gauge ratios) is recomputed when those disturbances change, not at every stage;
* divisions by constants (time constants, inertias) are multiplications.

The engine's arrays keep the public state layout of ``millsim.physics.mill.Layout`` member by member;
a chunk's state is converted to the working rows (``slots.WORKING``) on the way in and out. The plant
parameters are chunk rows too (``pl``: ``slots.PLANT`` rows, stand or looper ``i`` of member ``b`` at
``i * width + b``), so every member of a batch may roll its own mill.
Disturbances are held over a control period (zero-order hold, like the controller output).
"""

import math

import numpy as np

from millsim.sim.jit import compiled
from millsim.sim.rows import at, chunk_width, padded, row_layout, unsigned
from millsim.sim.slots import (
    P_ARM,
    P_BOUNDARY_TENSION,
    P_DOWN_DIST,
    P_E_OVER_SPAN,
    P_ENTRY_H,
    P_EXIT_H,
    P_INV_INERTIA,
    P_INV_T_ASR,
    P_INV_T_ATR,
    P_LIFT0,
    P_LOOPER_WEIGHT,
    P_RESISTANCE,
    P_ROLL_RADIUS,
    P_STRIP_WEIGHT,
    P_UP_DIST,
    P_WIDTH,
    PAD,
    ROW,
    STAGE_SCRATCH,
    T_BASE,
    T_RATIO,
    T_ROWS,
    T_SECTION,
    T_SEEN_DH,
    T_SEEN_DK,
    T_TENSION_GAIN,
    T_WEIGHT,
    U_ROWS,
    U_SPEED,
    U_TORQUE,
    X_OMEGA,
    X_ROWS,
    X_SIGMA,
    X_SPEED,
    X_THETA,
    X_TORQUE,
)
from millsim.sim.trig import cos_neutral, rotate, sincos


@compiled()
def to_working(xp, n, width, xw):
    """Working rows ``xw`` of a chunk from its public state ``xp`` (n_states, width), flattened."""
    mw = (n - 1) * width
    xw[:] = 0.0
    for row in range(4):  # theta, omega, sigma, T_u: the first four blocks of the layout
        for q in range(mw):
            xw[at(row, q)] = xp[unsigned(row * mw + q)]
    for q in range(n * width):
        xw[at(X_SPEED, q)] = xp[unsigned(4 * mw + q)]


@compiled()
def to_public(xw, n, width, xp):
    mw = (n - 1) * width
    for row in range(4):
        for q in range(mw):
            xp[unsigned(row * mw + q)] = xw[at(row, q)]
    for q in range(n * width):
        xp[unsigned(4 * mw + q)] = xw[at(X_SPEED, q)]


# --- the plant ------------------------------------------------------------------------------------------


@compiled()
def gauge_terms(pl, n, d, width, terms):
    """The terms of a chunk of ``n`` stands that depend only on this period's gauges and resistances (``d`` as
    below), from its plant rows ``pl``.

    One flat loop over the padded row, as the stages run: every entry takes the same instructions whatever the
    chunk's width, so a member's terms, and its trajectory, do not depend on how many members share its chunk
    (nested loops over stands and members compiled to vector code at some widths and scalar code at others,
    whose logarithms and arctangents differ in the last bit). The padded entries hold whatever they compute.
    """
    m = n - 1
    mw, nw = m * width, n * width
    dh, dk = 3 * mw + nw, 3 * mw + 2 * nw
    for q in range(padded(nw)):
        h = pl[at(P_EXIT_H, q)] + d[unsigned(dh + q)]
        upstream = d[unsigned(dh + q - width)] if q >= width else 0.0  # the stand before's gauge change
        entry = pl[at(P_ENTRY_H, q)] + upstream
        red = (entry - h) / entry
        root_h_r = math.sqrt(h / pl[at(P_ROLL_RADIUS, q)])
        terms[at(T_BASE, q)] = (
            0.5 * math.atan(math.sqrt(red / (1.0 - red))) + math.pi / 8.0 * math.log(1.0 - red) * root_h_r
        )
        terms[at(T_TENSION_GAIN, q)] = 0.5 * root_h_r / (pl[at(P_RESISTANCE, q)] + d[unsigned(dk + q)])
        terms[at(T_SECTION, q)] = h * pl[at(P_WIDTH, q)]
        terms[at(T_WEIGHT, q)] = pl[at(P_STRIP_WEIGHT, q)] * h + pl[at(P_LOOPER_WEIGHT, q)]
        downstream = q + width if q < mw else q  # looper entries only: the next stand's gauge over this one's
        terms[at(T_RATIO, q)] = (pl[at(P_EXIT_H, downstream)] + d[unsigned(dh + downstream)]) / h
        terms[at(T_SEEN_DH, q)] = d[unsigned(dh + q)]
        terms[at(T_SEEN_DK, q)] = d[unsigned(dk + q)]


@compiled(inline=True)
def gather_period(dist, columns, k, b0, width, dc):
    """Period ``k``'s disturbances of members ``b0 ...`` into ``dc``: the public layout, ``width`` members side
    by side; spare members repeat the last one. Member b's are column ``columns[b]`` of ``dist`` (n_periods,
    n_dist, n_columns): members that share a disturbance source share its column."""
    real = min(width, columns.size - b0)
    for row in range(dist.shape[1]):
        source = dist[k, row]
        for b in range(real):
            dc[unsigned(row * width + b)] = source[columns[unsigned(b0 + b)]]
        for b in range(real, width):
            dc[unsigned(row * width + b)] = source[columns[unsigned(b0 + real - 1)]]


@compiled(inline=True)
def update_gauge_terms(pl, n, d, width, terms):
    """Recompute the gauge terms of a chunk if this period's gauge or resistance disturbances changed."""
    mw, nw = (n - 1) * width, n * width
    dh, dk = 3 * mw + nw, 3 * mw + 2 * nw
    changed = 0
    for q in range(nw):
        # true for the NaN that marks terms never computed, too; as integers, which LLVM ORs a vector at a time
        changed |= np.int64(terms[at(T_SEEN_DH, q)] != d[unsigned(dh + q)]) | np.int64(
            terms[at(T_SEEN_DK, q)] != d[unsigned(dk + q)]
        )
    if changed:
        gauge_terms(pl, n, d, width, terms)


@compiled(inline=True)
def stage(xin, d, uw, terms, pl, n, width, scratch, x0, acc, xnext, c, first, last):
    """One evaluation k = dx/dt of a chunk of ``n`` stands at ``xin``, folded into the Runge-Kutta sums
    of ``rk4_step``; ``d`` is the period's disturbances (``gather_period``, with PAD spare entries at
    the end), ``uw`` the actuator references. ``scratch`` is ``STAGE_SCRATCH``; its last two rows keep the sine
    and cosine of the angle at ``x0`` from the first stage. Inlined, so the flags fold away.

    Only the state entries are meaningful; the padded entries past them hold whatever they compute.
    """
    mw, nw = (n - 1) * width, n * width
    tension, slip1 = scratch[0], scratch[1]  # tension by interface: entry, loopers, exit
    sin0, cos0 = scratch[2], scratch[3]  # of the angle at the start of the step, from the first stage
    for b in range(width):
        tension[b] = pl[at(P_BOUNDARY_TENSION, b)]
        tension[nw + b] = pl[at(P_BOUNDARY_TENSION, width + b)]
    for q in range(mw):
        tension[unsigned(width + q)] = xin[at(X_SIGMA, q)]
    for q in range(padded(nw)):
        cos_phi = cos_neutral(
            terms[at(T_BASE, q)] + terms[at(T_TENSION_GAIN, q)] * (tension[unsigned(width + q)] - tension[q])
        )
        slip1[q] = 1.0 / (cos_phi * cos_phi)  # 1 + S_f
        _fold(
            X_SPEED,
            q,
            (uw[at(U_SPEED, q)] + d[unsigned(3 * mw + q)] - xin[at(X_SPEED, q)]) * pl[at(P_INV_T_ASR, q)],
            x0,
            acc,
            xnext,
            c,
            first,
            last,
        )
    if first:
        for q in range(padded(mw)):
            sin0[q], cos0[q] = sincos(xin[at(X_THETA, q)])
    for q in range(padded(mw)):
        arm = pl[at(P_ARM, q)]
        omega, sigma, torque = xin[at(X_OMEGA, q)], xin[at(X_SIGMA, q)], xin[at(X_TORQUE, q)]
        if first:
            st, ct = sin0[q], cos0[q]
        else:
            st, ct = rotate(sin0[q], cos0[q], xin[at(X_THETA, q)] - x0[at(X_THETA, q)])
        lift = arm * st + pl[at(P_LIFT0, q)]
        x1 = pl[at(P_UP_DIST, q)] + arm * ct
        x2 = pl[at(P_DOWN_DIST, q)] - arm * ct
        l1 = math.sqrt(x1 * x1 + lift * lift)
        l2 = math.sqrt(x2 * x2 + lift * lift)
        # R_l [sin(theta + beta) - sin(theta - alpha)] with tan(alpha) = lift/x1, tan(beta) = lift/x2
        f3 = arm * ((st * x2 + ct * lift) * l1 + (ct * lift - st * x1) * l2) / (l1 * l2)
        load = sigma * terms[at(T_SECTION, q)] * f3 + terms[at(T_WEIGHT, q)] * ct
        # (1 - S_b^{j+1}) V_{j+1} = (h_{j+1}/h_j)(1 + S_f^{j+1}) V_{j+1}
        gap = (
            slip1[q] * xin[at(X_SPEED, q)]
            - terms[at(T_RATIO, q)] * slip1[unsigned(width + q)] * xin[at(X_SPEED, width + q)]
            + d[unsigned(mw + q)]
        )
        _fold(X_THETA, q, omega, x0, acc, xnext, c, first, last)
        _fold(X_OMEGA, q, (torque - load + d[unsigned(q)]) * pl[at(P_INV_INERTIA, q)], x0, acc, xnext, c, first, last)
        _fold(X_SIGMA, q, pl[at(P_E_OVER_SPAN, q)] * (f3 * omega - gap), x0, acc, xnext, c, first, last)
        _fold(
            X_TORQUE,
            q,
            (uw[at(U_TORQUE, q)] + d[unsigned(2 * mw + q)] - torque) * pl[at(P_INV_T_ATR, q)],
            x0,
            acc,
            xnext,
            c,
            first,
            last,
        )


@compiled(inline=True)
def _fold(row, q, k, x0, acc, xnext, c, first, last):
    """RK4 bookkeeping of one derivative: acc = k1 + 2 k2 + 2 k3, xnext = x0 + c k (x0 + c (acc + k4) last)."""
    i = at(row, q)
    if last:
        xnext[i] = x0[i] + c * (acc[i] + k)
    else:
        xnext[i] = x0[i] + c * k
        acc[i] = k if first else acc[i] + 2.0 * k


@compiled()
def rk4_step(x, d, uw, terms, pl, n, width, dt, stage_a, stage_b, acc, scratch):
    """One classical Runge-Kutta step of a chunk, in place."""
    stage(x, d, uw, terms, pl, n, width, scratch, x, acc, stage_a, 0.5 * dt, True, False)
    stage(stage_a, d, uw, terms, pl, n, width, scratch, x, acc, stage_b, 0.5 * dt, False, False)
    stage(stage_b, d, uw, terms, pl, n, width, scratch, x, acc, stage_a, dt, False, False)
    stage(stage_a, d, uw, terms, pl, n, width, scratch, x, acc, stage_b, dt / 6.0, False, True)
    # not in place above: LLVM would see x0 and xnext overlap and fall back to scalar code
    for row in range(X_ROWS - 1):
        for q in range(padded(n * width)):
            x[at(row, q)] = stage_b[at(row, q)]


def working_state(x, n, width):
    """Working rows of a chunk from public states ``x`` (n_states, width)."""
    xw = np.zeros(X_ROWS * ROW)
    to_working(np.ascontiguousarray(x, dtype=float).reshape(-1), n, width, xw)
    return xw


@compiled()
def _derivative(xw, d, uw, terms, pl, n, width, out):
    """dx/dt of a chunk in working rows: a stage with x0 = 0 and c = 1 (exact: 0 + 1 k = k)."""
    stage(
        xw,
        d,
        uw,
        terms,
        pl,
        n,
        width,
        np.empty(STAGE_SCRATCH),
        np.zeros_like(xw),
        np.zeros_like(xw),
        out,
        1.0,
        True,
        False,
    )


def plant_rhs(x, u, d, plant, out):
    """dx/dt of the coupled mill for every column (member) of ``x`` (n_states, N), ``u`` and ``d``.

    Layout as millsim.physics.mill.Layout; ``plant`` from ``tables.pack_plant``, one for every member or
    (``slots.PLANT_ROWS``, n, N) one each. The fast path's own period terms and stage function, chunk by chunk.
    """
    n_states, n_members = x.shape
    n = plant.shape[1]
    m = n - 1
    width = chunk_width(n, n_members)
    for b0 in range(0, n_members, width):
        members = np.minimum(np.arange(b0, b0 + width), n_members - 1)
        pl = row_layout(plant[..., members] if plant.ndim == 3 else plant, width)
        xw = working_state(x[:, members], n, width)
        uw = np.zeros(U_ROWS * ROW)
        uw[U_TORQUE * ROW : U_TORQUE * ROW + m * width] = u[:m, members].reshape(-1)
        uw[U_SPEED * ROW : U_SPEED * ROW + n * width] = u[m:, members].reshape(-1)
        terms = np.full(T_ROWS * ROW, np.nan)
        dc = np.zeros(d.shape[0] * width + PAD)  # the padded loops read up to PAD past the end
        dc[: d.shape[0] * width] = d[:, members].reshape(-1)
        update_gauge_terms(pl, n, dc, width, terms)
        k = np.zeros_like(xw)
        _derivative(xw, dc, uw, terms, pl, n, width, k)
        chunk_out = np.empty(n_states * width)
        to_public(k, n, width, chunk_out)
        real = min(width, n_members - b0)
        out[:, b0 : b0 + real] = chunk_out.reshape(n_states, width)[:, :real]
