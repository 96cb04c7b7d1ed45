"""Disturbance signals of a scenario, sampled at the control instants (held over each period).

``DisturbanceTable.block(k0, k1)`` returns the SI disturbance vector of every control period in
``[k0, k1)``, laid out as ``millsim.physics.mill.Layout``. Noise is drawn once per channel from a
generator seeded by ``(seed, disturbance index, target index)``, so any block is the same whichever
order or process asks for it. ``DisturbanceBatch`` gives the blocks of many tables of one scenario (the
members of a sweep) side by side, the same values at a fraction of the cost.
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from millsim.errors import ScenarioError
from millsim.params import MillParams
from millsim.physics.mill import Layout, layout_of
from millsim.physics.trim import OperatingPoint
from millsim.scenario import LOOPER_CHANNELS, Disturbance, Scenario
from millsim.units import CM_S, KNM, MM, MPA

SAME_ON_EVERY_TARGET = ("constant", "sine", "ramp")  # the others depend on the stand or draw their own noise
SI_PER_CHANNEL_UNIT = {
    "w_omega_knm": KNM,
    "w_xi_cm_s": CM_S,
    "e_t_knm": KNM,
    "e_v_cm_s": CM_S,
    "exit_thickness_mm": MM,
    "deformation_resistance_mpa": MPA,
}


@dataclass(frozen=True)
class _Channel:
    columns: list[int]  # one signal added to each of these columns
    start_s: float
    clock_origin_s: float  # the time at which the signal's own clock reads 0 (start_s, or 0 if absolute)
    signal: Callable[[np.ndarray], np.ndarray]  # the signal's clock -> value in the channel's unit
    scale: float  # SI per unit of the channel
    kind: str  # the signal's kind

    def values(self, tau: np.ndarray) -> np.ndarray:
        """The signal at its clock readings ``tau``, SI."""
        return self.scale * self.signal(tau)

    def active(self, t: np.ndarray) -> int:
        """The first of the ascending times ``t`` at which the channel acts: the active periods are a tail."""
        return int(np.searchsorted(t, self.start_s - 1e-12))


@dataclass(frozen=True)
class _HeldNoise:
    """Uniform noise ``held`` value by value, each for ``sample_period_s`` of the signal's clock."""

    held: np.ndarray
    sample_period_s: float

    def indices(self, tau: np.ndarray) -> np.ndarray:
        return np.minimum((tau / self.sample_period_s).astype(int), self.held.size - 1)

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        return self.held[self.indices(tau)]


class DisturbanceTable:
    """All disturbances of a scenario for one mill, ready to be sampled block by block.

    ``like``: a table of the same scenario on a mill of the same layout (another member of a sweep), whose
    signals that depend on neither the mill nor the seed (constant, sine, ramp) this one shares instead of
    compiling them again.
    """

    def __init__(
        self, scenario: Scenario, p: MillParams, op: OperatingPoint, seed: int, like: "DisturbanceTable | None" = None
    ):
        self.layout = layout_of(p)
        self.scenario = scenario
        self.period_s = scenario.control_period_s
        if like is not None and not (_same(like.scenario, scenario) and like.layout == self.layout):
            raise ScenarioError("like: not a table of this scenario on a mill of this layout")
        self.compiled: list[list[_Channel]] = [
            like.compiled[i]
            if like is not None and dist.signal.kind in SAME_ON_EVERY_TARGET
            else _compile(i, dist, scenario, p, op, self.layout, seed)
            for i, dist in enumerate(scenario.disturbances)
        ]  # each disturbance's channels
        self.channels = [ch for channels in self.compiled for ch in channels]

    def block(self, k0: int, k1: int) -> np.ndarray:
        t = np.arange(k0, k1) * self.period_s
        out = np.zeros((k1 - k0, self.layout.n_disturbances))
        for ch in self.channels:
            first = ch.active(t)
            if first < t.size:
                out[first:, ch.columns] += ch.values(t[first:] - ch.clock_origin_s)[:, None]
        return out


class DisturbanceBatch:
    """The blocks of several ``DisturbanceTable`` s of one scenario side by side, the values their ``block`` gives.

    The tables differ in their seeds and mills; a signal that depends on neither (constant, sine, ramp) is
    computed once for all of them, and the noise of every table is taken from their stacked sequences in one
    step. Each entry adds its channels in the order its own table does, so the sums are the same to the bit.

    ``ahead``: periods sampled at once when a block is asked for that was not sampled yet, the blocks after
    it given as views of them while they last (blocks are asked for in order): a few numpy steps for many
    periods of many tables cost less than the same steps block by block. Each sampling is fresh memory, so a
    block given out is never written again.
    """

    def __init__(self, tables: list[DisturbanceTable], ahead: int = 0):
        first = tables[0]
        for i, table in enumerate(tables):
            same = _same(table.scenario, first.scenario) and table.layout == first.layout
            if not same or len(table.channels) != len(first.channels):
                raise ScenarioError(f"tables.{i}: not a table of the first one's scenario on the same mill layout")
        self.tables, self.layout, self.period_s = tables, first.layout, first.period_s
        # each noise channel's held values, a column per table: a block's rows are then gathered in the layout of
        # the block itself (periods, then tables), where a row per table gathered and transposed was added to it
        # element by element across the rows, three times slower
        self._noise = {
            c: np.stack([_held(t.channels[c]) for t in tables], axis=1)
            for c, ch in enumerate(first.channels)
            if isinstance(ch.signal, _HeldNoise)
        }
        self.ahead = ahead
        self._sampled, self._from = np.empty((0, self.layout.n_disturbances, len(tables))), 0

    def block(self, k0: int, k1: int) -> np.ndarray:
        """The disturbances of periods ``k0 <= k < k1`` of every table, (k1 - k0, n_disturbances, n_tables)."""
        if not self._from <= k0 <= k1 <= self._from + len(self._sampled):
            self._sampled, self._from = self._sample(k0, max(k1, k0 + self.ahead)), k0
        return self._sampled[k0 - self._from : k1 - self._from]

    def _sample(self, k0: int, k1: int) -> np.ndarray:
        t = np.arange(k0, k1) * self.period_s
        out = np.zeros((k1 - k0, self.layout.n_disturbances, len(self.tables)))
        for c, ch in enumerate(self.tables[0].channels):
            first = ch.active(t)
            if first == t.size:
                continue
            tau = t[first:] - ch.clock_origin_s
            if ch.kind in SAME_ON_EVERY_TARGET:
                values = ch.values(tau)[:, None]
            elif isinstance(ch.signal, _HeldNoise):
                values = self._noise[c][ch.signal.indices(tau)]
                values *= ch.scale
            else:
                values = np.column_stack([table.channels[c].values(tau) for table in self.tables])
            for column in ch.columns:
                out[first:, column, :] += values
        return out


