"""The compiled hot path: the plant right-hand side, RK4 and the sampled looper controllers, in numba.

One code path serves a single run and a batch. Runs ("members") are advanced in chunks of ``width``
members (``chunk_width``: as many as a row holds). Every quantity of a chunk is a row of ``ROW``
floats holding it for every stand (or looper) and member, stand ``i`` of member ``b`` at
``row * ROW + i * width + b``, and the loops run over whole rows: a single run is vectorised across
its stands and loopers, a batch across stands and members. The row stride is a compile-time
constant, which lets LLVM prove the rows independent and turn every loop into SIMD instructions;
indices are unsigned (``_at``) so that numba adds no negative-index wraparound, which would make LLVM
gather element by element. Loops over a row run to a multiple of ``PAD`` entries, the entries past
the last stand being scratch, so no loop ends in a scalar remainder.

The engine's arrays keep the public state layout of ``millsim.physics.mill.Layout`` member by member;
a chunk's state is converted to the working rows on the way in and out. The periods are taken in
tiles, every chunk running through a tile while its disturbances and the chunk's working set are in
the cache. Parameters are flat float tables indexed by the named rows and slots below
(``engine.pack_plant`` and ``engine.Bank`` fill them); scratch is allocated once per ``advance``.
Array arguments are not inlined into loops at numba level (that would add reference counting to
every iteration); small numeric helpers are.

``millsim.physics.mill.rhs`` is the readable reference this file is tested against
(tests/sim/test_kernel.py, with a plain numpy version of the controllers). The arithmetic follows
it with exact rewrites for speed:

* sin(theta +/- angle) is expanded with the strip angles' sines and cosines (no arctan);
* sin and cos of the looper angle are computed once per step; the later stages turn them by the
  stage's small angle increment (``_rotate``, angle addition);
* the forward slip S_f = (R/h) gamma^2 = tan^2(phi), so 1 + S_f = 1 / cos^2(phi);
* what depends only on the gauges and resistances (the tension-free neutral angle, sqrt(h/R),
  sections, gauge ratios) is recomputed when those disturbances change, not at every stage;
* divisions by constants (time constants, inertias, the paper's units) are multiplications;
* the ISMC surface s = G (x - R) only needs G R, so the kernel integrates G A and G B (2x7, 2x2)
  instead of the 7-state integral R.

sin and cos are the fdlibm polynomial kernels after a Cody-Waite reduction (``_sincos``), which LLVM
vectorises, unlike calls into libm (numba has no SVML with this llvmlite); the neutral angle, always
well inside pi/4, needs only the cosine kernel (``_cos_neutral``). Disturbances are held over
a control period (zero-order hold, like the controller output).
"""

import math

import numba as nb
import numpy as np

from millsim.units import PAPER_INPUT_SI_PER_UNIT, PAPER_STATE_SI_PER_UNIT

# Fast-math for FMA contraction and reciprocals only: no "nnan"/"ninf" (the divergence check needs
# isfinite) and no "reassoc" (it would cancel the compensated sum in _sincos). error_model="numpy"
# makes x/0 inf as in the numpy reference and keeps zero-division checks out of the SIMD loops.
JIT = {"cache": True, "fastmath": {"contract", "nsz", "arcp"}, "error_model": "numpy"}

ROW = 72  # floats per row of a chunk: stands * members per chunk, padded to PAD, must fit (7 x 10 + 2)
PAD = 8  # loops over a row run to a multiple of this (a vector width times LLVM's interleave)

# --- plant table: plant[row, stand]; looper rows use the first n - 1 columns -------------------------
(
    P_ENTRY_H,
    P_EXIT_H,
    P_ROLL_RADIUS,
    P_RESISTANCE,
    P_INV_T_ASR,
    P_WIDTH,
    P_ARM,
    P_LIFT0,
    P_UP_DIST,
    P_DOWN_DIST,
    P_E_OVER_SPAN,
    P_INV_INERTIA,
    P_INV_T_ATR,
    P_STRIP_WEIGHT,
    P_LOOPER_WEIGHT,
    P_BOUNDARY_TENSION,
) = range(16)
PLANT_ROWS = 16
# P_ENTRY_H: undisturbed entry gauge (transfer bar, then the exit gauge upstream); P_LIFT0 = R_r - H_1;
# P_STRIP_WEIGHT * h_j + P_LOOPER_WEIGHT is the gravity torque per cos(theta); P_BOUNDARY_TENSION
# holds [entry tension, exit tension] in its first two columns.

