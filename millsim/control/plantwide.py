"""Plant-wide designs: the looper controllers of a mill synthesised together on the coupled model.

Each looper still runs its own controller on its own seven states, as an isolated design does, so ``K`` is
block-diagonal, but the blocks come from one LMI problem on the coupled model
(:mod:`millsim.control.coupled`), so the closed loop of the whole mill, coupling included, meets the bound
the LMIs certify. The Lyapunov variable is block-diagonal, one 7x7 block per looper and one for the master
stand's speed, and ``W = K X`` has ``K``'s pattern (:mod:`millsim.control.structure`): convex, and ``K`` is
exactly zero off its blocks. ``plant-NAME`` is the plant-wide design of family ``NAME``:

- ``hinf`` (``plant-hinf``, ``plant-ismc-hinf``): Lemma 1 on the coupled plant with the paper's ``z`` of
  every looper stacked; ``min rho``, then the smallest gain bound within ``(1 + delta)^2 rho*``, as for one
  looper, but with the closed-loop poles in ``pole_band_per_s`` in both solves. Without the band, a
  block-diagonal ``X`` reaches the coupled ``gamma*`` only with speed loops near -9e4 1/s (medium), which
  no sampled loop survives: near the optimum, decentralised feedback decouples the loopers by sheer gain.
- ``h2hinf`` (``plant-h2hinf``, ``plant-ismc-h2hinf``): the mixed design of :mod:`millsim.control.h2hinf` on
  the coupled plant, with ``||T_zw||_inf <= plant_gamma_max_factor * gamma*``, ``gamma*`` the infimum of
  Lemma 1 over block-diagonal feedbacks of the coupled plant (the coupled effort floor at DC).

The design depends on the mill, the criterion and the options only; a looper under ``plant-NAME`` gets its
block of it, and a sliding (``ismc-``) looper's surface integrates its own block's nominal model, as an isolated
design's does. What is certified is the mill with every looper under the design.
"""

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from millsim.control.base import (
    PLANT_PREFIX,
    ControllerOptions,
    LooperController,
    is_plant_wide,
    options_text,
    performance_weights,
)
from millsim.control.cache import cached, content_key
from millsim.control.coupled import LOOPER_STATES, CoupledModel
from millsim.control.norms import hinf_norm
from millsim.errors import SynthesisError
from millsim.units import PAPER_STATE_NAMES

SLIDING_PREFIX = "ismc-"
_DEFAULTS = ControllerOptions()  # frozen, so one shared default is safe


@dataclass(frozen=True)
class PlantSynthesis:
    """One plant-wide synthesis: the coupled gain and what was measured on its closed loop.

    Attributes
    ----------
    criterion : str
        ``"hinf"`` or ``"h2hinf"``.
    K : numpy.ndarray
        The coupled gain (2m, n); exactly zero off the looper blocks.
    gamma : float
        ``||T_zw||_inf`` of the coupled closed loop on the paper's ``z`` of every looper
        (:func:`millsim.control.norms.hinf_norm`).
    gamma_opt : float
        The infimum of Lemma 1 over block-diagonal feedbacks of the coupled plant (for ``hinf`` with the poles
        inside the band).
    synthesis_s : float
        Wall time of the synthesis, in s (a cached design keeps the time it took when it was made).
    details : dict
        The mixed design's ``h2_norm``, ``h2_bound`` and ``gamma_max``, and the pole band.
    """

    criterion: str
    K: np.ndarray
    gamma: float
    gamma_opt: float
    synthesis_s: float
    details: dict = field(default_factory=dict)


def design_plant(coupled: CoupledModel, criterion: str, options: ControllerOptions = _DEFAULTS) -> PlantSynthesis:
    """The plant-wide design of ``criterion`` (``"hinf"`` or ``"h2hinf"``) for every looper of the coupled model,
    cached by content (the model and the options)."""
    if criterion not in _CRITERIA:
        raise SynthesisError(
            f"plant-wide design: unknown criterion '{criterion}'; expected one of {', '.join(_CRITERIA)}"
        )
    text = f"plant|{criterion}|{options_text(options)}"
    model = coupled.model
    key = content_key(text, (model.A, model.B, model.D))
    return cached("plant", key, lambda: _synthesize(coupled, criterion, options), _to_doc, _from_doc)


def plant_controllers(
    coupled: CoupledModel, names: Sequence[str], options: ControllerOptions = _DEFAULTS
) -> dict[int, LooperController]:
    """The controllers of the loopers whose name in ``names`` (one per looper, block order) is plant-wide, by
    looper index: each its block of the plant-wide design of every looper.

    The design certifies the mill with every looper under it; a looper left under another controller makes a
    loop it did not certify (a controller switch of one looper goes through such loops)."""
    criterion = criterion_of(names)
    if criterion is None:
        return {}
    synthesis = design_plant(coupled, criterion, options)
    return {
        j: _block_controller(coupled, j, name, synthesis, options)
        for j, name in enumerate(names)
        if is_plant_wide(name)
    }


