"""The fixed-step simulation engine: the nonlinear plant under sampled looper controllers.

The plant is integrated by RK4 (``substeps`` per control period); every looper controller is sampled
once per period and its output held (zero-order hold), as are the disturbances. ``Simulation`` owns
the state and advances it block by block, so runs, the live mill and tests drive the same object;
events (setpoints, controller switches, faults) are applied between blocks. ``millsim.sim.batch``
advances many of them together through the same kernel.
"""

import sys
import time
from dataclasses import dataclass

import numpy as np

from millsim.control.base import LooperController
from millsim.errors import MillsimError, ScenarioError
from millsim.params import MillParams
from millsim.physics.mill import layout_of
from millsim.physics.trim import OperatingPoint, trim_mill
from millsim.setpoint import apply_setpoint
from millsim.sim import kernel, slots
from millsim.sim.tables import Bank, check_same_mill, pack_bank, pack_plant

STATUS_NAMES = {kernel.OK: "ok", kernel.DIVERGED: "diverged", kernel.SLACK: "slack"}
_ONE_COLUMN = np.zeros(1, dtype=np.int64)  # a run alone reads the one column of its disturbances


@dataclass
class Block:
    """Samples recorded while advancing one block of control periods."""

    k: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u0: np.ndarray
    u1: np.ndarray
    s: np.ndarray
    theta_ref: np.ndarray
    sigma_ref: np.ndarray
    speed_ff: np.ndarray
    torque_ff: np.ndarray


