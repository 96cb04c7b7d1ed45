"""The Controller contract: what every looper controller hands to the engine, and how one is designed.

Every looper controller acts on the augmented deviation state of eq (21) in the paper's units,
``x = [q, theta, omega, p, sigma, T_u, V_R]``, and returns ``u = u0 + u1`` (eq 10), corrections of the
ATR and ASR references in kN*m and cm/s. The PID baselines and H-infinity are the linear part
``u0 = K x``; ``ismc-hinf`` adds the integral sliding-mode term ``u1`` of eqs (25)-(26). The units are
the paper's because K, rho and epsilon were designed in them (paper-notes).

A controller name maps to its designer in ``DESIGNERS`` (like ``solve_ivp``'s methods): a function of
the 7-state looper model and the options that returns a ``LooperController``; a new family is one entry
there. A ``plant-`` name (``PLANT_WIDE``) is the same family designed for all loopers together on the
coupled mill (``millsim.control.plantwide``); it has no designer of one looper's model. Designs are pure
functions of the linear model, the options and the code, so they are cached by content hash
(``millsim.control.cache``).
"""

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import cached_property, lru_cache
from types import MappingProxyType

import numpy as np

from millsim.control.cache import cached, content_key
from millsim.control.pid import PID_SCHEMES, tune_pid
from millsim.errors import SynthesisError, shown
from millsim.physics.linearize import LinearModel

# the weights under eq (24); H has 9 rows (the paper prints 8, see paper-notes)
PAPER_C = np.vstack([np.diag([0.1, 0.2, 0.1, 0.1, 0.2, 5.0, 5.0]), np.zeros((2, 7))])
PAPER_H = np.vstack([np.zeros((7, 2)), 5.0 * np.eye(2)])


@dataclass(frozen=True)
class ControllerOptions:
    """Design options: the H-infinity weights of z = C x + H u (eq 19), the ISMC rho, epsilon (eq 26), and
    the mixed H2/H-infinity design's performance weights, H-infinity bound and pole band.

    The ``h2_weight_*`` fields weight the deviations of ``z2`` (:mod:`millsim.control.h2hinf`) in the
    reciprocal of their paper unit (1/(deg*s), 1/deg, 1/(MPa*s), 1/MPa; the inputs in 1/(kN*m) and
    1/(cm/s)). ``gamma_max_factor`` bounds ``||T_zw||_inf`` on the paper's z by that multiple of gamma*;
    ``pole_band_per_s`` is the band of closed-loop real parts in 1/s.

    The defaults were chosen by measurement (``benchmarks/mixed_designs.py``). 2.4 gamma* = 16.97 puts the
    certified bound below the tuned PID's norm (17.7-26.3) at every shipped looper where the PID can be
    tuned. The -300 1/s edge keeps the paper looper's sampled loop stable with up to three periods of
    delay; poles near -900 1/s are unstable with one. A p weight of 30 (the corner of the sigma objective
    at 30 rad/s, above the paper's 7-20 rad/s disturbances) did best of 10, 20, 30, 50, 100 at that bound.

    ``plant_gamma_max_factor`` is the plant-wide mixed design's bound (:mod:`millsim.control.plantwide`), a
    multiple of the coupled mill's gamma*, the coupled effort floor at DC: 2.0-2.8 times one looper's without
    the speed cascade (the first stands must carry the mass-flow disturbances of every gap downstream),
    1.6-2.2 with it. The factor trades the coupled norm against the angles, and was chosen inside the window
    where both of issue 14's bars hold (``benchmarks/plant_design.py --scan``): at 1.9 the plant-wide design's
    coupled norm is 77-95 % of the six isolated mixed designs' on the same coupled mill (the four shipped
    schedules, with and without the cascade), and on plantwide-paper no looper's theta rms is above 0.955 of
    the isolated ismc-hinf designs'. At 1.8 the norm has more room (73-90 %) but looper 3's theta rms is 1.026
    of ismc-hinf's; at 2.0 the norm is 97-100 % of the isolated designs' without the cascade.
    """

    C: tuple = tuple(map(tuple, PAPER_C))
    H: tuple = tuple(map(tuple, PAPER_H))
    rho: float = 1.2
    epsilon: float = 0.05
    gamma_tolerance: float = 0.001
    h2_weight_q: float = 1.0
    h2_weight_theta: float = 1.0
    h2_weight_p: float = 30.0
    h2_weight_sigma: float = 1.0
    h2_input_weight: float = 0.01
    gamma_max_factor: float = 2.4
    pole_band_per_s: tuple = (-300.0, -0.5)
    plant_gamma_max_factor: float = 1.9