# --- controller table of a member: bank[slot, looper]; B_SPEED_FF has a column per stand, B_CASCADE
# uses column 0 ----------------------------------------------------------------------------------------
B_GAIN, B_G_PROJ = 0, 14  # K (2x7), G (2x7), row-major
B_GA, B_GB = 28, 42  # G A (2x7) and G B (2x2): all the surface needs of the nominal model (A, B)
(
    B_SLIDING,
    B_RHO,
    B_EPSILON,
    B_THETA_REF,
    B_SIGMA_REF,
    B_TORQUE_FF,
    B_SPEED_FF,
    B_SPEED_CORR_LIMIT,
    B_TORQUE_MIN,
    B_TORQUE_MAX,
    B_ANGLE_LOST,
    B_SIGMA_BIAS,
    B_CASCADE,
) = range(46, 59)
BANK_SLOTS = 59

# --- controller state of a member: cs[column, looper] -------------------------------------------------
# CS_GR: G [x(t0) + int(A x + B u_nom)], so that s = G x - CS_GR (eq 25); CS_GAX: G A x at the last sample
CS_Q, CS_P, CS_GR, CS_GAX, CS_UNOM, CS_THETA_EST, CS_STARTED, CS_ULAST = 0, 1, 2, 4, 6, 8, 9, 10
CS_U0, CS_U1, CS_S, CS_APPLIED_REL = 12, 14, 16, 18  # this period's outputs, kept for the records
CS_SIZE = 19

# --- a chunk's working rows ---------------------------------------------------------------------------
X_THETA, X_OMEGA, X_SIGMA, X_TORQUE, X_SPEED = range(5)  # by looper, X_SPEED by stand
X_ROWS = 6  # the last is slack for the padded loops' reads past the speeds
STAGE_SCRATCH = (4, 2 * ROW)  # _stage's scratch: tensions, slips, and sin, cos of the angle at the step's start
U_TORQUE, U_SPEED = range(2)  # by looper, by stand
U_ROWS = 2
T_BASE, T_TENSION_GAIN, T_SEEN_DH, T_SEEN_DK = range(4)  # by stand
T_SECTION, T_WEIGHT, T_RATIO = range(4, 7)  # by looper
T_ROWS = 7
# the paper's units of the augmented state and input (controllers are designed in them)
_STATE_UNIT = tuple(float(v) for v in PAPER_STATE_SI_PER_UNIT)
_INPUT_UNIT = tuple(float(v) for v in PAPER_INPUT_SI_PER_UNIT)

# status codes
OK, DIVERGED, SLACK = 0, 1, 2


def chunk_width(n_stands: int, n_members: int) -> int:
    """Members per chunk: as many as a (padded) row holds for this mill, spread evenly over the chunks."""
    most = (ROW // PAD * PAD) // n_stands
    while most > 1 and -(-n_stands * most // PAD) * PAD > ROW:
        most -= 1
    if most < 1:
        raise ValueError(f"n_stands={n_stands}: the kernel's rows hold at most {ROW} stands")
    n_chunks = -(-n_members // most)
    return max(1, -(-n_members // n_chunks))


@nb.njit(inline="always", **JIT)
def _at(row, q):
    """Index of entry ``q`` of ``row``. Unsigned, so numba skips its negative-index wraparound, whose
    selects would stop LLVM from loading consecutive entries as one vector."""
    return _u(row * ROW + q)


@nb.njit(inline="always", **JIT)
def _u(i):
    """An index known to be non-negative, unsigned for the same reason as ``_at``."""
    return np.uint64(i)


@nb.njit(inline="always", **JIT)
def _padded(count):
    return -(-count // PAD) * PAD


_PIO2_1, _PIO2_2, _PIO2_3 = 1.57079632673412561417e00, 6.07710050630396597660e-11, 2.02226624871116645580e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@nb.njit(inline="always", **JIT)
def _sincos(x):
    """(sin x, cos x) to about 1 ulp for |x| < 1e5: fdlibm's kernels after a 3-part Cody-Waite reduction."""
    k = np.rint(x * 0.63661977236758134308)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    sin_r = r + z * r * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    half_z = 0.5 * z
    w = 1.0 - half_z
    cos_r = w + (((1.0 - w) - half_z) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))))
    quadrant = k - 4.0 * np.floor(0.25 * k)
    odd = quadrant == 1.0 or quadrant == 3.0
    s = cos_r if odd else sin_r
    c = sin_r if odd else cos_r
    s = -s if quadrant >= 2.0 else s
    c = -c if quadrant == 1.0 or quadrant == 2.0 else c
    return s, c


@nb.njit(inline="always", **JIT)
def _cos_neutral(phi):
    """cos of a neutral angle: fdlibm's kernel, exact to about 1 ulp for |phi| <= pi/4 with no argument
    reduction. A neutral point lies inside the bite angle (a few degrees); beyond pi/4 the slip model
    does not hold and the result is NaN, so the run stops as diverged instead of rolling on nonsense."""
    z = phi * phi
    half_z = 0.5 * z
    w = 1.0 - half_z
    c = w + (((1.0 - w) - half_z) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))))
    return c if z <= 0.6168502750680849 else math.nan  # (pi/4)^2


