"""Field types of every input model (schedules, scenarios, setpoints, run requests): the one input contract.

Numbers are strict (``true`` and ``"21.0"`` are not numbers; an integer is a number), finite, and within a
range a mill engineer recognises, so a document that passes cannot ask for a 1e-300 m/s strip or a 1e300 mm
width. The ranges live in the pydantic fields, so the OpenAPI schema states them and a schema-valid request
is one the models accept. Names are short and plain (they appear in keys, file metadata and messages).

>>> from pydantic import TypeAdapter
>>> speed = TypeAdapter(Annotated[float, bounds(0.1, 30.0)])
>>> speed.validate_python(7.5)
7.5
>>> speed.validate_python(True)
Traceback (most recent call last):
...
pydantic_core._pydantic_core.ValidationError: 1 validation error for constrained-float
  Input should be a valid number [type=float_type, input_value=True, input_type=bool]
...
"""

from typing import Annotated, Any

from pydantic import Field, StrictBool, Tag

MAX_STANDS = 12  # the longest finishing trains have 7 stands; some plate and Steckel lines more
MAX_LOOPER = MAX_STANDS - 1
MAX_SEED = 2**32 - 1  # numpy's SeedSequence entropy word
MAX_TIME_S = 86_400.0  # a day of simulated time: longer runs are coils of their own
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$"


def bounds(low: float, high: float, description: str | None = None, *, above: bool = False, below: bool = False) -> Any:
    """A strict finite number in [low, high] (``above``/``below``: that end open), for ``Annotated[float, ...]``."""
    return Field(
        strict=True,
        allow_inf_nan=False,
        description=description,
        gt=low if above else None,
        ge=None if above else low,
        lt=high if below else None,
        le=None if below else high,
    )


def whole(low: int, high: int, description: str | None = None) -> Any:
    """A strict integer in [low, high] (no bool, no float, no numeric string), for ``Annotated[int, ...]``."""
    return Field(strict=True, ge=low, le=high, description=description)


def plain(max_length: int = 64) -> Any:
    """A plain name: letters, digits, ``_ . -``, starting with a letter or digit, for ``Annotated[str, ...]``."""
    return Field(strict=True, min_length=1, max_length=max_length, pattern=NAME_PATTERN)


def union_tag(label: str) -> Tag:
    """The tag of one member of a discriminated union; ``millsim.validation`` leaves it out of locations."""
    return Tag(f"<{label}>")


Name = Annotated[str, plain(64)]
Text = Annotated[str, Field(strict=True, max_length=4000)]
Bool = StrictBool
LooperNumber = Annotated[int, whole(1, MAX_LOOPER, "looper number, 1 = between F1 and F2")]
# JSON object keys are text: a looper number as a key is "4" in JSON and 4 in YAML
LooperKey = Annotated[int, Field(ge=1, le=MAX_LOOPER)]
Seed = Annotated[int, whole(0, MAX_SEED, "noise seed")]
TimeS = Annotated[float, bounds(0.0, MAX_TIME_S, "simulated time, s")]
DurationS = Annotated[float, bounds(0.0, MAX_TIME_S, "s", above=True)]
AngleDeg = Annotated[float, bounds(0.0, 90.0, "looper angle, deg")]
TensionMpa = Annotated[float, bounds(0.0, 100.0, "strip tension, MPa", above=True)]
ControllerText = Annotated[str, Field(strict=True, min_length=1, max_length=32)]
