"""Samples of a mill -> the messages its bus and its archives carry, in boundary units.

The live mill and the batch runs' archives both turn their samples into messages here, so a sample has
the same payload on Zenoh, in a live coil's archive and in a batch run's archive.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from millsim.params import MillParams
from millsim.physics.mill import Layout, stand_slips
from millsim.sim.engine import Block
from millsim.sim.result import SimResult
from millsim.units import DEG, KNM, MM, MPA
from services.bus import keys


@dataclass(frozen=True)
class MillSamples:
    """Samples of every looper and stand at some control instants: SI, except ``u0``, ``u1``, ``s`` in the
    paper's units (kN*m, cm/s), as the controllers produce them.

    Arrays are ``(N,)`` for ``k``, ``(N, loopers)`` or ``(N, loopers, 2)`` per looper, ``(N, stands)`` per stand.
    """

    k: np.ndarray
    period_s: float
    theta_rad: np.ndarray
    omega_rad_s: np.ndarray
    sigma_pa: np.ndarray
    torque_nm: np.ndarray
    theta_ref_rad: np.ndarray
    sigma_ref_pa: np.ndarray
    u0: np.ndarray
    u1: np.ndarray
    s: np.ndarray
    speed_m_s: np.ndarray
    speed_ref_m_s: np.ndarray
    exit_thickness_m: np.ndarray
    forward_slip: np.ndarray

    def __len__(self) -> int:
        return int(self.k.size)

    @classmethod
    def from_block(cls, block: Block, sim_layout: Layout, p: MillParams, period_s: float) -> MillSamples:
        """The samples a ``Simulation.advance`` recorded, with no gauge or resistance disturbance."""
        x, u = block.x, block.u
        no_change = np.zeros((block.k.size, p.n_stands))  # the live mill has no gauge or resistance disturbance
        exit_m = np.broadcast_to(p.stands.exit_thickness_m, no_change.shape)
        sigma = x[:, sim_layout.sigma]
        return cls(
            block.k,
            period_s,
            x[:, sim_layout.theta],
            x[:, sim_layout.omega],
            sigma,
            x[:, sim_layout.torque],
            block.theta_ref,
            block.sigma_ref,
            block.u0,
            block.u1,
            block.s,
            x[:, sim_layout.speed],
            u[:, sim_layout.speed_ref],
            exit_m,
            forward_slips(p, sigma, no_change, no_change),
        )

    @classmethod
    def from_result(
        cls,
        r: SimResult,
        p: MillParams,
        rows: np.ndarray,
        k: np.ndarray,
        period_s: float,
        delta_h_m: np.ndarray,
        delta_k_pa: np.ndarray,
    ) -> MillSamples:
        """Rows ``rows`` of a batch run's result; ``delta_h_m``, ``delta_k_pa`` are its disturbances there."""
        exit_m = p.stands.exit_thickness_m + delta_h_m
        sigma = r.sigma_pa[rows]
        return cls(
            k,
            period_s,
            r.theta_rad[rows],
            r.omega_rad_s[rows],
            sigma,
            r.torque_nm[rows],
            r.theta_ref_rad[rows],
            r.sigma_ref_pa[rows],
            r.u0[rows],
            r.u1[rows],
            r.s[rows],
            r.speed_m_s[rows],
            r.speed_ref_m_s[rows],
            exit_m,
            forward_slips(p, sigma, delta_h_m, delta_k_pa),
        )


def forward_slips(p: MillParams, sigma_pa: np.ndarray, delta_h_m: np.ndarray, delta_k_pa: np.ndarray) -> np.ndarray:
    """Forward slip of every stand at every sample: ``millsim.physics.mill.stand_slips``, one row at a time."""
    return np.array([stand_slips(s, p, dh, dk)[0] for s, dh, dk in zip(sigma_pa, delta_h_m, delta_k_pa)])


class Message(NamedTuple):
    """One sample for the bus and the archive: the key is also the archive topic."""

    key: str
    kind: str  # archive schema: looper_telemetry, stand_telemetry, event
    log_time_ns: int
    payload: dict[str, Any]


class TelemetryKeys:
    """The keys of one mill's loopers and stands, and the running ``seq`` of each key."""

    def __init__(
        self,
        mill: str,
        looper_numbers: Sequence[int],
        stand_numbers: Sequence[int],
        seq: dict[str, int] | None = None,
    ):
        self.loopers = [keys.looper_telemetry(n, mill) for n in looper_numbers]
        self.stands = [keys.stand_telemetry(n, mill) for n in stand_numbers]
        self.seq = {} if seq is None else seq


def telemetry_messages(samples: MillSamples, controllers: Sequence[str], tkeys: TelemetryKeys) -> Iterator[Message]:
    """The looper and stand telemetry of every sample, in boundary units, sample by sample.

    Unit conversion is done on whole arrays; the per-message work is one dict literal (this runs for
    every sample of every looper and stand, 13 000 times a second at 1 kHz).
    """
    period_ns = round(samples.period_s * 1e9)
    t = np.round(samples.k * samples.period_s, 9).tolist()  # 8.95, not 8.950000000000001
    t_ns = (samples.k * period_ns).tolist()
    theta, omega = (samples.theta_rad / DEG).tolist(), (samples.omega_rad_s / DEG).tolist()
    sigma, torque = (samples.sigma_pa / MPA).tolist(), (samples.torque_nm / KNM).tolist()
    theta_ref, sigma_ref = (samples.theta_ref_rad / DEG).tolist(), (samples.sigma_ref_pa / MPA).tolist()
    u0, u1, s = samples.u0.tolist(), samples.u1.tolist(), samples.s.tolist()
    speed, speed_ref = samples.speed_m_s.tolist(), samples.speed_ref_m_s.tolist()
    exit_mm, forward_slip = (samples.exit_thickness_m / MM).tolist(), samples.forward_slip.tolist()
    seq = tkeys.seq
    loopers = list(enumerate(tkeys.loopers))
    stands = list(enumerate(tkeys.stands))
    for i, ti in enumerate(t):
        ni = t_ns[i]
        for j, key in loopers:
            n = seq.get(key, 0)
            seq[key] = n + 1
            yield Message(
                key,
                "looper_telemetry",
                ni,
                {
                    "t": ti,
                    "theta_deg": theta[i][j],
                    "omega_deg_s": omega[i][j],
                    "sigma_mpa": sigma[i][j],
                    "torque_knm": torque[i][j],
                    "speed_m_s": speed[i][j],
                    "theta_ref_deg": theta_ref[i][j],
                    "sigma_ref_mpa": sigma_ref[i][j],
                    "u0": u0[i][j],
                    "u1": u1[i][j],
                    "s": s[i][j],
                    "controller": controllers[j],
                    "seq": n,
                },
            )
        for j, key in stands:
            n = seq.get(key, 0)
            seq[key] = n + 1
            yield Message(
                key,
                "stand_telemetry",
                ni,
                {
                    "t": ti,
                    "speed_m_s": speed[i][j],
                    "speed_ref_m_s": speed_ref[i][j],
                    "exit_thickness_mm": exit_mm[i][j],
                    "forward_slip": forward_slip[i][j],
                    "seq": n,
                },
            )


def stand_numbers(p: MillParams) -> tuple[int, ...]:
    """Stand numbers of a mill or segment: looper j sits between stands j and j + 1 (F1 is stand 1)."""
    return tuple(range(p.first_looper, p.first_looper + p.n_stands))
