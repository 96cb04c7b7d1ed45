"""The layout of the kernel's tables and rows, declared once.

Each table is a list of ``(name, size)`` slots laid end to end (``SlotTable``); the offsets the compiled
code indexes with are generated from it and bound to plain module-level ints (``P_EXIT_H``, ``B_GAIN``,
``CS_GR``, ...), which numba freezes into the machine code as constants. ``tests/sim/test_slots.py``
checks that every name matches its table, that no two slots overlap and that the sizes add up.

A chunk of ``width`` members keeps every quantity as a row of ``ROW`` floats: stand (or looper) ``i``
of member ``b`` at ``row * ROW + i * width + b`` (``millsim.sim.rows``).

>>> (B_GAIN, B_G_PROJ, B_GA, B_GB, B_SLIDING), BANK_SLOTS
((0, 14, 28, 42, 46), 60)
>>> CONTROLLER_STATE.span("gr")
range(2, 4)
"""

from dataclasses import dataclass
from itertools import accumulate

MAX_DELAY_PERIODS = 4  # the longest computation delay a controller may have, in control periods
ROW = 72  # floats per row of a chunk: stands * members per chunk, padded to PAD, must fit (7 x 10 + 2)
PAD = 8  # loops over a row run to a multiple of this (a vector width times LLVM's interleave)


@dataclass(frozen=True)
class SlotTable:
    """Named slots of one table, in order, each starting where the one before ends.

    >>> table = SlotTable("example", (("gain", 14), ("rho", 1), ("epsilon", 1)))
    >>> table.offsets, table.size, table.span("rho")
    ((0, 14, 15), 16, range(14, 15))
    """

    name: str
    slots: tuple[tuple[str, int], ...]

    @property
    def offsets(self) -> tuple[int, ...]:
        """The first index of every slot, in order."""
        return tuple(accumulate((size for _, size in self.slots[:-1]), initial=0))

    @property
    def size(self) -> int:
        """Entries of the whole table."""
        return sum(size for _, size in self.slots)

    def span(self, name: str) -> range:
        """The indices of slot ``name``."""
        for (slot, size), offset in zip(self.slots, self.offsets):
            if slot == name:
                return range(offset, offset + size)
        raise KeyError(f"{self.name}: no slot named {name!r}")


def _rows(*names: str) -> tuple[tuple[str, int], ...]:
    return tuple((name, 1) for name in names)


# plant[row, stand] (tables.pack_plant); looper rows use the first n - 1 columns. entry_h: undisturbed entry
# gauge (transfer bar, then the exit gauge upstream); lift0 = R_r - H_1; strip_weight * h_j + looper_weight
# is the gravity torque per cos(theta); boundary_tension holds [entry, exit] tension in its first two columns.
PLANT = SlotTable(
    "plant",
    _rows(
        "entry_h",
        "exit_h",
        "roll_radius",
        "resistance",
        "inv_t_asr",
        "width",
        "arm",
        "lift0",
        "up_dist",
        "down_dist",
        "e_over_span",
        "inv_inertia",
        "inv_t_atr",
        "strip_weight",
        "looper_weight",
        "boundary_tension",
    ),
)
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
) = PLANT.offsets
PLANT_ROWS = PLANT.size

# A member's controller table bank[slot, looper] (tables.Bank); speed_ff has a column per stand, cascade
# uses column 0. Matrices are row-major: K and G = B+ (2x7), and all the sliding surface needs of the
# nominal model (A, B): G A (2x7) and G B (2x2). delay: the looper's computation delay in control periods
# (0 ... MAX_DELAY_PERIODS), a whole number stored as a float like the flags.
BANK = SlotTable(
    "bank",
    (
        ("gain", 14),
        ("g_proj", 14),
        ("ga", 14),
        ("gb", 4),
        *_rows(
            "sliding",
            "rho",
            "epsilon",
            "theta_ref",
            "sigma_ref",
            "torque_ff",
            "speed_ff",
            "speed_corr_limit",
            "torque_min",
            "torque_max",
            "angle_lost",
            "sigma_bias",
            "cascade",
            "delay",
        ),
    ),
)
(
    B_GAIN,
    B_G_PROJ,
    B_GA,
    B_GB,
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
    B_DELAY,
) = BANK.offsets
BANK_SLOTS = BANK.size

# A member's controller state cs[column, looper]. gr: G [x(t0) + int(A x + B u_nom)], so that
# s = G x - gr (eq 25); gax: G A x at the last sample; u_nom, u_last: the last nominal and applied
# outputs; u0, u1, s (adjacent, as the records read them) and applied_rel: this period's outputs.
# pending: the commands computed but not yet acting (computation delay), newest first, PENDING_ENTRY each:
# the torque reference less its feed-forward, the relative speed correction and the u_nom (2) it gives.
PENDING_ENTRY = 4  # floats per pending command: torque less feed-forward, relative speed correction, u_nom
CONTROLLER_STATE = SlotTable(
    "controller state",
    (
        ("q", 1),
        ("p", 1),
        ("gr", 2),
        ("gax", 2),
        ("unom", 2),
        ("theta_est", 1),
        ("started", 1),
        ("ulast", 2),
        ("u0", 2),
        ("u1", 2),
        ("s", 2),
        ("applied_rel", 1),
        ("pending", PENDING_ENTRY * MAX_DELAY_PERIODS),
    ),
)
(
    CS_Q,
    CS_P,
    CS_GR,
    CS_GAX,
    CS_UNOM,
    CS_THETA_EST,
    CS_STARTED,
    CS_ULAST,
    CS_U0,
    CS_U1,
    CS_S,
    CS_APPLIED_REL,
    CS_PENDING,
) = CONTROLLER_STATE.offsets
CS_SIZE = CONTROLLER_STATE.size

# A chunk's working state, a row each: by looper, speed by stand, then a slack row that the padded loops
# read past the speeds. The first four follow the blocks of millsim.physics.mill.Layout.
WORKING = SlotTable("working state", _rows("theta", "omega", "sigma", "torque", "speed", "slack"))
X_THETA, X_OMEGA, X_SIGMA, X_TORQUE, X_SPEED, X_SLACK = WORKING.offsets
X_ROWS = WORKING.size

# A chunk's actuator references: torque by looper, speed by stand.
INPUTS = SlotTable("inputs", _rows("torque", "speed"))
U_TORQUE, U_SPEED = INPUTS.offsets
U_ROWS = INPUTS.size

# What depends only on a period's gauges and resistances: by stand, then by looper.
TERMS = SlotTable("gauge terms", _rows("base", "tension_gain", "seen_dh", "seen_dk", "section", "weight", "ratio"))
T_BASE, T_TENSION_GAIN, T_SEEN_DH, T_SEEN_DK, T_SECTION, T_WEIGHT, T_RATIO = TERMS.offsets
T_ROWS = TERMS.size

# The plant stage's scratch: tensions and 1 + S_f by interface, sin and cos of the angle at the step's start.
STAGE_SCRATCH = (4, 2 * ROW)

# (the table, the prefix of its module-level names): what tests/sim/test_slots.py checks
TABLES = ((PLANT, "P_"), (BANK, "B_"), (CONTROLLER_STATE, "CS_"), (WORKING, "X_"), (INPUTS, "U_"), (TERMS, "T_"))