def criterion_of(names: Sequence[str]) -> str | None:
    """The one criterion of the plant-wide names among ``names`` (None if there are none)."""
    criteria = {name.removeprefix(PLANT_PREFIX).removeprefix(SLIDING_PREFIX) for name in names if is_plant_wide(name)}
    if len(criteria) > 1:
        plant = sorted({name for name in names if is_plant_wide(name)})
        raise SynthesisError(
            f"controllers: plant-wide designs of different criteria ({', '.join(plant)}) in one mill; "
            "the loopers designed together share one criterion"
        )
    return criteria.pop() if criteria else None


def coupled_gamma(coupled: CoupledModel, K: np.ndarray, options: ControllerOptions = _DEFAULTS) -> float:
    """``||T_zw||_inf`` of the coupled closed loop under ``K`` on the paper's ``z`` of every looper."""
    C, H = coupled.weights(np.array(options.C), np.array(options.H))
    m = coupled.model
    return hinf_norm(m.A + m.B @ K, m.D, C + H @ K)


def _synthesize(coupled: CoupledModel, criterion: str, options: ControllerOptions) -> PlantSynthesis:
    t0 = time.perf_counter()
    m = coupled.model
    C, H = coupled.weights(np.array(options.C), np.array(options.H))
    K, gamma, gamma_opt, details = _CRITERIA[criterion]((m.A, m.B, m.D, C, H), _structure(coupled), coupled, options)
    return PlantSynthesis(criterion, K, gamma, gamma_opt, time.perf_counter() - t0, details)


def _structure(coupled: CoupledModel):
    """Each looper's seven states a block driving its own two commands; the master stand's speed a block that
    drives nothing."""
    from millsim.control.structure import BlockStructure  # cvxpy: only a cold design imports it

    n = coupled.model.A.shape[0]
    states = tuple(tuple(coupled.states_of(j)) for j in range(coupled.n_loopers)) + ((n - 1,),)
    inputs = tuple(tuple(coupled.inputs_of(j)) for j in range(coupled.n_loopers)) + ((),)
    return BlockStructure(n, coupled.model.B.shape[1], states, inputs)


def _hinf(plant, structure, coupled, options):
    from millsim.control.hinf import synthesize_hinf  # cvxpy, as in millsim.control.base

    result = synthesize_hinf(
        *plant, gamma_tolerance=options.gamma_tolerance, structure=structure, pole_band_per_s=options.pole_band_per_s
    )
    return result.K, result.gamma, result.gamma_opt, {"pole_band_per_s": list(options.pole_band_per_s)}


def _h2hinf(plant, structure, coupled, options):
    from millsim.control.h2hinf import performance_output, synthesize_h2hinf  # cvxpy, as above

    block = performance_weights(options, list(PAPER_STATE_NAMES))
    weights = {LOOPER_STATES * j + i: w for j in range(coupled.n_loopers) for i, w in block.items()}
    n, m = coupled.model.B.shape
    E, F = performance_output(n, m, weights, options.h2_input_weight)
    result = synthesize_h2hinf(
        *plant,
        E,
        F,
        gamma_max_factor=options.plant_gamma_max_factor,
        pole_band_per_s=options.pole_band_per_s,
        structure=structure,
    )
    details = {"h2_norm": result.h2_norm, "h2_bound": result.h2_bound, "gamma_max": result.gamma_max}
    return result.K, result.gamma, result.gamma_opt, {**details, "pole_band_per_s": list(result.pole_band_per_s)}


_CRITERIA = {"hinf": _hinf, "h2hinf": _h2hinf}


def _block_controller(
    coupled: CoupledModel, j: int, name: str, synthesis: PlantSynthesis, options: ControllerOptions
) -> LooperController:
    """Looper ``j``'s block of the plant-wide gain, with its own block's nominal model for the sliding surface."""
    block = coupled.looper_block(j)
    return LooperController(
        name,
        synthesis.K[np.ix_(coupled.inputs_of(j), coupled.states_of(j))],
        name.removeprefix(PLANT_PREFIX).startswith(SLIDING_PREFIX),
        options.rho,
        options.epsilon,
        block.A,
        block.B,
        gamma=synthesis.gamma,
        gamma_opt=synthesis.gamma_opt,
        details={"design": "plant-wide", "gamma_of": "the coupled mill", "speed_cascade": coupled.speed_cascade},
    )


def _to_doc(s: PlantSynthesis) -> dict:
    return {**asdict(s), "K": s.K.tolist()}


def _from_doc(doc: dict) -> PlantSynthesis:
    return PlantSynthesis(
        doc["criterion"], np.array(doc["K"]), doc["gamma"], doc["gamma_opt"], doc["synthesis_s"], doc["details"]
    )