_DELTA_MAX = 0.125  # rad, the largest angle increment _rotate takes within one step


@nb.njit(inline="always", **JIT)
def _rotate(s0, c0, delta):
    """(sin, cos) of theta + delta from s0 = sin(theta) and c0 = cos(theta): angle addition, with Taylor
    sums of sin(delta) and cos(delta) - 1 truncated below 3e-18 for |delta| <= _DELTA_MAX. An angle
    that moves more than that within a step (over 100 rad/s at 1 ms) is no looper; NaN, so the run stops
    as diverged."""
    z = delta * delta
    sin_d = delta * (1.0 + z * (-1.0 / 6.0 + z * (1.0 / 120.0 + z * (-1.0 / 5040.0 + z * (1.0 / 362880.0)))))
    cos_d_1 = z * (-0.5 + z * (1.0 / 24.0 + z * (-1.0 / 720.0 + z * (1.0 / 40320.0 + z * (-1.0 / 3628800.0)))))
    s = s0 + (s0 * cos_d_1 + c0 * sin_d)
    c = c0 + (c0 * cos_d_1 - s0 * sin_d)
    ok = abs(delta) <= _DELTA_MAX
    return (s if ok else math.nan), (c if ok else math.nan)


# --- layouts ----------------------------------------------------------------------------------------------


@nb.njit(**JIT)
def _to_working(xp, n, width, xw):
    """Working rows ``xw`` of a chunk from its public state ``xp`` (n_states, width), flattened."""
    mw = (n - 1) * width
    xw[:] = 0.0
    for row in range(4):  # theta, omega, sigma, T_u: the first four blocks of the layout
        for q in range(mw):
            xw[_at(row, q)] = xp[_u(row * mw + q)]
    for q in range(n * width):
        xw[_at(X_SPEED, q)] = xp[_u(4 * mw + q)]


@nb.njit(**JIT)
def _to_public(xw, n, width, xp):
    mw = (n - 1) * width
    for row in range(4):
        for q in range(mw):
            xp[_u(row * mw + q)] = xw[_at(row, q)]
    for q in range(n * width):
        xp[_u(4 * mw + q)] = xw[_at(X_SPEED, q)]


@nb.njit(**JIT)
def _plant_rows(plant, width, rows):
    """Every plant parameter repeated for each member of a chunk: rows[_at(row, i * width + b)]."""
    rows[:] = 0.0
    for row in range(PLANT_ROWS):
        for i in range(plant.shape[1]):
            for b in range(width):
                rows[_at(row, i * width + b)] = plant[row, i]


# --- the plant ------------------------------------------------------------------------------------------


@nb.njit(**JIT)
def _gauge_terms(plant, d, width, terms):
    """The terms of a chunk that depend only on this period's gauges and resistances (``d`` as below)."""
    n = plant.shape[1]
    m = n - 1
    mw, nw = m * width, n * width
    dh, dk = 3 * mw + nw, 3 * mw + 2 * nw
    for i in range(n):
        for b in range(width):
            q = i * width + b
            h = plant[P_EXIT_H, i] + d[dh + q]
            entry = plant[P_ENTRY_H, i] + (d[dh + q - width] if i > 0 else 0.0)
            red = (entry - h) / entry
            root_h_r = math.sqrt(h / plant[P_ROLL_RADIUS, i])
            terms[_at(T_BASE, q)] = (
                0.5 * math.atan(math.sqrt(red / (1.0 - red))) + math.pi / 8.0 * math.log(1.0 - red) * root_h_r
            )
            terms[_at(T_TENSION_GAIN, q)] = 0.5 * root_h_r / (plant[P_RESISTANCE, i] + d[dk + q])
            if i < m:
                terms[_at(T_SECTION, q)] = h * plant[P_WIDTH, i]
                terms[_at(T_WEIGHT, q)] = plant[P_STRIP_WEIGHT, i] * h + plant[P_LOOPER_WEIGHT, i]
                terms[_at(T_RATIO, q)] = (plant[P_EXIT_H, i + 1] + d[dh + q + width]) / h
            terms[_at(T_SEEN_DH, q)] = d[dh + q]
            terms[_at(T_SEEN_DK, q)] = d[dk + q]


@nb.njit(inline="always", **JIT)
def _gather_period(dist, k, b0, width, dc):
    """Period ``k``'s disturbances of members ``b0 ...`` from ``dist`` (n_periods, n_dist, N) into ``dc``: the
    public layout, ``width`` members side by side; spare members repeat the last one."""
    real = min(width, dist.shape[2] - b0)
    for row in range(dist.shape[1]):
        source = dist[k, row]
        for b in range(real):
            dc[_u(row * width + b)] = source[_u(b0 + b)]
        for b in range(real, width):
            dc[_u(row * width + b)] = source[_u(b0 + real - 1)]


