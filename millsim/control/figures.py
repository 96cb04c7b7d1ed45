"""Figures of merit of a designed looper controller, measured the same way whatever designed it.

Every controller (a PID scheme, the paper's H-infinity, the mixed H2/H-infinity design, with or without
ISMC) is judged on the same linear model by the same routines: the closed-loop ``||T_zw||_inf`` on the
paper's ``z`` (C and H under eq 24, :func:`millsim.control.norms.hinf_norm`), the closed-loop poles of
``A + B K``, the largest gain, and the spectral radius of the sampled loop with one period of computation
delay (:mod:`millsim.control.delay`). The norm is that of the linear part ``u0 = K x``: ISMC adds a
nonlinear term whose effect the delay figure covers (linearised at its steepest) and the norm does not.
"""

from dataclasses import dataclass

import numpy as np

from millsim.control.base import PAPER_C, PAPER_H, LooperController
from millsim.control.delay import spectral_radius_delayed
from millsim.control.hinf import closed_loop
from millsim.control.norms import hinf_norm
from millsim.errors import SynthesisError
from millsim.physics.linearize import LinearModel


@dataclass(frozen=True)
class DesignFigures:
    """What :func:`design_figures` measures on one controller.

    Attributes
    ----------
    gamma : float or None
        ``||T_zw||_inf`` on the paper's ``z`` under ``u = K x``; None when ``A + B K`` is not Hurwitz (the
        norm is infinite), with the reason in ``gamma_undefined``.
    gamma_undefined : str
        Why ``gamma`` is None, else empty.
    poles : numpy.ndarray
        Eigenvalues of ``A + B K`` in 1/s, sorted by real part, then imaginary part.
    max_abs_K : float
        Largest entry of ``|K|`` in the paper's units.
    spectral_radius_delay_1 : float
        Largest eigenvalue modulus of the sampled loop with one period of delay (< 1: stable).
    period_s : float
        The control period of that sampled loop.
    """

    gamma: float | None
    gamma_undefined: str
    poles: np.ndarray
    max_abs_K: float
    spectral_radius_delay_1: float
    period_s: float

    @property
    def slowest_pole_per_s(self) -> float:
        return float(self.poles.real.max())

    @property
    def fastest_pole_per_s(self) -> float:
        return float(self.poles.real.min())


def design_figures(model: LinearModel, controller: LooperController, period_s: float = 1e-3) -> DesignFigures:
    """Measure ``controller`` on the 7-state looper ``model`` it was designed for (eq 21, paper units).

    Parameters
    ----------
    model : millsim.physics.linearize.LinearModel
        The augmented looper model ``x = [q, theta, omega, p, sigma, T_u, V_R]``.
    controller : millsim.control.base.LooperController
        Any designed controller.
    period_s : float
        Control period of the sampled loop, in s.

    Returns
    -------
    DesignFigures
    """
    K = np.asarray(controller.K, dtype=float)
    loop = closed_loop(model.A, model.B, model.D, PAPER_C, PAPER_H, K)
    poles = np.linalg.eigvals(loop.A)
    poles = poles[np.lexsort((poles.imag, poles.real))]
    gamma, undefined = None, ""
    try:
        gamma = hinf_norm(loop.A, loop.B, loop.C)
    except SynthesisError as exc:  # an integrator outside the loop (pid-angle-only's p): the norm is infinite
        undefined = f"infinite: in A + B K, {exc}"
    return DesignFigures(
        gamma=gamma,
        gamma_undefined=undefined,
        poles=poles,
        max_abs_K=float(np.max(np.abs(K))),
        spectral_radius_delay_1=spectral_radius_delayed(model, controller, period_s, 1),
        period_s=period_s,
    )
