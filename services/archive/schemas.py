"""The archive's record names and its JSON Schemas: one per message kind (looper and stand telemetry, events).
The live Foxglove server advertises the same schemas, so one Foxglove layout reads both."""

import json
from typing import Any

from services.bus import keys

LIBRARY = "millsim"
METADATA_NAME = "millsim"
STATS_METADATA_NAME = "millsim.archive"


def _num(description: str) -> dict[str, str]:
    return {"type": "number", "description": description}


def _pair(description: str) -> dict[str, Any]:
    return {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2, "description": description}


def _object_schema(title: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
    }


_SEQ = {"type": "integer", "description": "sample counter of the publisher"}
_T = _num("simulated time, s")

SCHEMAS: dict[str, dict[str, Any]] = {
    "looper_telemetry": _object_schema(
        "millsim.LooperTelemetry",
        {
            "t": _T,
            "theta_deg": _num("looper angle, deg"),
            "omega_deg_s": _num("looper angular speed, deg/s"),
            "sigma_mpa": _num("inter-stand strip tension stress, MPa"),
            "torque_knm": _num("looper motor torque, kN m"),
            "speed_m_s": _num("upstream stand speed, m/s"),
            "theta_ref_deg": _num("angle setpoint, deg"),
            "sigma_ref_mpa": _num("tension setpoint, MPa"),
            "u0": _pair("control input, first part (2 components)"),
            "u1": _pair("control input, second part (2 components)"),
            "s": _pair("sliding variables (2 components)"),
            "controller": {"type": "string", "description": "active controller"},
            "seq": _SEQ,
        },
    ),
    "stand_telemetry": _object_schema(
        "millsim.StandTelemetry",
        {
            "t": _T,
            "speed_m_s": _num("roll peripheral speed, m/s"),
            "speed_ref_m_s": _num("roll speed reference, m/s"),
            "exit_thickness_mm": _num("strip exit thickness, mm"),
            "forward_slip": _num("forward slip, 1"),
            "seq": _SEQ,
        },
    ),
    "event": {
        **_object_schema(
            "millsim.Event",
            {
                "t": _T,
                "kind": {"type": "string", "enum": list(keys.EVENT_KINDS)},
                "detail": {"type": "string"},
            },
        ),
        "additionalProperties": True,
    },
}
KINDS = tuple(SCHEMAS)


def schema_record(kind: str) -> tuple[str, str, bytes]:
    """``(name, encoding, data)`` of the schema of ``kind``, as MCAP and the Foxglove protocol register it."""
    schema = SCHEMAS[kind]
    return schema["title"], "jsonschema", json.dumps(schema).encode()
