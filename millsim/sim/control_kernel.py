"""The compiled looper controllers: every looper of a chunk sampled once per control period.

The readable numpy reference of what they compute is ``millsim.control.mill_controller`` (tests/sim/
test_kernel.py compares the two). The kernel works from the same designs with one exact rewrite: the
ISMC surface s = G (x - R) only needs G R, so the kernel integrates G A and G B (2x7, 2x2, in the
controller table) instead of the 7-state integral R.
"""

import math

import numpy as np

from millsim.sim.jit import compiled
from millsim.sim.plant_kernel import working_state
from millsim.sim.rows import at, member_columns, row_layout
from millsim.sim.slots import (
    B_ANGLE_LOST,
    B_CASCADE,
    B_DELAY,
    B_EPSILON,
    B_G_PROJ,
    B_GA,
    B_GAIN,
    B_GB,
    B_RHO,
    B_SIGMA_BIAS,
    B_SIGMA_REF,
    B_SLIDING,
    B_SPEED_CORR_LIMIT,
    B_SPEED_FF,
    B_THETA_REF,
    B_TORQUE_FF,
    B_TORQUE_MAX,
    B_TORQUE_MIN,
    CS_APPLIED_REL,
    CS_GAX,
    CS_GR,
    CS_P,
    CS_PENDING,
    CS_Q,
    CS_S,
    CS_STARTED,
    CS_THETA_EST,
    CS_U0,
    CS_U1,
    CS_ULAST,
    CS_UNOM,
    PENDING_ENTRY,
    ROW,
    U_ROWS,
    U_SPEED,
    U_TORQUE,
    X_OMEGA,
    X_SIGMA,
    X_SPEED,
    X_THETA,
    X_TORQUE,
)
from millsim.units import PAPER_INPUT_SI_PER_UNIT, PAPER_STATE_SI_PER_UNIT

# the paper's units of the augmented state and input (controllers are designed in them)
_STATE_UNIT = tuple(float(v) for v in PAPER_STATE_SI_PER_UNIT)
_INPUT_UNIT = tuple(float(v) for v in PAPER_INPUT_SI_PER_UNIT)


