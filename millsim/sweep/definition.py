"""Sweep definitions (``schedules/sweeps/*.yaml``, ``millsim sweep``, ``POST /sweeps``): the one pydantic model.

A definition names its scenario (a file next to it, in ``scenarios/`` beside it, or a shipped scenario), the
variations (``millsim.sweep.spec``), how many members, which controllers (default: the scenario's), the
seed, where the feed-forward comes from, and which KPI ranks the worst members. Every refusal is one line
naming the field, whichever door the definition came by.

>>> parse_sweep({"name": "k", "scenario": "paper-fig5", "vary": ["stands.deformation_resistance_mpa=±20%"],
...              "samples": 0}).samples
Traceback (most recent call last):
...
millsim.errors.ScenarioError: samples: Input should be greater than or equal to 1
"""

from pathlib import Path
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from millsim import fields
from millsim.documents import read_yaml
from millsim.errors import ScenarioError
from millsim.sweep.spec import Variation, parse_variation
from millsim.validation import validate_document

MAX_SAMPLES = 100_000  # members; more is a study of its own, run as several sweeps
Samples = Annotated[int, fields.whole(1, MAX_SAMPLES, "members of the hypercube")]
VariationText = Annotated[str, Field(strict=True, min_length=1, max_length=256)]
RANKED_KPIS = (
    "theta_rms_deg",
    "theta_peak_deg",
    "sigma_rms_mpa",
    "sigma_peak_mpa",
    "torque_effort_rms_knm",
    "speed_effort_rms_cm_s",
)


def _parsable(text: str) -> str:
    parse_variation(text)  # its ValueError says what is wrong
    return text


class SweepDefinition(BaseModel):
    """One robustness sweep: a scenario, the fields it varies and the members it runs under each controller.

    ``feedforward``: ``nominal`` (default) gives every member the feed-forward of the nominal schedule's
    trim, as a set-up model that does not know the perturbed plant would, so the controllers must make up
    the difference; ``member`` gives each its own trim (a set-up model that knows the plant). The worst
    members are those with the largest ``rank_by``, over the loopers.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    name: fields.Name
    description: fields.Text = ""
    scenario: Annotated[str, Field(strict=True, min_length=1, max_length=256)]
    vary: list[Annotated[VariationText, AfterValidator(_parsable)]] = Field(min_length=1, max_length=64)
    samples: Samples
    controllers: list[fields.ControllerText] | None = Field(None, min_length=1, max_length=16)
    seed: fields.Seed = 0
    feedforward: Literal["nominal", "member"] = "nominal"
    rank_by: Literal[RANKED_KPIS] = "sigma_peak_mpa"  # type: ignore[valid-type]

    def variations(self) -> list[Variation]:
        return [parse_variation(text) for text in self.vary]


def parse_sweep(doc) -> SweepDefinition:
    """Validate a sweep document or raise a one-line ScenarioError naming the field."""
    return validate_document(SweepDefinition, doc, "sweep", ScenarioError)


def load_sweep(path: str | Path) -> SweepDefinition:
    return parse_sweep(read_yaml(path, "sweep", ScenarioError))


def is_sweep_document(doc) -> bool:
    """A sweep definition (it varies something) rather than a scenario, for commands that take either."""
    return isinstance(doc, dict) and "vary" in doc