@dataclass(frozen=True)
class LooperController:
    """A designed looper controller, ready to be packed into the engine.

    ``A`` and ``B`` are the nominal model the sliding surface integrates (eq 25); ``G = B+``.
    """

    name: str
    K: np.ndarray
    sliding: bool
    rho: float
    epsilon: float
    A: np.ndarray
    B: np.ndarray
    gamma: float | None = None
    gamma_opt: float | None = None
    details: dict = field(default_factory=dict)

    @cached_property
    def G(self) -> np.ndarray:
        """B+, computed once (every run and every batch member of a design packs it)."""
        return np.linalg.pinv(self.B)

    def summary(self) -> dict:
        """JSON-ready gains and figures for reports and archive metadata."""
        return {
            "controller": self.name,
            "K": self.K.tolist(),
            "gamma": self.gamma,
            "gamma_opt": self.gamma_opt,
            "rho": self.rho if self.sliding else None,
            "epsilon": self.epsilon if self.sliding else None,
            **self.details,
        }


Designer = Callable[[LinearModel, ControllerOptions], LooperController]


def _pid(scheme: str) -> Designer:
    """A section-4.1 PID scheme tuned on the model (``millsim.control.pid``)."""

    def design(model: LinearModel, options: ControllerOptions) -> LooperController:
        tuning = tune_pid(model.A, model.B, scheme)
        details = {"gains": tuning.gains, "itae": tuning.itae, "robustness": tuning.robustness}
        return LooperController(
            scheme, tuning.K, False, options.rho, options.epsilon, model.A, model.B, details=details
        )

    return design


def _hinf(model: LinearModel, options: ControllerOptions) -> LooperController:
    """H-infinity state feedback by the LMI of Lemma 1 with the weights of the options (``millsim.control.hinf``)."""
    from millsim.control.hinf import synthesize_hinf  # cvxpy takes seconds to import; only a cold design needs it

    C, H = np.array(options.C), np.array(options.H)
    result = synthesize_hinf(model.A, model.B, model.D, C, H, gamma_tolerance=options.gamma_tolerance)
    return LooperController(
        "hinf",
        result.K,
        False,
        options.rho,
        options.epsilon,
        model.A,
        model.B,
        gamma=result.gamma,
        gamma_opt=result.gamma_opt,
    )


def _h2hinf(model: LinearModel, options: ControllerOptions) -> LooperController:
    """Mixed H2/H-infinity state feedback with a pole band (``millsim.control.h2hinf``)."""
    from millsim.control.h2hinf import performance_output, synthesize_h2hinf  # cvxpy, as in _hinf

    weights = performance_weights(options, model.states)
    E, F = performance_output(len(model.states), len(model.inputs), weights, options.h2_input_weight)
    result = synthesize_h2hinf(
        model.A,
        model.B,
        model.D,
        np.array(options.C),
        np.array(options.H),
        E,
        F,
        gamma_max_factor=options.gamma_max_factor,
        pole_band_per_s=options.pole_band_per_s,
    )
    details = {"h2_norm": result.h2_norm, "h2_bound": result.h2_bound, "gamma_max": result.gamma_max}
    return LooperController(
        "h2hinf",
        result.K,
        False,
        options.rho,
        options.epsilon,
        model.A,
        model.B,
        gamma=result.gamma,
        gamma_opt=result.gamma_opt,
        details={**details, "pole_band_per_s": list(result.pole_band_per_s)},
    )


