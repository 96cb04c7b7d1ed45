"""Perturbing a schedule's parameters: a Latin hypercube over the dimensions of some variations, and the
schedule each point of it gives.

``perturbed_schedules`` is the one way millsim draws perturbed plants: a sweep's members (``plan``), the batch
engine's test of members on their own plants, and the engine benchmark's batch of perturbed mills.

>>> u = latin_hypercube(4, 2, seed=7)
>>> sorted((u[:, 0] * 4).astype(int).tolist()), sorted((u[:, 1] * 4).astype(int).tolist())
([0, 1, 2, 3], [0, 1, 2, 3])
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from millsim.errors import MillsimError, ScheduleError
from millsim.schedule import Schedule, parse_schedule, stand_resistances_pa
from millsim.sweep.spec import Dimension, parse_variation, resolve
from millsim.units import MPA

HYPERCUBE_STREAM = 1  # the hypercube's random stream of a seed (a sweep draws its noise from another)


def latin_hypercube(samples: int, n_dims: int, seed: int) -> np.ndarray:
    """A Latin hypercube (samples, n_dims) in [0, 1): every dimension's range cut into ``samples`` equal strata,
    one point in each, the strata paired at random; a function of its three arguments only."""
    rng = np.random.default_rng([seed, HYPERCUBE_STREAM])
    u = np.empty((samples, n_dims))
    for d in range(n_dims):
        u[:, d] = (rng.permutation(samples) + rng.random(samples)) / samples
    return u


@dataclass(frozen=True)
class Perturbation:
    """A schedule and the dimensions its fields move along."""

    schedule: Schedule
    dimensions: tuple[Dimension, ...]

    def draws(self, u: np.ndarray) -> np.ndarray:
        """The draws (factors, offsets or values) at points ``u`` (samples, dimensions) of the unit hypercube."""
        return np.column_stack([d.draws(u[:, k]) for k, d in enumerate(self.dimensions)]) if self.dimensions else u

    def schedule_at(self, draws: np.ndarray) -> Schedule:
        """The schedule with its fields moved by ``draws`` (a NaN draw leaves its field as it is), not validated
        again: ``perturbed_schedules`` and a sweep's plan validate the hypercube's corners instead."""
        strip, top = {}, {}
        entries: dict[str, list[dict]] = {
            "stands": [{} for _ in self.schedule.stands],
            "loopers": [{} for _ in self.schedule.loopers],
        }
        for d, x in zip(self.dimensions, draws):
            if np.isnan(x):
                continue
            if d.group == "schedule":
                top[d.field] = _moved(d, getattr(self.schedule, d.field), x)
            elif d.group == "strip":
                strip[d.field] = _moved(d, getattr(self.schedule.strip, d.field), x)
            elif d.group in ("stands", "loopers"):
                for t in d.targets:
                    entries[d.group][t].update(self._entry_change(d, t, x))
        return self.schedule.model_copy(
            update={
                **top,
                "strip": _changed(self.schedule.strip, strip),
                "stands": [_changed(e, u) for e, u in zip(self.schedule.stands, entries["stands"])],
                "loopers": [_changed(e, u) for e, u in zip(self.schedule.loopers, entries["loopers"])],
            }
        )

    def delay_at(self, draws: np.ndarray, default: int) -> int:
        """The computation delay the draws give (``default`` if none of the dimensions is that)."""
        for d, x in zip(self.dimensions, draws):
            if d.field == "control_delay_periods":
                return int(x)
        return default

    def _entry_change(self, d: Dimension, t: int, x: float) -> dict:
        entry = getattr(self.schedule, d.group)[t]
        if d.field == "deformation_resistance_mpa" and entry.temperature_c is not None:
            # K from the flow-stress model at the nominal gauges, now given directly
            return {"temperature_c": None, d.field: _moved(d, float(self._nominal_k_mpa[t]), x)}
        return {d.field: _moved(d, getattr(entry, d.field), x)}

    @cached_property
    def _nominal_k_mpa(self) -> np.ndarray:
        return stand_resistances_pa(self.schedule) / MPA


def _changed(model, update: dict):
    """``model`` with ``update``: the model itself when nothing changes (schedule models are frozen, so members
    can share the entries a sweep does not vary)."""
    return model.model_copy(update=update) if update else model


def _moved(d: Dimension, nominal: float, x: float) -> float:
    return float({"factor": nominal * x, "offset": nominal + x, "value": x}[d.mode])


def perturbed_schedules(schedule: Schedule, vary: list[str], samples: int, seed: int) -> list[Schedule]:
    """``samples`` schedules with the fields of ``vary`` (``FIELD=SPEC``, ``millsim.sweep.spec``) drawn from a
    seeded Latin hypercube, each validated like a schedule file (a one-line ScheduleError if one is not)."""
    perturbation = Perturbation(schedule, tuple(resolve([parse_variation(v) for v in vary], schedule)))
    out = []
    for draws in perturbation.draws(latin_hypercube(samples, len(perturbation.dimensions), seed)):
        try:
            out.append(parse_schedule(perturbation.schedule_at(draws).model_dump()))
        except MillsimError as exc:
            raise ScheduleError(f"vary: {', '.join(vary)} gives an invalid schedule: {exc}") from None
    return out
