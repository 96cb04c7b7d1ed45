"""One-line descriptions of pydantic validation errors, shared by schedules, scenarios and the API.

A value is never echoed whole (``millsim.errors.shown``): a stand name built from YAML aliases once made a
92 MB message.

>>> from pydantic import BaseModel
>>> class M(BaseModel):
...     kind: int
>>> try:
...     M.model_validate({"kind": "x" * 10_000})
... except ValidationError as exc:
...     print(describe_validation_error(exc))
kind: Input should be a valid integer, unable to parse string as an integer
"""

from collections.abc import Mapping
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from millsim.errors import MillsimError, shown

M = TypeVar("M", bound=BaseModel)

_PLAIN = {"missing": "required field is missing", "extra_forbidden": "unknown field"}
MAX_MESSAGE_CHARS = 200


def validate_document(
    model: type[M], doc: Any, what: str, error: type[MillsimError], shape: str = "a mapping at the top level"
) -> M:
    """``doc`` (a dict from YAML or JSON) as ``model``, or ``error`` in one line naming the field."""
    if not isinstance(doc, dict):
        raise error(f"{what}: expected {shape}")
    try:
        return model.model_validate(doc)
    except ValidationError as exc:
        raise error(describe_validation_error(exc)) from None


def describe_validation_error(exc: ValidationError, doc: Any = None) -> str:
    """``where: why`` for the first error, stands and loopers named as in the mill (``stand F4``, ``looper 3``)."""
    errors = exc.errors()
    err = errors[0]
    where = _describe_location(list(err["loc"]), doc)
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    reason = error_reason(err)
    return (f"{where}: {reason}" if where else reason) + more


def error_reason(err: Mapping[str, Any]) -> str:
    """The reason of one pydantic error, with any long input it quotes cut to a short prefix."""
    msg = _PLAIN.get(err["type"], err["msg"].removeprefix("Value error, "))
    value = err.get("input")
    if isinstance(value, str) and len(value) > 24 and value in msg:
        msg = msg.replace(value, shown(value))
    msg = " ".join(msg.split())  # one line, whatever a quoted input held
    return msg if len(msg) <= MAX_MESSAGE_CHARS else msg[:MAX_MESSAGE_CHARS] + "..."


def location_text(loc: list) -> str:
    """A pydantic location as ``a.b.0.c``, each part cut to a short prefix, without union tags
    (``millsim.fields.union_tag``)."""
    parts = [str(x) for x in loc if not (isinstance(x, str) and x.startswith("<") and x.endswith(">"))]
    return ".".join(x if len(x) <= 40 and x.isprintable() else shown(x) for x in parts)


def _describe_location(loc: list, doc: Any) -> str:
    if len(loc) >= 2 and loc[0] in ("stands", "loopers") and isinstance(loc[1], int):
        label = f"looper {loc[1] + 1}" if loc[0] == "loopers" else _stand_label(doc, loc[1])
        return " ".join([label, location_text(loc[2:])]).strip()
    return location_text(loc)


def _stand_label(doc: Any, index: int) -> str:
    try:
        name = doc["stands"][index]["name"]
    except (KeyError, IndexError, TypeError):
        return f"stand #{index + 1}"
    if isinstance(name, str) and 0 < len(name) <= 16 and name.isprintable():
        return f"stand {name}"
    return f"stand #{index + 1}"
