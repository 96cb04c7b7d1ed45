"""Trim: the equilibrium of the mill at the looper references (theta_r, sigma_r).

Table 2 of the paper is not a steady state (paper-notes): the stand speeds must be found that
balance mass flow at sigma_r, and the looper torques that balance the load at theta_r. Both follow
in closed form: the master (last) stand speed from the exit speed, then each upstream stand from
``(1 + S_f^j) V_j = (1 - S_b^{j+1}) V_{j+1}``.
"""

from dataclasses import dataclass, fields, replace

import numpy as np

from millsim.errors import ScheduleError
from millsim.params import LooperParams, MillParams, StandParams, entry_thickness_per_stand
from millsim.physics import looper
from millsim.physics.mill import layout_of, stand_slips


@dataclass(frozen=True)
class OperatingPoint:
    """An equilibrium of the plant: state, input and the slips and strip speeds that go with it."""

    x: np.ndarray
    u: np.ndarray
    forward_slip: np.ndarray
    backward_slip: np.ndarray
    roll_speed_m_s: np.ndarray
    strip_exit_speed_m_s: np.ndarray
    torque_nm: np.ndarray


def balanced_roll_speeds(p: MillParams, forward_slip, backward_slip) -> np.ndarray:
    """Roll speeds that make every interstand mass flow balance, from the master stand upstream."""
    speeds = np.empty(p.n_stands)
    speeds[-1] = p.exit_speed_m_s / (1.0 + forward_slip[-1])
    for j in range(p.n_stands - 2, -1, -1):
        speeds[j] = (1.0 - backward_slip[j + 1]) * speeds[j + 1] / (1.0 + forward_slip[j])
    return speeds


def trim_mill(p: MillParams) -> OperatingPoint:
    """Equilibrium at the looper references; refuses a mill whose mass flow cannot balance."""
    lp = p.loopers
    zeros = np.zeros(p.n_stands)
    s_f, s_b = stand_slips(lp.sigma_ref_pa, p, zeros, zeros)
    _check_slips(p, s_f, s_b)
    speeds = balanced_roll_speeds(p, s_f, s_b)
    _check_speed_limits(p, speeds)
    torque = looper.load_torque_nm(
        lp.theta_ref_rad,
        lp.sigma_ref_pa,
        p.stands.exit_thickness_m[:-1],
        p.strip.width_m,
        p.strip.density_kg_m3,
        p.gravity_m_s2,
        lp,
    )
    lay = layout_of(p)
    x = np.zeros(lay.n_states)
    x[lay.theta], x[lay.sigma], x[lay.torque], x[lay.speed] = lp.theta_ref_rad, lp.sigma_ref_pa, torque, speeds
    u = np.concatenate((torque, speeds))
    return OperatingPoint(x, u, s_f, s_b, speeds, (1.0 + s_f) * speeds, torque)


def _check_slips(p: MillParams, s_f, s_b) -> None:
    if np.all((s_f >= 0.0) & (s_f < 0.5) & np.isfinite(s_b) & (s_b < 1.0)):  # else the loop below names the stand
        return
    for name, f, b in zip(p.stands.names, s_f, s_b):
        if not (np.isfinite(f) and 0.0 <= f < 0.5):
            raise ScheduleError(
                f"stand {name}: forward_slip={f:.4g} at the tension setpoints is outside [0, 0.5); "
                "the tension difference across the stand is too large for its deformation resistance"
            )
        if not (np.isfinite(b) and b < 1.0):
            raise ScheduleError(f"stand {name}: backward_slip={b:.4g} at the tension setpoints is not below 1")


def _check_speed_limits(p: MillParams, speeds) -> None:
    if np.all((speeds > 0.0) & (speeds <= p.stands.max_roll_speed_m_s)):  # NaN fails: the loop below names the stand
        return
    for name, v, vmax in zip(p.stands.names, speeds, p.stands.max_roll_speed_m_s):
        if not (np.isfinite(v) and 0.0 < v <= vmax):
            raise ScheduleError(
                f"stand {name}: roll speed {v:.4g} m/s needed to balance mass flow is outside "
                f"(0, max_roll_speed_m_s={vmax:.4g}]"
            )


def isolated_looper(p: MillParams, number: int, op: OperatingPoint | None = None) -> MillParams:
    """The paper's single-looper plant as a two-stand segment of the mill around looper ``number``.

    Section 2.2 holds sigma_{i-1}, sigma_{i+1} and V_R^{i+1} invariant: here they are the segment's
    boundary tensions (the neighbours' references) and its master stand, whose speed is the mill's trim
    (``op``, if the caller has it).
    """
    j = p.looper_index(number)
    op = trim_mill(p) if op is None else op
    lp, st = p.loopers, p.stands
    tensions = np.concatenate(([p.entry_tension_pa], lp.sigma_ref_pa, [p.exit_tension_pa]))
    pick_stands = lambda arr: arr[j : j + 2]
    return MillParams(
        strip=replace(p.strip, entry_thickness_m=float(entry_thickness_per_stand(p)[j])),
        stands=StandParams(st.names[j : j + 2], *(pick_stands(getattr(st, f.name)) for f in fields(st)[1:])),
        loopers=LooperParams(*(getattr(lp, f.name)[j : j + 1] for f in fields(lp))),
        exit_speed_m_s=float(op.strip_exit_speed_m_s[j + 1]),
        entry_tension_pa=float(tensions[j]),
        exit_tension_pa=float(tensions[j + 2]),
        first_looper=number,
        gravity_m_s2=p.gravity_m_s2,
    )


def printed_operating_point(segment: MillParams, op: OperatingPoint, upstream_m_s: float, downstream_m_s: float):
    """The state at which the paper linearises: the trim with Table 2's printed stand speeds put back."""
    x = op.x.copy()
    x[layout_of(segment).speed] = (upstream_m_s, downstream_m_s)
    return x