@compiled()
def control(xw, csc, bankc, period, width, mw, uw):
    """Sample every looper controller of a chunk once and write the actuator references ``uw``.

    u = u0 + u1 with u0 = K x (eq 24 shape) and, where sliding, the ISMC term of eqs (25)-(26). Looper j
    drives ATR j and the ASR of stand j; with the speed cascade a relative correction on stand j is
    passed on to every stand upstream of it. A looper with a computation delay of d periods sends the
    command computed now to its actuators d periods later (``_delay_commands``). ``mw`` = loopers * width.
    """
    _looper_outputs(xw, csc, bankc, period, width, mw, uw)
    for j in range(mw // width - 2, -1, -1):  # downstream first: the cascade runs upstream
        for b in range(width):
            if bankc[at(B_CASCADE, b)] != 0.0:
                csc[at(CS_APPLIED_REL, j * width + b)] += csc[at(CS_APPLIED_REL, (j + 1) * width + b)]
    for q in range(mw):
        speed_ff, applied_rel = bankc[at(B_SPEED_FF, q)], csc[at(CS_APPLIED_REL, q)]
        uw[at(U_SPEED, q)] = speed_ff * (1.0 + applied_rel)
        # the ISMC nominal input is what reached the actuators, less the sliding term itself
        csc[at(CS_UNOM + 1, q)] = speed_ff * applied_rel / _INPUT_UNIT[1] - csc[at(CS_U1 + 1, q)]
        csc[at(CS_THETA_EST, q)] += period * xw[at(X_OMEGA, q)]
    for q in range(mw, mw + width):  # the last stand has no looper downstream
        uw[at(U_SPEED, q)] = bankc[at(B_SPEED_FF, q)]
    delayed = False
    for q in range(mw):
        delayed |= bankc[at(B_DELAY, q)] != 0.0
    if delayed:  # a chunk without delay skips the queues entirely: its commands act as computed
        _delay_commands(csc, bankc, mw, uw)


@compiled()
def _delay_commands(csc, bankc, mw, uw):
    """Computation delay: the command just computed joins the looper's queue, and the one computed ``d``
    periods ago acts instead, with the u_nom it gave (so the ISMC integrates what acted on the plant).

    Queued are the torque reference less its feed-forward and the relative speed correction, applied to
    the feed-forward of the period they act in: an empty queue (zeros) is the trim, and a set-up change
    of the feed-forward acts at once, as it does without delay.
    """
    for q in range(mw):
        delay = int(bankc[at(B_DELAY, q)])
        if delay == 0:
            continue
        torque_ff, speed_ff = bankc[at(B_TORQUE_FF, q)], bankc[at(B_SPEED_FF, q)]
        oldest = CS_PENDING + (delay - 1) * PENDING_ENTRY
        torque_dev, applied_rel = csc[at(oldest, q)], csc[at(oldest + 1, q)]
        unom0, unom1 = csc[at(oldest + 2, q)], csc[at(oldest + 3, q)]
        for slot in range(oldest - 1, CS_PENDING - 1, -1):  # every entry one place older
            csc[at(slot + PENDING_ENTRY, q)] = csc[at(slot, q)]
        csc[at(CS_PENDING, q)] = uw[at(U_TORQUE, q)] - torque_ff  # the newest: this period's command
        csc[at(CS_PENDING + 1, q)] = csc[at(CS_APPLIED_REL, q)]
        csc[at(CS_PENDING + 2, q)], csc[at(CS_PENDING + 3, q)] = csc[at(CS_UNOM, q)], csc[at(CS_UNOM + 1, q)]
        uw[at(U_TORQUE, q)] = torque_ff + torque_dev
        uw[at(U_SPEED, q)] = speed_ff * (1.0 + applied_rel)
        csc[at(CS_APPLIED_REL, q)] = applied_rel
        csc[at(CS_UNOM, q)], csc[at(CS_UNOM + 1, q)] = unom0, unom1


@compiled(inline=True)
def _augmented_state(
    q_int, theta, omega, p_int, sigma, torque, speed, theta_ref, sigma_ref, sigma_bias, torque_ff, speed_ff
):
    """The augmented deviation state of a looper in the paper's units, [q, theta, omega, p, sigma, T_u, V_R]
    (eq 21), from the integrators, the (estimated) angle, the measurements and the references."""
    return (
        q_int,
        (theta - theta_ref) / _STATE_UNIT[1],
        omega / _STATE_UNIT[2],
        p_int,
        (sigma + sigma_bias - sigma_ref) / _STATE_UNIT[4],
        (torque - torque_ff) / _STATE_UNIT[5],
        (speed - speed_ff) / _STATE_UNIT[6],
    )


@compiled(inline=True)
def _sample(xw, csc, bankc, width, q):
    """Looper entry ``q``'s augmented state, after updating its angle estimate: the measured angle, or
    dead reckoning once the sensor is lost."""
    if bankc[at(B_ANGLE_LOST, q)] == 0.0:
        csc[at(CS_THETA_EST, q)] = xw[at(X_THETA, q)]
    return _augmented_state(
        csc[at(CS_Q, q)],
        csc[at(CS_THETA_EST, q)],
        xw[at(X_OMEGA, q)],
        csc[at(CS_P, q)],
        xw[at(X_SIGMA, q)],
        xw[at(X_TORQUE, q)],
        xw[at(X_SPEED, q)],
        bankc[at(B_THETA_REF, q)],
        bankc[at(B_SIGMA_REF, q)],
        bankc[at(B_SIGMA_BIAS, q)],
        bankc[at(B_TORQUE_FF, q)],
        bankc[at(B_SPEED_FF, q)],
    )


@compiled()
def _looper_outputs(xw, csc, bankc, period, width, mw, uw):
    """u0 = K x, the ISMC term, the torque reference and each looper's own speed correction.

    ISMC, eqs (25)-(26): s = G x - G [x(t0) + int(A x + B u_nom)], the integral by the trapezoidal rule,
    u1 = -rho s / (|s| + eps); only G times the integral is kept, the surface needing nothing else. It is
    integrated for every looper and used where ``sliding``; elsewhere it restarts at s = 0 when next used.
    """
    for q in range(mw):
        xa = _sample(xw, csc, bankc, width, q)
        sliding = bankc[at(B_SLIDING, q)] != 0.0
        started = csc[at(CS_STARTED, q)] != 0.0
        g0, g1, a0, a1, k0, k1 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for c in range(7):
            x = xa[c]
            g0 += bankc[at(B_G_PROJ + c, q)] * x
            g1 += bankc[at(B_G_PROJ + 7 + c, q)] * x
            a0 += bankc[at(B_GA + c, q)] * x
            a1 += bankc[at(B_GA + 7 + c, q)] * x
            k0 += bankc[at(B_GAIN + c, q)] * x
            k1 += bankc[at(B_GAIN + 7 + c, q)] * x
        unom0, unom1 = csc[at(CS_UNOM, q)], csc[at(CS_UNOM + 1, q)]
        # G A x by the trapezoidal rule over the period, plus G B u_nom
        rate0 = 0.5 * (csc[at(CS_GAX, q)] + a0) + bankc[at(B_GB, q)] * unom0 + bankc[at(B_GB + 1, q)] * unom1
        rate1 = 0.5 * (csc[at(CS_GAX + 1, q)] + a1) + bankc[at(B_GB + 2, q)] * unom0 + bankc[at(B_GB + 3, q)] * unom1
        csc[at(CS_GAX, q)], csc[at(CS_GAX + 1, q)] = a0, a1
        gr0 = csc[at(CS_GR, q)] + period * rate0 if started else g0  # s(t0) = 0
        gr1 = csc[at(CS_GR + 1, q)] + period * rate1 if started else g1
        s0, s1 = g0 - gr0, g1 - gr1
        gain = -bankc[at(B_RHO, q)] / (math.sqrt(s0 * s0 + s1 * s1) + bankc[at(B_EPSILON, q)])
        u1a = gain * s0 if sliding else 0.0
        u1b = gain * s1 if sliding else 0.0
        torque_ff = bankc[at(B_TORQUE_FF, q)]
        torque = min(
            max(torque_ff + (k0 + u1a) * _INPUT_UNIT[0], bankc[at(B_TORQUE_MIN, q)]), bankc[at(B_TORQUE_MAX, q)]
        )
        limit = bankc[at(B_SPEED_CORR_LIMIT, q)]
        corr = min(max((k1 + u1b) * _INPUT_UNIT[1], -limit), limit)
        uw[at(U_TORQUE, q)] = torque
        csc[at(CS_APPLIED_REL, q)] = corr / bankc[at(B_SPEED_FF, q)]  # the cascade adds the downstream part
        csc[at(CS_GR, q)], csc[at(CS_GR + 1, q)] = gr0, gr1
        csc[at(CS_STARTED, q)] = 1.0 if sliding else 0.0
        csc[at(CS_U0, q)], csc[at(CS_U0 + 1, q)] = k0, k1
        csc[at(CS_U1, q)], csc[at(CS_U1 + 1, q)] = u1a, u1b
        csc[at(CS_S, q)] = s0 if sliding else 0.0
        csc[at(CS_S + 1, q)] = s1 if sliding else 0.0
        csc[at(CS_ULAST, q)], csc[at(CS_ULAST + 1, q)] = k0 + u1a, k1 + u1b
        csc[at(CS_UNOM, q)] = (torque - torque_ff) / _INPUT_UNIT[0] - u1a
        csc[at(CS_Q, q)] += period * xa[1]
        csc[at(CS_P, q)] += period * xa[4]


@compiled()
def _sample_states(xw, csc, bankc, width, mw, out):
    """The augmented state of every looper entry into ``out`` (7, mw), as the controller samples it."""
    for q in range(mw):
        xa = _sample(xw, csc, bankc, width, q)
        for c in range(7):
            out[c, q] = xa[c]


def control_step(x, cs, bank, period, u, u0_out, u1_out, s_out):
    """Sample every looper controller of one mill once: ``x`` (n_states), ``cs`` (m, CS_SIZE), ``bank``
    an ``tables.Bank``; writes ``cs``, ``u`` (n_inputs) and ``u0_out``, ``u1_out``, ``s_out`` (m, 2).

    The kernel's controller on a chunk of this one mill.
    """
    m = cs.shape[0]
    xw = working_state(x, m + 1, 1)
    csc, bankc = row_layout(np.asarray(cs, dtype=float).T, 1), row_layout(np.asarray(bank.table, dtype=float), 1)
    uw = np.zeros(U_ROWS * ROW)
    control(xw, csc, bankc, float(period), 1, m, uw)
    cs[...] = member_columns(csc, m, 1).T
    u[:m], u[m:] = uw[U_TORQUE * ROW : U_TORQUE * ROW + m], uw[U_SPEED * ROW : U_SPEED * ROW + m + 1]
    u0_out[...], u1_out[...], s_out[...] = cs[:, CS_U0 : CS_U0 + 2], cs[:, CS_U1 : CS_U1 + 2], cs[:, CS_S : CS_S + 2]


def looper_state(x, cs, bank, j):
    """The augmented state of looper ``j`` as its controller would see it now (changes nothing)."""
    m = cs.shape[0]
    xw = working_state(x, m + 1, 1)
    csc, bankc = row_layout(np.asarray(cs, dtype=float).T, 1), row_layout(np.asarray(bank.table, dtype=float), 1)
    out = np.empty((7, m))
    _sample_states(xw, csc, bankc, 1, m, out)
    return out[:, j]