def _same(a: Scenario, b: Scenario) -> bool:
    return a is b or a == b  # a sweep's tables share one scenario object: comparing its fields costs more


def _held(ch: _Channel) -> np.ndarray:
    assert isinstance(ch.signal, _HeldNoise)  # the channel of the first table's noise channel
    return ch.signal.held


def _targets(index: int, dist: Disturbance, p: MillParams) -> list[int]:
    """Indices of the loopers or stands a disturbance acts on, refusing ones this mill lacks."""
    if dist.stands is not None:
        names = list(p.stands.names)
        chosen = names if dist.stands == "all" else dist.stands
        for name in chosen:
            if name not in names:
                raise ScenarioError(
                    f"disturbances.{index}.stands: {name} is not a stand of this mill ({', '.join(names)})"
                )
        return [names.index(n) for n in chosen]
    assert dist.loopers is not None  # the model requires exactly one of loopers and stands
    numbers = p.looper_numbers if dist.loopers == "all" else dist.loopers
    return [p.looper_index(n, f"disturbances.{index}.loopers") for n in numbers]


def _column(layout: Layout, channel: str, target: int) -> int:
    block = {
        "w_omega_knm": layout.w_omega,
        "w_xi_cm_s": layout.w_xi,
        "e_t_knm": layout.e_t,
        "e_v_cm_s": layout.e_v,
        "exit_thickness_mm": layout.delta_h,
        "deformation_resistance_mpa": layout.delta_k,
    }[channel]
    return block.start + target


def _compile(index, dist, scenario, p, op, layout, seed) -> list[_Channel]:
    scale = SI_PER_CHANNEL_UNIT[dist.channel]
    targets = _targets(index, dist, p)
    # a signal that is the same on every target is computed once (six loopers: six times less work)
    shared = dist.signal.kind in SAME_ON_EVERY_TARGET and len(set(targets)) == len(targets)  # += adds once per column
    groups = [targets] if shared else [[target] for target in targets]
    channels = []
    for group in groups:
        fn = _signal(dist, group[0], scenario, p, op, [seed, index, group[0]])
        channels.append(
            _Channel(
                [_column(layout, dist.channel, target) for target in group],
                dist.start_s,
                dist.start_s if dist.time_origin == "start" else 0.0,
                fn,
                scale,
                dist.signal.kind,
            )
        )
    return channels


def _signal(dist: Disturbance, target: int, scenario: Scenario, p: MillParams, op: OperatingPoint, seed: list[int]):
    """The signal's function of its clock; ``seed`` seeds its noise, if it draws any (a generator costs more than
    most signals)."""
    sig = dist.signal
    if sig.kind == "constant":
        return lambda tau: np.full_like(tau, sig.value)
    if sig.kind == "sine":
        return lambda tau: sig.amplitude * np.sin(sig.frequency_rad_s * tau + sig.phase_rad)
    if sig.kind == "noise":
        rng = np.random.default_rng(seed)
        return _HeldNoise(
            rng.uniform(sig.low, sig.high, int(scenario.duration_s / sig.sample_period_s) + 2), sig.sample_period_s
        )
    if sig.kind == "ramp":
        return lambda tau: sig.rate_per_s * np.minimum(tau, sig.duration_s)
    stand = target if dist.channel not in LOOPER_CHANNELS else None
    if sig.kind == "eccentricity":
        omega = sig.harmonic * op.roll_speed_m_s[stand] / p.stands.work_roll_radius_m[stand]
        return lambda tau: sig.amplitude * np.sin(omega * tau)
    delay = _travel_time_from_first_stand_s(p, op)[stand]
    return lambda tau: _skid_bumps(tau - delay, sig.amplitude, sig.period_s, sig.width_s)


def _travel_time_from_first_stand_s(p: MillParams, op: OperatingPoint) -> np.ndarray:
    """Time a point of the strip takes from F1 to each stand (skid marks reach each stand in turn)."""
    legs = p.loopers.span_m / op.strip_exit_speed_m_s[:-1]
    return np.concatenate(([0.0], np.cumsum(legs)))


def _skid_bumps(tau, amplitude, period_s, width_s):
    phase = np.mod(tau, period_s)
    bump = 0.5 * (1.0 - np.cos(2.0 * np.pi * phase / width_s))
    return np.where((tau >= 0) & (phase < width_s), amplitude * bump, 0.0)
