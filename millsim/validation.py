"""One-line descriptions of pydantic validation errors, shared by schedules, scenarios and the API."""

from typing import Any

from pydantic import ValidationError

_PLAIN = {"missing": "required field is missing", "extra_forbidden": "unknown field"}


def describe_validation_error(exc: ValidationError, doc: Any = None) -> str:
    """``where: why`` for the first error, stands and loopers named as in the mill (``stand F4``, ``looper 3``)."""
    errors = exc.errors()
    err = errors[0]
    msg = _PLAIN.get(err["type"], err["msg"].removeprefix("Value error, "))
    where = _describe_location(list(err["loc"]), doc)
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return (f"{where}: {msg}" if where else msg) + more


def _describe_location(loc: list, doc: Any) -> str:
    if len(loc) >= 2 and loc[0] in ("stands", "loopers") and isinstance(loc[1], int):
        label = f"looper {loc[1] + 1}" if loc[0] == "loopers" else _stand_label(doc, loc[1])
        return " ".join([label, ".".join(str(x) for x in loc[2:])]).strip()
    return ".".join(str(x) for x in loc)


def _stand_label(doc: Any, index: int) -> str:
    try:
        return f"stand {doc['stands'][index]['name']}"
    except (KeyError, IndexError, TypeError):
        return f"stand #{index + 1}"