class EngineArrays:
    """State, controller state, controller and plant tables of N runs in the kernel's layout.

    Members go ``width`` to a chunk (``kernel.chunk_width``); ``member(b)`` gives numpy views of member
    ``b``'s state (n_states), controller state (n_loopers, CS_SIZE), controller table (BANK_SLOTS,
    n_stands) and plant table (PLANT_ROWS, n_stands), so reading or writing them reads or writes what the
    kernel advances.
    """

    def __init__(self, n_members: int, n_stands: int):
        self.n_members, self.n_stands = n_members, n_stands
        self.width = kernel.chunk_width(n_stands, n_members)
        n_chunks = -(-n_members // self.width)
        n_states = 5 * n_stands - 4
        self.x = np.zeros((n_chunks, n_states, self.width))
        self.cs = np.zeros((n_chunks, slots.CS_SIZE * slots.ROW))
        self.bank = np.zeros((n_chunks, slots.BANK_SLOTS * slots.ROW))
        self.plant = np.zeros((n_chunks, slots.PLANT_ROWS * slots.ROW))
        self._lent: np.ndarray | None = None  # the last record buffer handed out
        self._released: np.ndarray | None = None  # ... once its consumer gave it back
        self._probe = np.empty(0)  # held like _lent, so that how the interpreter counts references cancels out

    def records(self, k: int, n_periods: int, record_every: int) -> np.ndarray:
        """A buffer for the records of the periods of [k, k + n_periods) that are recorded, in the kernel's
        layout: (n_chunks, n_rec, record_size * width).

        Fresh memory, unless the consumer gave the last buffer back (``release_records``) and it has the
        same shape: a consumer that reduces each block before the next advance then has the records written
        into memory already mapped, instead of pages the OS must zero first, which costs about as much as
        writing them (64 MB a block for 100 members). A buffer that was not given back is never written again.
        """
        n_rec = recorded_periods(k, n_periods, record_every).size
        shape = (self.x.shape[0], n_rec, kernel.record_size(self.n_stands) * self.width)
        released, self._released = self._released, None
        self._lent = released if released is not None and released.shape == shape else np.empty(shape)
        return self._lent

    def release_records(self, if_unused: bool = False) -> None:
        """Give the last record buffer back: nothing refers to it any more, so the next advance may write it.

        The consumer promises that no Block of it, view, pointer or buffer export is in use. Python
        references are counted, and a release while a Block or a view of one is alive is refused; a raw
        pointer (ctypes, the buffer protocol) cannot be counted and is the consumer's to drop first. With
        ``if_unused`` a buffer still referred to is kept instead (the next advance records into fresh memory):
        for a consumer that keeps nothing but may run beside a sampling profiler (a Dask worker's), whose
        snapshot of a returned frame keeps that frame's views alive for a moment.
        """
        if self._lent is None:
            return
        holders = sys.getrefcount(self._lent) - sys.getrefcount(self._probe)
        if holders > 0 and if_unused:
            self._lent = None
            return
        if holders > 0:
            raise MillsimError(f"release_records: {holders} references to the last records are alive (Blocks, views)")
        self._released, self._lent = self._lent, None

    def member(self, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        c, lane = divmod(b, self.width)
        n = self.n_stands
        cs = kernel.member_columns(self.cs[c], n - 1, self.width, lane).T
        bank, plant = (kernel.member_columns(table[c], n, self.width, lane) for table in (self.bank, self.plant))
        return self.x[c, :, lane], cs, bank, plant

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """The arguments of ``kernel.advance`` before the disturbances: the tables and the number of stands."""
        return self.x, self.cs, self.bank, self.plant, self.n_stands


def load_kernel() -> None:
    """Load the compiled kernel now (from numba's cache, or compile it), by an advance of no periods with the
    argument types of every advance: a process that will run many runs (a pool worker, as it starts) then does
    not pay it, about a quarter of a second, inside its first run, whose engine time it would count."""
    arrays = EngineArrays(1, 2)
    rec = np.empty((1, 0, kernel.record_size(2) * arrays.width))
    status, done = np.full(1, kernel.OK, dtype=np.int64), np.zeros(1, dtype=np.int64)
    kernel.advance(*arrays.kernel_arrays(), np.zeros((0, 1, 1)), _ONE_COLUMN, 1e-3, 1, 0, 1, rec, status, done)


def _held(row: np.ndarray, count: int) -> np.ndarray:
    """``row`` (1-D, contiguous, owned by the result from now on) seen as ``count`` identical read-only rows
    (stride 0, like ``np.broadcast_to``, whose checks cost more than the rest of a Block)."""
    held = np.ndarray((count, row.size), dtype=row.dtype, buffer=row, strides=(0, row.itemsize))
    held.flags.writeable = False
    return held


def recorded_periods(k0: int, done: int, record_every: int) -> np.ndarray:
    """The periods of [k0, k0 + done) that are recorded: those whose index is a multiple of ``record_every``."""
    return np.arange(k0 + (-k0) % record_every, k0 + done, record_every)


def lane_records(rec: np.ndarray, arrays: EngineArrays, c: int, count: int) -> tuple[np.ndarray, ...]:
    """Views of the first ``count`` records of chunk ``c`` with the member lane first: x (width, count,
    n_states), u (width, count, n_inputs), then u0, u1 and s (width, count, n_loopers, 2)."""
    n, width = arrays.n_stands, arrays.width
    n_states, n_inputs, m = 5 * n - 4, 2 * n - 1, n - 1
    lanes = rec[c, :count].reshape(count, rec.shape[-1] // width, width).transpose(2, 0, 1)
    outputs = lanes[..., n_states + n_inputs :].reshape(width, count, 3, 2, m).transpose(0, 1, 2, 4, 3)
    return (
        lanes[..., :n_states],
        lanes[..., n_states : n_states + n_inputs],
        outputs[:, :, 0],
        outputs[:, :, 1],
        outputs[:, :, 2],
    )


def member_block(
    views: tuple[np.ndarray, ...], lane: int, ks: np.ndarray, bank: Bank, tile_references: bool = True
) -> Block:
    """The Block of member ``lane`` of a chunk's ``lane_records`` (views of them), recorded at periods
    ``ks``. The references are tiled, or read-only rows of one copy."""
    x, u, u0, u1, s = (v[lane] for v in views)
    refs = (bank.theta_ref, bank.sigma_ref, bank.speed_ff, bank.torque_ff)
    if tile_references:
        return Block(ks, x, u, u0, u1, s, *(np.tile(a, (ks.size, 1)) for a in refs))
    held = _held(np.concatenate(refs), ks.size)  # one copy of the values during the block
    m, n = bank.theta_ref.size, bank.speed_ff.size
    return Block(ks, x, u, u0, u1, s, held[:, :m], held[:, m : 2 * m], held[:, 2 * m : 2 * m + n], held[:, 2 * m + n :])


class Simulation:
    """A mill under its looper controllers, advanced in blocks of control periods from the trim.

    Each controller samples the plant once a period; its command acts on the actuators from the same
    period, or ``control_delay_periods`` periods later (computation delay, 0 to ``slots.MAX_DELAY_PERIODS``).

    The run starts at the trim of its plant ``p``. The feed-forward (looper torques and stand speeds about
    which the controllers act) is that trim too, unless ``setup_params`` is given: the mill a set-up model
    believes in (the nominal schedule, say, while ``p`` is the true, perturbed plant), whose trim then gives
    the feed-forward, here and after every setpoint change. The controllers' integrators have to make up the
    difference, as on a mill whose set-up model is off.

    ``x``, ``cs`` and ``bank`` are views of the kernel's arrays (assigning ``x`` or ``cs`` copies into
    them); a Block's records are views of its advance's buffer (``EngineArrays.records``), fresh memory each
    advance unless the consumer gives the last one back (``release_records``).
    """

    def __init__(
        self,
        p: MillParams,
        controllers: list[LooperController],
        *,
        period_s: float = 1e-3,
        substeps: int = 1,
        cascade: bool = False,
        record_every: int = 1,
        control_delay_periods: int = 0,
        setup_params: MillParams | None = None,
        trims: tuple[OperatingPoint, OperatingPoint | None] | None = None,
        home: tuple[EngineArrays, int] | None = None,
    ):
        if len(controllers) != p.n_loopers:
            raise ScenarioError(f"controllers: {len(controllers)} given for {p.n_loopers} loopers")
        if setup_params is not None:
            check_same_mill(p, setup_params, "setup_params")
        self.params, self.setup_params = p, setup_params
        # the trims of p and setup_params, from a caller that has them already (a batch whose members share mills)
        op, self._setup_op = trims or (trim_mill(p), None if setup_params is None else trim_mill(setup_params))
        self.layout = layout_of(p)
        self.op = op
        self.controllers = list(controllers)
        self.period_s, self.substeps, self.record_every = period_s, substeps, record_every
        self.k = 0
        self.status = kernel.OK
        self.engine_s = 0.0  # wall time in kernel.advance (alone; a batch keeps its own)
        self.batch: object | None = None  # the BatchSimulation that advances this run, if it is a member of one
        # where the run's state lives: member b of a batch's arrays (home), or arrays of its own
        self._bind(*(home or (EngineArrays(1, p.n_stands), 0)))
        self._views[0][:] = self.op.x
        pack_bank(self._bank, p, self.feedforward(), controllers, cascade, control_delay_periods)
        self._views[3][...] = pack_plant(p)

    def _bind(self, arrays: EngineArrays, b: int) -> None:
        self._arrays, self._member = arrays, b
        self._views = arrays.member(b)
        self._bank = Bank(self._views[2])

    @property
    def x(self) -> np.ndarray:
        """The plant state (a view into the engine's arrays; assigning copies into them)."""
        return self._views[0]

    @x.setter
    def x(self, value) -> None:
        self.x[...] = value

    @property
    def cs(self) -> np.ndarray:
        """The controller state (n_loopers, slots.CS_SIZE), a view like ``x``."""
        return self._views[1]

    @cs.setter
    def cs(self, value) -> None:
        self.cs[...] = value

    @property
    def bank(self) -> Bank:
        return self._bank

    @property
    def plant(self) -> np.ndarray:
        """The plant table (``slots.PLANT_ROWS``, n_stands) the kernel rolls this run's mill by, a view."""
        return self._views[3]

    def feedforward(self) -> OperatingPoint:
        """The operating point the feed-forward comes from: the trim of ``setup_params``, or of the plant."""
        return self.op if self._setup_op is None else self._setup_op

    @property
    def t_s(self) -> float:
        return self.k * self.period_s

    def advance(self, dist: np.ndarray) -> Block:
        """Advance ``len(dist)`` control periods (stops early if the plant diverges)."""
        if self.batch is not None:
            raise MillsimError("advance: this simulation is a member of a batch; advance the batch")
        lay = self.layout
        n = dist.shape[0]
        rec = self._arrays.records(self.k, n, self.record_every)
        status, done = np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64)
        started = time.perf_counter()
        kernel.advance(
            *self._arrays.kernel_arrays(),
            np.ascontiguousarray(dist, dtype=float).reshape(n, lay.n_disturbances, 1),
            _ONE_COLUMN,
            self.period_s,
            self.substeps,
            self.k,
            self.record_every,
            rec,
            status,
            done,
        )
        self.engine_s += time.perf_counter() - started
        ks = recorded_periods(self.k, int(done[0]), self.record_every)
        block = member_block(lane_records(rec, self._arrays, 0, ks.size), 0, ks, self.bank)
        self.k += int(done[0])
        self.status = int(status[0])
        return block

    def release_records(self) -> None:
        """Say that nothing of the last advance's Blocks is in use any more (``EngineArrays.release_records``),
        so the next advance may record into the same memory instead of fresh pages."""
        if self.batch is not None:
            raise MillsimError("release_records: this simulation is a member of a batch; release the batch's")
        self._arrays.release_records()

    # --- events -------------------------------------------------------------------------------------

    def looper_index(self, number: int) -> int:
        return self.params.looper_index(number)

    def set_setpoint(self, number: int, theta_rad: float | None = None, sigma_pa: float | None = None) -> None:
        """New references for one looper; the feedforward torques and stand speeds follow the new trim (of the
        set-up model's mill, if the run has one)."""
        p = apply_setpoint(self.params, number, theta_rad, sigma_pa)
        if self.setup_params is not None:
            self.setup_params = apply_setpoint(self.setup_params, number, theta_rad, sigma_pa)
            self._setup_op = trim_mill(self.setup_params)
        self.params, self.op = p, trim_mill(p)
        ff = self.feedforward()
        self.bank.theta_ref[:] = p.loopers.theta_ref_rad
        self.bank.sigma_ref[:] = p.loopers.sigma_ref_pa
        self.bank.torque_ff[:] = ff.torque_nm
        self.bank.speed_ff[:] = ff.roll_speed_m_s

    def switch_controller(self, number: int, controller: LooperController) -> None:
        """Bumpless switch: the new controller's integrators start where its output equals the old output."""
        j = self.looper_index(number)
        xj = kernel.looper_state(self.x, self.cs, self.bank, j)
        u_last = self.cs[j, slots.CS_ULAST : slots.CS_ULAST + 2]
        K = controller.K
        rest = u_last - K[:, [1, 2, 4, 5, 6]] @ xj[[1, 2, 4, 5, 6]]
        qp = np.linalg.lstsq(K[:, [0, 3]], rest, rcond=None)[0]
        self.cs[j, slots.CS_Q], self.cs[j, slots.CS_P] = qp
        self.cs[j, slots.CS_STARTED] = 0.0  # the sliding surface restarts at s = 0
        self.bank.set_controller(j, controller)
        self.controllers[j] = controller

    def lose_angle_sensor(self, number: int) -> None:
        """From now on the controller dead-reckons the angle from the looper speed."""
        self.bank.angle_lost[self.looper_index(number)] = True

    def bias_tension_meter(self, number: int, bias_pa: float) -> None:
        self.bank.sigma_bias[self.looper_index(number)] = bias_pa

    def limit_speed_correction(self, number: int, limit_m_s: float) -> None:
        self.bank.speed_corr_limit[self.looper_index(number)] = limit_m_s

    def set_cascade(self, enabled: bool) -> None:
        self.bank.cascade[0] = enabled