@nb.njit(inline="always", **JIT)
def _update_gauge_terms(plant, d, width, terms):
    """Recompute the gauge terms of a chunk if this period's gauge or resistance disturbances changed."""
    n = plant.shape[1]
    mw, nw = (n - 1) * width, n * width
    dh, dk = 3 * mw + nw, 3 * mw + 2 * nw
    changed = 0
    for q in range(nw):
        # true for the NaN that marks terms never computed, too; as integers, which LLVM ORs a vector at a time
        changed |= np.int64(terms[_at(T_SEEN_DH, q)] != d[_u(dh + q)]) | np.int64(
            terms[_at(T_SEEN_DK, q)] != d[_u(dk + q)]
        )
    if changed:
        _gauge_terms(plant, d, width, terms)


@nb.njit(inline="always", **JIT)
def _stage(xin, d, uw, terms, pl, n, width, scratch, x0, acc, xnext, c, first, last):
    """One evaluation k = dx/dt of a chunk of ``n`` stands at ``xin``, folded into the Runge-Kutta sums
    of ``_rk4_step``; ``d`` is the period's disturbances (``_gather_period``, with PAD spare entries at
    the end), ``uw`` the actuator references. ``scratch`` is ``STAGE_SCRATCH``; its last two rows keep the sine
    and cosine of the angle at ``x0`` from the first stage. Inlined, so the flags fold away.

    Only the state entries are meaningful; the padded entries past them hold whatever they compute.
    """
    mw, nw = (n - 1) * width, n * width
    tension, slip1 = scratch[0], scratch[1]  # tension by interface: entry, loopers, exit
    sin0, cos0 = scratch[2], scratch[3]  # of the angle at the start of the step, from the first stage
    for b in range(width):
        tension[b] = pl[_at(P_BOUNDARY_TENSION, b)]
        tension[nw + b] = pl[_at(P_BOUNDARY_TENSION, width + b)]
    for q in range(mw):
        tension[_u(width + q)] = xin[_at(X_SIGMA, q)]
    for q in range(_padded(nw)):
        cos_phi = _cos_neutral(
            terms[_at(T_BASE, q)] + terms[_at(T_TENSION_GAIN, q)] * (tension[_u(width + q)] - tension[q])
        )
        slip1[q] = 1.0 / (cos_phi * cos_phi)  # 1 + S_f
        _fold(
            X_SPEED,
            q,
            (uw[_at(U_SPEED, q)] + d[_u(3 * mw + q)] - xin[_at(X_SPEED, q)]) * pl[_at(P_INV_T_ASR, q)],
            x0,
            acc,
            xnext,
            c,
            first,
            last,
        )
    if first:
        for q in range(_padded(mw)):
            sin0[q], cos0[q] = _sincos(xin[_at(X_THETA, q)])
    for q in range(_padded(mw)):
        arm = pl[_at(P_ARM, q)]
        omega, sigma, torque = xin[_at(X_OMEGA, q)], xin[_at(X_SIGMA, q)], xin[_at(X_TORQUE, q)]
        if first:
            st, ct = sin0[q], cos0[q]
        else:
            st, ct = _rotate(sin0[q], cos0[q], xin[_at(X_THETA, q)] - x0[_at(X_THETA, q)])
        lift = arm * st + pl[_at(P_LIFT0, q)]
        x1 = pl[_at(P_UP_DIST, q)] + arm * ct
        x2 = pl[_at(P_DOWN_DIST, q)] - arm * ct
        l1 = math.sqrt(x1 * x1 + lift * lift)
        l2 = math.sqrt(x2 * x2 + lift * lift)
        # R_l [sin(theta + beta) - sin(theta - alpha)] with tan(alpha) = lift/x1, tan(beta) = lift/x2
        f3 = arm * ((st * x2 + ct * lift) * l1 + (ct * lift - st * x1) * l2) / (l1 * l2)
        load = sigma * terms[_at(T_SECTION, q)] * f3 + terms[_at(T_WEIGHT, q)] * ct
        # (1 - S_b^{j+1}) V_{j+1} = (h_{j+1}/h_j)(1 + S_f^{j+1}) V_{j+1}
        gap = (
            slip1[q] * xin[_at(X_SPEED, q)]
            - terms[_at(T_RATIO, q)] * slip1[_u(width + q)] * xin[_at(X_SPEED, width + q)]
            + d[_u(mw + q)]
        )
        _fold(X_THETA, q, omega, x0, acc, xnext, c, first, last)
        _fold(X_OMEGA, q, (torque - load + d[_u(q)]) * pl[_at(P_INV_INERTIA, q)], x0, acc, xnext, c, first, last)
        _fold(X_SIGMA, q, pl[_at(P_E_OVER_SPAN, q)] * (f3 * omega - gap), x0, acc, xnext, c, first, last)
        _fold(
            X_TORQUE,
            q,
            (uw[_at(U_TORQUE, q)] + d[_u(2 * mw + q)] - torque) * pl[_at(P_INV_T_ATR, q)],
            x0,
            acc,
            xnext,
            c,
            first,
            last,
        )


