"""The wire format of the bus and the archive: compact JSON objects of plain values.

Strict JSON only: NaN and infinities are refused on both sides, because Foxglove, browsers and
most JSON parsers reject them, and a NaN setpoint must never reach a controller.

Examples
--------
>>> encode({"t": 0.5, "u0": [1.0, 2.0]})
b'{"t":0.5,"u0":[1.0,2.0]}'
>>> decode(b'{"theta_deg": 20.0}')
{'theta_deg': 20.0}
"""

from __future__ import annotations

import json
import math
from typing import Any

import orjson

from millsim.documents import parse_json
from millsim.errors import SetpointError
from millsim.setpoint import parse_setpoint


def _plain(value: Any) -> Any:
    # numpy scalars and arrays both have tolist(); duck typing keeps numpy out of this module.
    tolist = getattr(value, "tolist", None)
    if callable(tolist):
        return tolist()
    raise TypeError(f"value {value!r} of type {type(value).__name__} is not JSON-serialisable")


_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False, ensure_ascii=False, default=_plain)
_FAST_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def _find_non_finite(obj: Any, path: str) -> str | None:
    """Return the path of the first NaN/inf in `obj`, or None."""
    obj = _plain(obj) if hasattr(obj, "tolist") else obj
    if isinstance(obj, float) and not math.isfinite(obj):
        return path
    if isinstance(obj, dict):
        items = ((f"{path}.{k}" if path else str(k), v) for k, v in obj.items())
    elif isinstance(obj, (list, tuple)):
        items = ((f"{path}[{i}]", v) for i, v in enumerate(obj))
    else:
        return None
    for sub_path, value in items:
        found = _find_non_finite(value, sub_path)
        if found is not None:
            return found
    return None


def encode(obj: dict[str, Any]) -> bytes:
    """Encode a dict as compact UTF-8 JSON.

    Raises
    ------
    ValueError
        If a value is NaN or infinite (the message names the field), or not serialisable.
    """
    # orjson is ten times faster than json (telemetry runs 13 000 messages a second) but writes NaN
    # as null: any null, which None also gives, sends the message through the strict encoder.
    try:
        fast = orjson.dumps(obj, default=_plain, option=_FAST_OPTIONS)
    except (TypeError, orjson.JSONEncodeError):
        fast = None
    if fast is not None and b"null" not in fast:
        return fast
    try:
        return _ENCODER.encode(obj).encode("utf-8")
    except ValueError as exc:
        field = _find_non_finite(obj, "")
        if field is None:
            raise ValueError(f"cannot encode as JSON: {exc}") from None
        raise ValueError(f"field {field!r} is not finite; JSON carries finite numbers only") from None
    except TypeError as exc:
        raise ValueError(f"cannot encode as JSON: {exc}") from None


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number")


def decode(payload: bytes | bytearray | memoryview | str) -> dict[str, Any]:
    """Decode one JSON object.

    Raises
    ------
    ValueError
        One line naming the problem: not UTF-8, not JSON, NaN/Infinity, or not an object.
    """
    try:
        text = payload if isinstance(payload, str) else bytes(payload).decode("utf-8")
        obj = json.loads(text, parse_constant=_refuse_constant)
    except UnicodeDecodeError as exc:
        raise ValueError(f"payload is not UTF-8: {exc.reason} at byte {exc.start}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"payload is not JSON: {exc.msg} at char {exc.pos}") from None
    if not isinstance(obj, dict):
        raise ValueError(f"payload is a JSON {type(obj).__name__}, expected an object")
    return obj


def decode_setpoint(payload: bytes | bytearray | memoryview | str) -> dict[str, float]:
    """Decode a looper setpoint ``{"theta_deg": ..., "sigma_mpa": ...}`` (either or both).

    The document is read by ``millsim.documents.parse_json`` and checked by ``millsim.setpoint.parse_setpoint``,
    as a REST setpoint is; the looper's own ranges belong to the live mill.

    Raises
    ------
    SetpointError
        One line naming the field: not JSON, an unknown field, no field, a non-number, out of range.
    """
    data = payload if isinstance(payload, str) else bytes(payload)
    request = parse_setpoint(parse_json(data, "payload", SetpointError))
    return request.model_dump(exclude_none=True)
