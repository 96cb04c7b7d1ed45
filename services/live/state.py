"""What request threads read of the live mill: the pacing thread's last snapshot, as the JSON of
``GET /mill/state`` (and the Zenoh ``state`` queryable)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from millsim.params import MillParams
from millsim.physics.mill import layout_of
from millsim.units import DEG, MPA
from services.live.coils import Coil
from services.live.config import LiveConfig
from services.telemetry import stand_numbers


class Snapshot(NamedTuple):
    """The simulation as the pacing thread left it after its last block or command (``x`` is a copy)."""

    coil: Coil
    t_s: float
    x: np.ndarray
    params: MillParams
    controllers: tuple[str, ...]

    @classmethod
    def of(cls, sim, coil: Coil) -> Snapshot:
        """The snapshot of a ``Simulation`` rolling ``coil`` now."""
        return cls(coil, sim.t_s, sim.x.copy(), sim.params, tuple(c.name for c in sim.controllers))


@dataclass(frozen=True)
class SetpointApplied:
    """A setpoint change as the pacing thread applied it (the references after the change, at ``t_s``)."""

    looper: int
    theta_ref_deg: float
    sigma_ref_mpa: float
    t_s: float


def mill_state(
    config: LiveConfig,
    snap: Snapshot | None,
    pending: dict,
    fault: dict | None,
    *,
    rolling: bool,
    stopped: bool,
    counters: dict,
) -> dict:
    """The JSON of ``GET /mill/state``: the status, the counters, and the coil of the snapshot.

    ``status`` is ``stopped`` once the pacing thread ended, ``faulted`` from a schedule that faulted too often
    until the next coil change, ``synthesizing`` while a coil or controller is designed (or before the first
    coil), else ``rolling``.
    """
    if stopped:
        status = "stopped"
    elif fault is not None:
        status = "faulted"
    elif pending["schedule"] is not None or pending["controllers"] or snap is None:
        status = "synthesizing"
    else:
        status = "rolling"
    return {
        "mill": config.mill,
        "status": status,
        "rolling": rolling,
        "telemetry_rate_hz": config.telemetry_rate_hz,
        "block_s": config.periods_per_block * config.period_s,
        "control_delay_periods": config.control_delay_periods,
        **counters,
        "pending": pending,
        "fault": fault,
        **coil_state(snap),
    }


def telemetry_counts(bus: dict[str, int], drops: dict[str, int]) -> dict:
    """The bus's and the outbox's counters, and the fraction of samples lost on the way."""
    lost = bus["dropped"] + drops["samples_dropped"]
    offered = bus["published"] + bus["failed"] + bus["queue_depth"] + lost
    return {**bus, **drops, "drop_fraction": lost / offered if offered else 0.0}


def coil_state(snap: Snapshot | None) -> dict:
    """The coil, time, schedule, loopers and stands of the snapshot (empty before the first coil rolls)."""
    if snap is None:
        return {"coil": None, "t_s": None, "schedule": None, "loopers": [], "stands": []}
    p = snap.params
    lay = layout_of(p)
    x = snap.x
    plan = snap.coil.design.plan
    loopers = [
        {
            "looper": n,
            "controller": snap.controllers[j],
            "theta_deg": _finite(x[lay.theta][j] / DEG),
            "sigma_mpa": _finite(x[lay.sigma][j] / MPA),
            "theta_ref_deg": float(p.loopers.theta_ref_rad[j] / DEG),
            "sigma_ref_mpa": float(p.loopers.sigma_ref_pa[j] / MPA),
            "theta_min_deg": float(p.loopers.theta_min_rad[j] / DEG),
            "theta_max_deg": float(p.loopers.theta_max_rad[j] / DEG),
        }
        for j, n in enumerate(p.looper_numbers)
    ]
    stands = [
        {"stand": number, "name": name, "speed_m_s": _finite(x[lay.speed][i])}
        for i, (number, name) in enumerate(zip(stand_numbers(p), p.stands.names))
    ]
    return {
        "coil": snap.coil.number,
        "t_s": snap.t_s,
        "schedule": {"id": plan.schedule_id, "name": plan.schedule.name, "started_utc": snap.coil.started_utc},
        "loopers": loopers,
        "stands": stands,
    }


def _finite(value) -> float | None:
    """A float for JSON; None for the NaN of a plant that diverged in the last block."""
    value = float(value)
    return value if np.isfinite(value) else None