@nb.njit(inline="always", **JIT)
def _fold(row, q, k, x0, acc, xnext, c, first, last):
    """RK4 bookkeeping of one derivative: acc = k1 + 2 k2 + 2 k3, xnext = x0 + c k (x0 + c (acc + k4) last)."""
    i = _at(row, q)
    if last:
        xnext[i] = x0[i] + c * (acc[i] + k)
    else:
        xnext[i] = x0[i] + c * k
        acc[i] = k if first else acc[i] + 2.0 * k


@nb.njit(**JIT)
def _rk4_step(x, d, uw, terms, pl, n, width, dt, stage_a, stage_b, acc, scratch):
    """One classical Runge-Kutta step of a chunk, in place."""
    _stage(x, d, uw, terms, pl, n, width, scratch, x, acc, stage_a, 0.5 * dt, True, False)
    _stage(stage_a, d, uw, terms, pl, n, width, scratch, x, acc, stage_b, 0.5 * dt, False, False)
    _stage(stage_b, d, uw, terms, pl, n, width, scratch, x, acc, stage_a, dt, False, False)
    _stage(stage_a, d, uw, terms, pl, n, width, scratch, x, acc, stage_b, dt / 6.0, False, True)
    # not in place above: LLVM would see x0 and xnext overlap and fall back to scalar code
    for row in range(X_ROWS - 1):
        for q in range(_padded(n * width)):
            x[_at(row, q)] = stage_b[_at(row, q)]


# --- the controllers --------------------------------------------------------------------------------------


