"""The compiled hot path: many runs of one mill through blocks of control periods, in numba.

One code path serves a single run and a batch: members go ``width`` to a chunk (``millsim.sim.rows``),
every chunk runs through each tile of periods while its disturbances and working set are in the cache,
and every period samples the looper controllers (``control_kernel``), records what was asked for and
takes the RK4 substeps of the plant (``plant_kernel``). Parameters are flat float tables laid out by
``millsim.sim.slots``, member by member (``tables.pack_plant`` and ``tables.Bank`` fill them), so the
members of a batch may differ in their plants as in their controllers; scratch is allocated once per
``advance``. A member stops when its strip goes slack or its state stops being finite; the others go on.

The engine imports this module; ``plant_rhs``, ``control_step`` and ``looper_state`` are the entries for
one mill outside the loop (tests, events).
"""

import math

import numpy as np

from millsim.sim.control_kernel import control, control_step, looper_state
from millsim.sim.jit import compiled
from millsim.sim.plant_kernel import (
    gather_period,
    plant_rhs,
    rk4_step,
    to_public,
    to_working,
    update_gauge_terms,
)
from millsim.sim.rows import at, chunk_width, member_columns, unsigned
from millsim.sim.slots import (
    CS_U0,
    PAD,
    ROW,
    STAGE_SCRATCH,
    T_ROWS,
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

__all__ = [
    "DIVERGED",
    "OK",
    "SLACK",
    "advance",
    "chunk_width",
    "control_step",
    "looper_state",
    "member_columns",
    "plant_rhs",
    "record_size",
]

# a member's status
OK, DIVERGED, SLACK = 0, 1, 2


def record_size(n_stands: int) -> int:
    """Floats per member in a record: state, references, then u0, u1, s by looper (paper units)."""
    m = n_stands - 1
    return (4 * m + n_stands) + (m + n_stands) + 6 * m


@compiled(inline=True)
def _record(xw, csc, uw, n, width, rec):
    """This period's state, references and controller outputs of a chunk into one record ``rec``: x and u
    in the public layouts (blocks of ``width`` members side by side), then u0[:, 0], u0[:, 1], u1[:, 0],
    u1[:, 1], s[:, 0], s[:, 1], each a block of loopers by member."""
    m = n - 1
    mw, nw = m * width, n * width
    to_public(xw, n, width, rec)
    base = 4 * mw + nw
    for q in range(mw):
        rec[unsigned(base + q)] = uw[at(U_TORQUE, q)]
    for q in range(nw):
        rec[unsigned(base + mw + q)] = uw[at(U_SPEED, q)]
    base += mw + nw
    for col in range(6):  # u0, u1, s: column CS_U0 + col is component col % 2 of part col // 2
        for q in range(mw):
            rec[unsigned(base + col * mw + q)] = csc[at(CS_U0 + col, q)]


@compiled(inline=True)
def _check_members(n, width, xw, csc, b0, k, status, done, hold_x, hold_cs):
    """Stop members whose strip went slack or whose state is not finite; returns how many still run.

    A member's states are summed: the sum is not finite if a state is not (or if the sum overflows,
    which is as good as diverged).
    """
    m = n - 1
    running = 0
    for b in range(min(width, status.size - b0)):
        member = b0 + b
        if status[member] != OK:
            continue
        done[member] = k + 1
        total = xw[at(X_SPEED, m * width + b)]
        slack = False
        for j in range(m):
            q = j * width + b
            sigma = xw[at(X_SIGMA, q)]
            total += xw[at(X_THETA, q)] + xw[at(X_OMEGA, q)] + sigma + xw[at(X_TORQUE, q)] + xw[at(X_SPEED, q)]
            slack = slack or sigma <= 0.0
        finite = math.isfinite(total)
        if finite and not slack:
            running += 1
            continue
        status[member] = DIVERGED if not finite else SLACK
        _copy_member(xw, hold_x, width, b)
        _copy_member(csc, hold_cs, width, b)
    return running


@compiled()
def _copy_member(source, target, width, b):
    """Member ``b``'s entries of every row of ``source`` into ``target``."""
    for row in range(source.size // ROW):
        for q in range(b, ROW - ROW % width, width):
            target[at(row, q)] = source[at(row, q)]


@compiled()
def _mirror_spare_members(rows, width, real):
    """Spare members of a chunk copy its last member, so they compute nothing it does not."""
    for row in range(rows.size // ROW):
        for q in range(0, ROW - ROW % width, width):
            for b in range(real, width):
                rows[at(row, q + b)] = rows[at(row, q + real - 1)]


@compiled()
def _advance_chunk(
    xw,
    csc,
    bankc,
    terms,
    hold_x,
    hold_cs,
    pl,
    n,
    dist,
    columns,
    k0,
    k1,
    b0,
    width,
    period,
    substeps,
    k_offset,
    record_every,
    rec,
    status,
    done,
    scratch,
):
    """Run the members ``b0 ...`` of one chunk through periods ``k0 <= k < k1`` of ``dist``, recording
    into ``rec`` (n_rec, record_size * width); returns whether any of them still runs."""
    uw, stage_a, stage_b, acc, work, d = scratch
    mw = (n - 1) * width
    dt = period / substeps
    first = (-k_offset) % record_every
    for k in range(k0, k1):
        gather_period(dist, columns, k, b0, width, d)
        control(xw, csc, bankc, period, width, mw, uw)
        if (k_offset + k) % record_every == 0:
            _record(xw, csc, uw, n, width, rec[(k - first) // record_every])
        update_gauge_terms(pl, n, d, width, terms)
        for _ in range(substeps):
            rk4_step(xw, d, uw, terms, pl, n, width, dt, stage_a, stage_b, acc, work)
        if _check_members(n, width, xw, csc, b0, k, status, done, hold_x, hold_cs) == 0:
            return False
    return True


@compiled()
def advance(x, cs, bank, plant, n, dist, columns, period, substeps, k_offset, record_every, rec, status, done):
    """Run ``dist.shape[0]`` control periods of every member of a mill of ``n`` stands from state ``x`` (in
    place).

    Member ``b`` is member ``b % width`` of chunk ``b // width``: ``x`` (n_chunks, n_states, width) in the
    public layout, ``cs`` (n_chunks, CS_SIZE * ROW), ``bank`` (n_chunks, BANK_SLOTS * ROW) and ``plant``
    (n_chunks, PLANT_ROWS * ROW) in chunk rows (looper or stand j of member b at ``j * width + b``);
    ``dist`` (n_periods, n_disturbances, n_columns), member b's in column ``columns[b]``; ``rec`` (n_chunks,
    n_rec, record_size * width) the records (``_record``) of the periods whose global index
    ``k_offset + k`` is a multiple of ``record_every``.

    The periods are taken in tiles of about a megabyte of disturbances, every chunk running through a
    tile while it is in the cache. A member stops after the period in which its strip goes slack (a
    tension at or below zero) or a state stops being finite: ``status[b]`` says why and ``done[b]`` how
    many periods it completed; its state and controller state stay as they were then. Members whose
    ``status`` is not OK on entry do not move. Returns the most periods a member ran.
    """
    n_chunks, width = x.shape[0], x.shape[2]
    n_members = status.size
    n_work = X_ROWS * ROW
    xw, hold_x = np.zeros((n_chunks, n_work)), np.zeros((n_chunks, n_work))
    terms, hold_cs = np.full((n_chunks, T_ROWS * ROW), np.nan), cs.copy()
    scratch = (
        np.zeros(U_ROWS * ROW),
        np.zeros(n_work),
        np.zeros(n_work),
        np.zeros(n_work),
        np.zeros(STAGE_SCRATCH),
        np.zeros(dist.shape[1] * width + PAD),
    )  # the padded loops read up to PAD past the end
    running = np.zeros(n_chunks, dtype=np.bool_)
    done[:] = 0
    for c in range(n_chunks):
        b0 = c * width
        real = min(width, n_members - b0)
        for b in range(real, width):
            x[c, :, b] = x[c, :, real - 1]
        if real < width:
            _mirror_spare_members(cs[c], width, real)
            _mirror_spare_members(bank[c], width, real)
            _mirror_spare_members(plant[c], width, real)
        to_working(x[c].reshape(x[c].size), n, width, xw[c])
        hold_x[c] = xw[c]
        for b in range(real):
            running[c] = running[c] or status[b0 + b] == OK
    tile = max(8, (1 << 17) // (dist.shape[1] * dist.shape[2]))
    for k0 in range(0, dist.shape[0], tile):
        for c in range(n_chunks):
            if running[c]:
                running[c] = _advance_chunk(
                    xw[c],
                    cs[c],
                    bank[c],
                    terms[c],
                    hold_x[c],
                    hold_cs[c],
                    plant[c],
                    n,
                    dist,
                    columns,
                    k0,
                    min(k0 + tile, dist.shape[0]),
                    c * width,
                    width,
                    period,
                    substeps,
                    k_offset,
                    record_every,
                    rec[c],
                    status,
                    done,
                    scratch,
                )
    for c in range(n_chunks):
        for b in range(min(width, n_members - c * width)):
            if status[c * width + b] != OK:
                _copy_member(hold_x[c], xw[c], width, b)
                _copy_member(hold_cs[c], cs[c], width, b)
        to_public(xw[c], n, width, x[c].reshape(x[c].size))
    return done.max()