def performance_weights(options: ControllerOptions, states: Sequence[str]) -> dict[int, float]:
    """The mixed design's weights on ``q, theta, p, sigma`` (``h2_weight_*``) by their index in ``states``."""
    return {states.index(s): getattr(options, f"h2_weight_{s}") for s in ("q", "theta", "p", "sigma")}


def _with_sliding(nominal: Designer) -> Designer:
    """``nominal``'s design with the integral sliding-mode term of eqs (25)-(26) added (``u = u0 + u1``)."""

    def design(model: LinearModel, options: ControllerOptions) -> LooperController:
        return replace(nominal(model, options), sliding=True)

    return design


DESIGNERS: Mapping[str, Designer] = MappingProxyType(
    {
        **{scheme: _pid(scheme) for scheme in PID_SCHEMES},
        "hinf": _hinf,
        "ismc-hinf": _with_sliding(_hinf),
        "h2hinf": _h2hinf,
        "ismc-h2hinf": _with_sliding(_h2hinf),
    }
)
# plant-wide designs (millsim.control.plantwide): "plant-NAME" designs every looper's block of family NAME
# together on the coupled mill; the looper designers above each see one looper's isolated model
PLANT_PREFIX = "plant-"
PLANT_WIDE = tuple(PLANT_PREFIX + family for family in ("hinf", "ismc-hinf", "h2hinf", "ismc-h2hinf"))
LOOPER_CONTROLLERS = tuple(DESIGNERS)  # the names one looper's isolated model designs
CONTROLLERS = (*LOOPER_CONTROLLERS, *PLANT_WIDE)
# the designs with the integral sliding-mode term, the only ones rho and epsilon act in
SLIDING_CONTROLLERS = frozenset({"ismc-hinf", "ismc-h2hinf", "plant-ismc-hinf", "plant-ismc-h2hinf"})


def is_plant_wide(name: str) -> bool:
    return name in PLANT_WIDE


def check_controller_name(name: str) -> str:
    if name not in CONTROLLERS:
        raise SynthesisError(f"controller: unknown name {shown(name)}; expected one of {', '.join(CONTROLLERS)}")
    return name


def design_controller(
    name: str, model: LinearModel, options: ControllerOptions = ControllerOptions()
) -> LooperController:
    """Design controller ``name`` for the 7-state looper model (cached by content hash)."""
    check_controller_name(name)
    if name in PLANT_WIDE:
        raise SynthesisError(
            f"controller: '{name}' is a plant-wide design of every looper together, not of one looper's model "
            "(millsim.runner.design_loopers designs it for a mill)"
        )
    text = f"{name}|{options_text(options)}"
    key = content_key(text, (model.A, model.B, model.D))
    return cached("controller", key, lambda: replace(DESIGNERS[name](model, options), name=name), to_doc, from_doc)


@lru_cache(maxsize=64)
def options_text(options: ControllerOptions) -> str:
    """``options`` as the canonical JSON a design's cache key names them by, made once per value: ``asdict`` copies
    every nested tuple of the weights, a tenth of the time a warm design cache takes to find a design."""
    return json.dumps(asdict(options), sort_keys=True)


def to_doc(c: LooperController) -> dict:
    """A controller as JSON (the design cache, plant-wide designs)."""
    return {
        "name": c.name,
        "K": c.K.tolist(),
        "sliding": c.sliding,
        "rho": c.rho,
        "epsilon": c.epsilon,
        "A": c.A.tolist(),
        "B": c.B.tolist(),
        "gamma": c.gamma,
        "gamma_opt": c.gamma_opt,
        "details": c.details,
    }


def from_doc(doc: dict) -> LooperController:
    return LooperController(
        doc["name"],
        np.array(doc["K"]),
        doc["sliding"],
        doc["rho"],
        doc["epsilon"],
        np.array(doc["A"]),
        np.array(doc["B"]),
        doc["gamma"],
        doc["gamma_opt"],
        doc["details"],
    )