@nb.njit(**JIT)
def _control(xw, csc, bankc, period, width, mw, uw):
    """Sample every looper controller of a chunk once and write the actuator references ``uw``.

    u = u0 + u1 with u0 = K x (eq 24 shape) and, where sliding, the ISMC term of eqs (25)-(26). Looper j
    drives ATR j and the ASR of stand j; with the speed cascade a relative correction on stand j is
    passed on to every stand upstream of it. ``mw`` = loopers * width.
    """
    _looper_outputs(xw, csc, bankc, period, width, mw, uw)
    for j in range(mw // width - 2, -1, -1):  # downstream first: the cascade runs upstream
        for b in range(width):
            if bankc[_at(B_CASCADE, b)] != 0.0:
                csc[_at(CS_APPLIED_REL, j * width + b)] += csc[_at(CS_APPLIED_REL, (j + 1) * width + b)]
    for q in range(mw):
        speed_ff, applied_rel = bankc[_at(B_SPEED_FF, q)], csc[_at(CS_APPLIED_REL, q)]
        uw[_at(U_SPEED, q)] = speed_ff * (1.0 + applied_rel)
        # the ISMC nominal input is what reached the actuators, less the sliding term itself
        csc[_at(CS_UNOM + 1, q)] = speed_ff * applied_rel / _INPUT_UNIT[1] - csc[_at(CS_U1 + 1, q)]
        csc[_at(CS_THETA_EST, q)] += period * xw[_at(X_OMEGA, q)]
    for q in range(mw, mw + width):  # the last stand has no looper downstream
        uw[_at(U_SPEED, q)] = bankc[_at(B_SPEED_FF, q)]


@nb.njit(inline="always", **JIT)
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


@nb.njit(inline="always", **JIT)
def _sample(xw, csc, bankc, width, q):
    """Looper entry ``q``'s augmented state, after updating its angle estimate: the measured angle, or
    dead reckoning once the sensor is lost."""
    if bankc[_at(B_ANGLE_LOST, q)] == 0.0:
        csc[_at(CS_THETA_EST, q)] = xw[_at(X_THETA, q)]
    return _augmented_state(
        csc[_at(CS_Q, q)],
        csc[_at(CS_THETA_EST, q)],
        xw[_at(X_OMEGA, q)],
        csc[_at(CS_P, q)],
        xw[_at(X_SIGMA, q)],
        xw[_at(X_TORQUE, q)],
        xw[_at(X_SPEED, q)],
        bankc[_at(B_THETA_REF, q)],
        bankc[_at(B_SIGMA_REF, q)],
        bankc[_at(B_SIGMA_BIAS, q)],
        bankc[_at(B_TORQUE_FF, q)],
        bankc[_at(B_SPEED_FF, q)],
    )


@nb.njit(**JIT)
def _looper_outputs(xw, csc, bankc, period, width, mw, uw):
    """u0 = K x, the ISMC term, the torque reference and each looper's own speed correction.

    ISMC, eqs (25)-(26): s = G x - G [x(t0) + int(A x + B u_nom)], the integral by the trapezoidal rule,
    u1 = -rho s / (|s| + eps); only G times the integral is kept, the surface needing nothing else. It is
    integrated for every looper and used where ``sliding``; elsewhere it restarts at s = 0 when next used.
    """
    for q in range(mw):
        xa = _sample(xw, csc, bankc, width, q)
        sliding = bankc[_at(B_SLIDING, q)] != 0.0
        started = csc[_at(CS_STARTED, q)] != 0.0
        g0, g1, a0, a1, k0, k1 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for c in range(7):
            x = xa[c]
            g0 += bankc[_at(B_G_PROJ + c, q)] * x
            g1 += bankc[_at(B_G_PROJ + 7 + c, q)] * x
            a0 += bankc[_at(B_GA + c, q)] * x
            a1 += bankc[_at(B_GA + 7 + c, q)] * x
            k0 += bankc[_at(B_GAIN + c, q)] * x
            k1 += bankc[_at(B_GAIN + 7 + c, q)] * x
        unom0, unom1 = csc[_at(CS_UNOM, q)], csc[_at(CS_UNOM + 1, q)]
        # G A x by the trapezoidal rule over the period, plus G B u_nom
        rate0 = 0.5 * (csc[_at(CS_GAX, q)] + a0) + bankc[_at(B_GB, q)] * unom0 + bankc[_at(B_GB + 1, q)] * unom1
        rate1 = 0.5 * (csc[_at(CS_GAX + 1, q)] + a1) + bankc[_at(B_GB + 2, q)] * unom0 + bankc[_at(B_GB + 3, q)] * unom1
        csc[_at(CS_GAX, q)], csc[_at(CS_GAX + 1, q)] = a0, a1
        gr0 = csc[_at(CS_GR, q)] + period * rate0 if started else g0  # s(t0) = 0
        gr1 = csc[_at(CS_GR + 1, q)] + period * rate1 if started else g1
        s0, s1 = g0 - gr0, g1 - gr1
        gain = -bankc[_at(B_RHO, q)] / (math.sqrt(s0 * s0 + s1 * s1) + bankc[_at(B_EPSILON, q)])
        u1a = gain * s0 if sliding else 0.0
        u1b = gain * s1 if sliding else 0.0
        torque_ff = bankc[_at(B_TORQUE_FF, q)]
        torque = min(
            max(torque_ff + (k0 + u1a) * _INPUT_UNIT[0], bankc[_at(B_TORQUE_MIN, q)]), bankc[_at(B_TORQUE_MAX, q)]
        )
        limit = bankc[_at(B_SPEED_CORR_LIMIT, q)]
        corr = min(max((k1 + u1b) * _INPUT_UNIT[1], -limit), limit)
        uw[_at(U_TORQUE, q)] = torque
        csc[_at(CS_APPLIED_REL, q)] = corr / bankc[_at(B_SPEED_FF, q)]  # the cascade adds the downstream part
        csc[_at(CS_GR, q)], csc[_at(CS_GR + 1, q)] = gr0, gr1
        csc[_at(CS_STARTED, q)] = 1.0 if sliding else 0.0
        csc[_at(CS_U0, q)], csc[_at(CS_U0 + 1, q)] = k0, k1
        csc[_at(CS_U1, q)], csc[_at(CS_U1 + 1, q)] = u1a, u1b
        csc[_at(CS_S, q)] = s0 if sliding else 0.0
        csc[_at(CS_S + 1, q)] = s1 if sliding else 0.0
        csc[_at(CS_ULAST, q)], csc[_at(CS_ULAST + 1, q)] = k0 + u1a, k1 + u1b
        csc[_at(CS_UNOM, q)] = (torque - torque_ff) / _INPUT_UNIT[0] - u1a
        csc[_at(CS_Q, q)] += period * xa[1]
        csc[_at(CS_P, q)] += period * xa[4]


@nb.njit(**JIT)
def _sample_states(xw, csc, bankc, width, mw, out):
    """The augmented state of every looper entry into ``out`` (7, mw), as the controller samples it."""
    for q in range(mw):
        xa = _sample(xw, csc, bankc, width, q)
        for c in range(7):
            out[c, q] = xa[c]


# --- one mill outside the engine (the solve_ivp reference, tests, events) ------------------------------


def _row_layout(per_member: np.ndarray, width: int) -> np.ndarray:
    """Rows (n_rows, ROW) of a chunk from a per-member table (n_rows, columns[, members]); spare members
    repeat the last one."""
    table = per_member if per_member.ndim == 3 else per_member[..., None]
    table = table[..., np.minimum(np.arange(width), table.shape[-1] - 1)]
    rows = np.zeros((table.shape[0], ROW))
    rows[:, : table.shape[1] * width] = table.reshape(table.shape[0], -1)
    return rows.reshape(-1)


def member_columns(rows: np.ndarray, n_columns: int, width: int, b: int = 0) -> np.ndarray:
    """The per-member table (n_rows, n_columns) of member ``b`` of a chunk's rows (a view: writing it writes
    the rows)."""
    return rows.reshape(-1, ROW)[:, : n_columns * width].reshape(-1, n_columns, width)[..., b]


def _working_state(x, n, width):
    """Working rows of a chunk from public states ``x`` (n_states, width)."""
    xw = np.zeros(X_ROWS * ROW)
    _to_working(np.ascontiguousarray(x, dtype=float).reshape(-1), n, width, xw)
    return xw


@nb.njit(**JIT)
def _derivative(xw, d, uw, terms, pl, n, width, out):
    """dx/dt of a chunk in working rows: a stage with x0 = 0 and c = 1 (exact: 0 + 1 k = k)."""
    _stage(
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

    Layout as millsim.physics.mill.Layout; ``plant`` from ``engine.pack_plant``. The fast path's own
    period terms and stage function, chunk by chunk.
    """
    n_states, n_members = x.shape
    n = plant.shape[1]
    m = n - 1
    width = chunk_width(n, n_members)
    pl = np.zeros(PLANT_ROWS * ROW)
    _plant_rows(plant, width, pl)
    for b0 in range(0, n_members, width):
        members = np.minimum(np.arange(b0, b0 + width), n_members - 1)
        xw = _working_state(x[:, members], n, width)
        uw = np.zeros(U_ROWS * ROW)
        uw[U_TORQUE * ROW : U_TORQUE * ROW + m * width] = u[:m, members].reshape(-1)
        uw[U_SPEED * ROW : U_SPEED * ROW + n * width] = u[m:, members].reshape(-1)
        terms = np.full(T_ROWS * ROW, np.nan)
        dc = np.zeros(d.shape[0] * width + PAD)  # the padded loops read up to PAD past the end
        dc[: d.shape[0] * width] = d[:, members].reshape(-1)
        _update_gauge_terms(plant, dc, width, terms)
        k = np.zeros_like(xw)
        _derivative(xw, dc, uw, terms, pl, n, width, k)
        chunk_out = np.empty(n_states * width)
        _to_public(k, n, width, chunk_out)
        real = min(width, n_members - b0)
        out[:, b0 : b0 + real] = chunk_out.reshape(n_states, width)[:, :real]


def control_step(x, cs, bank, period, u, u0_out, u1_out, s_out):
    """Sample every looper controller of one mill once: ``x`` (n_states), ``cs`` (m, CS_SIZE), ``bank``
    an ``engine.Bank``; writes ``cs``, ``u`` (n_inputs) and ``u0_out``, ``u1_out``, ``s_out`` (m, 2).

    The kernel's controller on a chunk of this one mill.
    """
    m = cs.shape[0]
    xw = _working_state(x, m + 1, 1)
    csc, bankc = _row_layout(np.asarray(cs, dtype=float).T, 1), _row_layout(np.asarray(bank.table, dtype=float), 1)
    uw = np.zeros(U_ROWS * ROW)
    _control(xw, csc, bankc, float(period), 1, m, uw)
    cs[...] = member_columns(csc, m, 1).T
    u[:m], u[m:] = uw[U_TORQUE * ROW : U_TORQUE * ROW + m], uw[U_SPEED * ROW : U_SPEED * ROW + m + 1]
    u0_out[...], u1_out[...], s_out[...] = cs[:, CS_U0 : CS_U0 + 2], cs[:, CS_U1 : CS_U1 + 2], cs[:, CS_S : CS_S + 2]


def looper_state(x, cs, bank, j):
    """The augmented state of looper ``j`` as its controller would see it now (changes nothing)."""
    m = cs.shape[0]
    xw = _working_state(x, m + 1, 1)
    csc, bankc = _row_layout(np.asarray(cs, dtype=float).T, 1), _row_layout(np.asarray(bank.table, dtype=float), 1)
    out = np.empty((7, m))
    _sample_states(xw, csc, bankc, 1, m, out)
    return out[:, j]


# --- the loop ------------------------------------------------------------------------------------------------


def record_size(n_stands: int) -> int:
    """Floats per member in a record: state, references, then u0, u1, s by looper (paper units)."""
    m = n_stands - 1
    return (4 * m + n_stands) + (m + n_stands) + 6 * m


@nb.njit(inline="always", **JIT)
def _record(xw, csc, uw, n, width, rec):
    """This period's state, references and controller outputs of a chunk into one record ``rec``: x and u
    in the public layouts (blocks of ``width`` members side by side), then u0[:, 0], u0[:, 1], u1[:, 0],
    u1[:, 1], s[:, 0], s[:, 1], each a block of loopers by member."""
    m = n - 1
    mw, nw = m * width, n * width
    _to_public(xw, n, width, rec)
    base = 4 * mw + nw
    for q in range(mw):
        rec[_u(base + q)] = uw[_at(U_TORQUE, q)]
    for q in range(nw):
        rec[_u(base + mw + q)] = uw[_at(U_SPEED, q)]
    base += mw + nw
    for col in range(6):  # u0, u1, s: column CS_U0 + col is component col % 2 of part col // 2
        for q in range(mw):
            rec[_u(base + col * mw + q)] = csc[_at(CS_U0 + col, q)]


@nb.njit(inline="always", **JIT)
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
        total = xw[_at(X_SPEED, m * width + b)]
        slack = False
        for j in range(m):
            q = j * width + b
            sigma = xw[_at(X_SIGMA, q)]
            total += xw[_at(X_THETA, q)] + xw[_at(X_OMEGA, q)] + sigma + xw[_at(X_TORQUE, q)] + xw[_at(X_SPEED, q)]
            slack = slack or sigma <= 0.0
        finite = math.isfinite(total)
        if finite and not slack:
            running += 1
            continue
        status[member] = DIVERGED if not finite else SLACK
        _copy_member(xw, hold_x, width, b)
        _copy_member(csc, hold_cs, width, b)
    return running


@nb.njit(**JIT)
def _copy_member(source, target, width, b):
    """Member ``b``'s entries of every row of ``source`` into ``target``."""
    for row in range(source.size // ROW):
        for q in range(b, ROW - ROW % width, width):
            target[_at(row, q)] = source[_at(row, q)]


@nb.njit(**JIT)
def _mirror_spare_members(rows, width, real):
    """Spare members of a chunk copy its last member, so they compute nothing it does not."""
    for row in range(rows.size // ROW):
        for q in range(0, ROW - ROW % width, width):
            for b in range(real, width):
                rows[_at(row, q + b)] = rows[_at(row, q + real - 1)]


@nb.njit(**JIT)
def _advance_chunk(
    xw,
    csc,
    bankc,
    terms,
    hold_x,
    hold_cs,
    plant,
    pl,
    dist,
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
    n = plant.shape[1]
    mw = (n - 1) * width
    dt = period / substeps
    first = (-k_offset) % record_every
    for k in range(k0, k1):
        _gather_period(dist, k, b0, width, d)
        _control(xw, csc, bankc, period, width, mw, uw)
        if (k_offset + k) % record_every == 0:
            _record(xw, csc, uw, n, width, rec[(k - first) // record_every])
        _update_gauge_terms(plant, d, width, terms)
        for _ in range(substeps):
            _rk4_step(xw, d, uw, terms, pl, n, width, dt, stage_a, stage_b, acc, work)
        if _check_members(n, width, xw, csc, b0, k, status, done, hold_x, hold_cs) == 0:
            return False
    return True


@nb.njit(**JIT)
def advance(x, cs, bank, plant, dist, period, substeps, k_offset, record_every, rec, status, done):
    """Run ``dist.shape[0]`` control periods of every member from state ``x`` (in place).

    Member ``b`` is member ``b % width`` of chunk ``b // width``: ``x`` (n_chunks, n_states, width) in the
    public layout, ``cs`` (n_chunks, CS_SIZE * ROW) and ``bank`` (n_chunks, BANK_SLOTS * ROW) in chunk rows
    (looper j of member b at ``j * width + b``); ``dist`` (n_periods, n_disturbances, N); ``rec`` (n_chunks,
    n_rec, record_size * width) the records (``_record``) of the periods whose global index
    ``k_offset + k`` is a multiple of ``record_every``.

    The periods are taken in tiles of about a megabyte of disturbances, every chunk running through a
    tile while it is in the cache. A member stops after the period in which its strip goes slack (a
    tension at or below zero) or a state stops being finite: ``status[b]`` says why and ``done[b]`` how
    many periods it completed; its state and controller state stay as they were then. Members whose
    ``status`` is not OK on entry do not move. Returns the most periods a member ran.
    """
    n = plant.shape[1]
    n_chunks, width = x.shape[0], x.shape[2]
    n_members = status.size
    pl = np.empty(PLANT_ROWS * ROW)
    _plant_rows(plant, width, pl)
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
        _to_working(x[c].reshape(x[c].size), n, width, xw[c])
        hold_x[c] = xw[c]
        for b in range(real):
            running[c] = running[c] or status[b0 + b] == OK
    tile = max(8, (1 << 17) // (dist.shape[1] * n_members))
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
                    plant,
                    pl,
                    dist,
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
        _to_public(xw[c], n, width, x[c].reshape(x[c].size))
    return done.max()
