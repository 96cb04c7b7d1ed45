"""Linearisation of the nonlinear plant by complex-step differentiation (exact to rounding, no step-size trade-off).

The linear models come out in the paper's units (deg, deg/s, MPa, kN*m, cm/s) and carry the integral
states of eq (7): for the mill the state is ``[q (m), theta (m), omega (m), p (m), sigma (m), T_u (m), V_R (n)]``,
which for one looper is the paper's ``[q, theta, omega, p, sigma, T_u, V_R]`` plus the master-stand speed.
"""

from dataclasses import dataclass

import numpy as np

from millsim.params import MillParams
from millsim.physics.mill import Layout, layout_of, rhs
from millsim.units import CM_S, DEG, KNM, MPA, PAPER_STATE_UNITS

COMPLEX_STEP = 1e-30


@dataclass(frozen=True)
class LinearModel:
    """dx/dt = A x + B u + D w in the paper's units, with names and units of every entry."""

    states: list[str]
    inputs: list[str]
    disturbances: list[str]
    units: dict[str, str]
    A: np.ndarray
    B: np.ndarray
    D: np.ndarray

    def to_json(self) -> dict:
        return {
            "states": self.states,
            "inputs": self.inputs,
            "disturbances": self.disturbances,
            "units": self.units,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "D": self.D.tolist(),
        }


def complex_step_jacobian(f, z0: np.ndarray) -> np.ndarray:
    """Jacobian of ``f`` at ``z0``: column k is Im f(z0 + i h e_k) / h."""
    z = z0.astype(complex)
    cols = []
    for k in range(z.size):
        z[k] += 1j * COMPLEX_STEP
        cols.append(np.imag(f(z)) / COMPLEX_STEP)
        z[k] = z0[k]
    return np.array(cols).T


def si_jacobians(p: MillParams, x: np.ndarray, u: np.ndarray):
    """A, B and the (w_omega, w_xi) disturbance matrix of the SI plant at (x, u) with no disturbance."""
    lay = layout_of(p)
    d0 = np.zeros(lay.n_disturbances)
    a = complex_step_jacobian(lambda z: rhs(0.0, z, u, d0, p), x)
    b = complex_step_jacobian(lambda z: rhs(0.0, x, z, d0, p), u)
    w_index = np.r_[np.arange(lay.n_disturbances)[lay.w_omega], np.arange(lay.n_disturbances)[lay.w_xi]]
    d = complex_step_jacobian(lambda z: rhs(0.0, x, u, _scatter(d0, w_index, z), p), np.zeros(w_index.size))
    return a, b, d


def _scatter(base, index, values):
    out = base.astype(values.dtype)
    out[index] = values
    return out


def _paper_scales(lay: Layout):
    m, n = lay.n_loopers, lay.n_stands
    x_scale = np.concatenate([np.full(m, DEG), np.full(m, DEG), np.full(m, MPA), np.full(m, KNM), np.full(n, CM_S)])
    u_scale = np.concatenate([np.full(m, KNM), np.full(n, CM_S)])
    w_scale = np.concatenate([np.full(m, KNM), np.full(m, CM_S)])
    return x_scale, u_scale, w_scale


def mill_model(p: MillParams, x: np.ndarray, u: np.ndarray) -> LinearModel:
    """Coupled linear model of the mill at (x, u), paper units, with the integral states q and p of eq (7)."""
    lay = layout_of(p)
    a, b, d = si_jacobians(p, x, u)
    xs, us, ws = _paper_scales(lay)
    a, b, d = a * xs[None, :] / xs[:, None], b * us[None, :] / xs[:, None], d * ws[None, :] / xs[:, None]
    m, nx = lay.n_loopers, lay.n_states
    # augmented order [q, theta, omega, p, sigma, T_u, V_R]: integrators inserted before theta and sigma
    plant_rows = np.r_[m : 3 * m, 4 * m : nx + 2 * m]
    aug = np.zeros((nx + 2 * m, nx + 2 * m))
    aug[np.ix_(plant_rows, plant_rows)] = a
    aug[np.arange(m), m + np.arange(m)] = 1.0  # q' = theta
    aug[3 * m + np.arange(m), 4 * m + np.arange(m)] = 1.0  # p' = sigma
    b_aug = np.zeros((nx + 2 * m, b.shape[1]))
    b_aug[plant_rows] = b
    d_aug = np.zeros((nx + 2 * m, d.shape[1]))
    d_aug[plant_rows] = d
    return LinearModel(
        _augmented_names(p), _input_names(p), _disturbance_names(p), _augmented_units(p), aug, b_aug, d_aug
    )


def _augmented_names(p: MillParams) -> list[str]:
    loopers = [f"{q}_{k}" for q in ("q", "theta", "omega", "p", "sigma", "T_u") for k in p.looper_numbers]
    return loopers + [f"V_R_{s}" for s in p.stands.names]


def _augmented_units(p: MillParams) -> dict[str, str]:
    return {name: PAPER_STATE_UNITS[name.rsplit("_", 1)[0]] for name in _augmented_names(p)}


def _input_names(p: MillParams) -> list[str]:
    return [f"T_u_ref_{k}" for k in p.looper_numbers] + [f"V_R_ref_{s}" for s in p.stands.names]


def _disturbance_names(p: MillParams) -> list[str]:
    return [f"{w}_{k}" for w in ("w_omega", "w_xi") for k in p.looper_numbers]


def looper_model(segment: MillParams, x: np.ndarray, u: np.ndarray) -> LinearModel:
    """The paper's 7-state looper model (eq 21) from a two-stand segment: the master stand's speed is dropped."""
    full = mill_model(segment, x, u)
    keep_x, keep_u = slice(0, 7), slice(0, 2)
    names = ["q", "theta", "omega", "p", "sigma", "T_u", "V_R"]
    return LinearModel(
        names,
        ["T_u_ref", "V_R_ref"],
        ["w_omega", "w_xi"],
        {k: PAPER_STATE_UNITS[k] for k in names},
        full.A[keep_x, keep_x],
        full.B[keep_x, keep_u],
        full.D[keep_x],
    )
