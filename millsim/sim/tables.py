"""The kernel's parameter tables of one mill: the plant table and the controller table (``Bank``).

Both are laid out by ``millsim.sim.slots``, a column per stand (looper slots in the first n - 1 columns);
the engine copies them into chunk rows, member by member, for the kernel to read.
"""

import numpy as np

from millsim.control.base import LooperController
from millsim.errors import ScenarioError
from millsim.params import MillParams, entry_thickness_per_stand
from millsim.physics.trim import OperatingPoint
from millsim.sim import slots


def check_same_mill(p: MillParams, other: MillParams, field: str) -> None:
    """Refuse ``other`` unless it has the stands and loopers of ``p`` (by name and number), in one line."""
    if other.stands.names != p.stands.names or other.looper_numbers != p.looper_numbers:
        raise ScenarioError(
            f"{field}: stands {', '.join(other.stands.names)} and loopers {other.looper_numbers}, "
            f"not the stands {', '.join(p.stands.names)} and loopers {p.looper_numbers} of this mill"
        )


def pack_plant(p: MillParams) -> np.ndarray:
    """The kernel's plant table (``slots.PLANT`` rows by stand) of a mill; looper rows fill n - 1 columns."""
    st, lp = p.stands, p.loopers
    n, m = p.n_stands, p.n_loopers
    g, rho, width = p.gravity_m_s2, p.strip.density_kg_m3, p.strip.width_m
    plant = np.zeros((slots.PLANT_ROWS, n))
    plant[slots.P_ENTRY_H] = entry_thickness_per_stand(p)
    plant[slots.P_EXIT_H] = st.exit_thickness_m
    plant[slots.P_ROLL_RADIUS] = st.work_roll_radius_m
    plant[slots.P_RESISTANCE] = st.deformation_resistance_pa
    plant[slots.P_INV_T_ASR] = 1.0 / st.asr_time_constant_s
    plant[slots.P_WIDTH] = width
    looper_rows = {
        slots.P_ARM: lp.arm_length_m,
        slots.P_LIFT0: lp.roll_radius_m - lp.pivot_depth_m,
        slots.P_UP_DIST: lp.upstream_distance_m,
        slots.P_DOWN_DIST: lp.downstream_distance_m,
        slots.P_E_OVER_SPAN: p.strip.youngs_modulus_pa / lp.span_m,
        slots.P_INV_INERTIA: 1.0 / lp.inertia_kg_m2,
        slots.P_INV_T_ATR: 1.0 / lp.atr_time_constant_s,
        slots.P_STRIP_WEIGHT: 0.5 * g * rho * lp.span_m * width * lp.arm_length_m,
        slots.P_LOOPER_WEIGHT: g * lp.mass_kg * lp.cog_distance_m,
    }
    for row, values in looper_rows.items():
        plant[row, :m] = values
    plant[slots.P_BOUNDARY_TENSION, :2] = p.entry_tension_pa, p.exit_tension_pa
    return plant


# the controller table's slots by name, looked up once (a Bank is made for every run and every batch member)
_BANK_SPANS = {name: slots.BANK.span(name) for name, _ in slots.BANK.slots}


class Bank:
    """The looper controllers of one mill: named views of its controller table.

    ``table`` is (``slots.BANK_SLOTS``, n_stands), the kernel's slots by looper (``speed_ff`` by stand,
    ``cascade`` in column 0); every attribute below is a numpy view into it, so writing
    ``bank.sigma_bias[j] = ...`` changes what the kernel reads. Flags (``sliding``, ``angle_lost``,
    ``cascade``) are stored as 0.0 / 1.0, and so is ``delay_periods``, a whole number of control periods.
    """

    def __init__(self, table: np.ndarray):
        m = table.shape[1] - 1
        self.table = table

        def matrices(slot: str, shape: tuple[int, int]) -> np.ndarray:
            span = _BANK_SPANS[slot]
            view = table[span.start : span.stop, :m].T.reshape((m, *shape))
            assert np.shares_memory(view, table)  # splitting an axis never copies
            return view

        def row(slot: str, columns: int = m) -> np.ndarray:
            return table[_BANK_SPANS[slot].start, :columns]

        self.gain, self.g_proj = matrices("gain", (2, 7)), matrices("g_proj", (2, 7))
        self.ga, self.gb = matrices("ga", (2, 7)), matrices("gb", (2, 2))  # from set_controller
        self.sliding, self.rho, self.epsilon = row("sliding"), row("rho"), row("epsilon")
        self.theta_ref, self.sigma_ref = row("theta_ref"), row("sigma_ref")
        self.torque_ff, self.speed_ff = row("torque_ff"), row("speed_ff", m + 1)
        self.speed_corr_limit = row("speed_corr_limit")
        self.torque_min, self.torque_max = row("torque_min"), row("torque_max")
        self.angle_lost, self.sigma_bias = row("angle_lost"), row("sigma_bias")
        self.cascade = row("cascade", 1)
        self.delay_periods = row("delay")

    def set_controller(self, j: int, controller: LooperController) -> None:
        self.gain[j], self.sliding[j], self.rho[j], self.epsilon[j] = (
            controller.K,
            controller.sliding,
            controller.rho,
            controller.epsilon,
        )
        G = controller.G  # a pseudo-inverse: once
        self.g_proj[j] = G
        self.ga[j], self.gb[j] = G @ controller.A, G @ controller.B


def check_delay_periods(periods) -> int:
    """``periods`` as the whole number of control periods of a computation delay, or a one-line ScenarioError.

    >>> check_delay_periods(2)
    2
    """
    whole = isinstance(periods, (int, np.integer)) and not isinstance(periods, bool)
    if not whole or not 0 <= periods <= slots.MAX_DELAY_PERIODS:
        raise ScenarioError(
            f"control_delay_periods: {periods!r} is not a whole number of periods from 0 to {slots.MAX_DELAY_PERIODS}"
        )
    return int(periods)


def pack_bank(
    bank: Bank,
    p: MillParams,
    op: OperatingPoint,
    controllers: list[LooperController],
    cascade: bool,
    delay_periods: int = 0,
) -> None:
    """Fill ``bank`` afresh: the controller table of a mill at its operating point, no faults, no limits; every
    looper's command acts ``delay_periods`` control periods after the sample it is computed from."""
    bank.table[...] = 0.0
    for j, controller in enumerate(controllers):
        bank.set_controller(j, controller)
    bank.theta_ref[:], bank.sigma_ref[:] = p.loopers.theta_ref_rad, p.loopers.sigma_ref_pa
    bank.torque_ff[:], bank.speed_ff[:] = op.torque_nm, op.roll_speed_m_s
    bank.speed_corr_limit[:], bank.torque_min[:], bank.torque_max[:] = np.inf, -np.inf, np.inf
    bank.cascade[0] = cascade
    bank.delay_periods[:] = check_delay_periods(delay_periods)
