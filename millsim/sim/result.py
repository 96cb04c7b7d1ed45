"""The outcome of a simulation run: time series in SI plus what the controllers did."""

from dataclasses import dataclass, field

import numpy as np


@dataclass
class SimResult:
    """Recorded samples of a run; sample k holds the state at ``t_s[k]`` and the references applied after it.

    ``u0``, ``u1`` and ``s`` are in the paper's units (kN*m, cm/s), like the controllers that made them;
    ``w_paper`` holds each looper's (w_omega kN*m, w_xi cm/s) for the H-infinity index.
    """

    t_s: np.ndarray
    theta_rad: np.ndarray
    omega_rad_s: np.ndarray
    sigma_pa: np.ndarray
    torque_nm: np.ndarray
    speed_m_s: np.ndarray
    torque_ref_nm: np.ndarray
    speed_ref_m_s: np.ndarray
    u0: np.ndarray
    u1: np.ndarray
    s: np.ndarray
    theta_ref_rad: np.ndarray
    sigma_ref_pa: np.ndarray
    speed_ff_m_s: np.ndarray
    torque_ff_nm: np.ndarray
    w_paper: np.ndarray
    looper_numbers: tuple[int, ...]
    stand_names: tuple[str, ...]
    controllers: dict[int, str]
    status: str = "ok"
    message: str = ""
    events: list[dict] = field(default_factory=list)
    engine_s: float = 0.0  # wall time in the engine's compiled advances (a batch member's: its share)

    @property
    def ok(self) -> bool:
        return self.status == "ok"
