"""The input contract's table: the range of every number a schedule may hold, read from the models."""

from services.docs.markdown import Section, table


def _range_of(prop: dict) -> str | None:
    """``[low, high]`` (a parenthesis for an open end) of a JSON-schema number, or None if it has no bounds."""
    prop = next((p for p in prop.get("anyOf", [prop]) if p.get("type") in ("number", "integer")), prop)
    low = prop.get("minimum", prop.get("exclusiveMinimum"))
    high = prop.get("maximum", prop.get("exclusiveMaximum"))
    if low is None or high is None:
        return None
    left = "(" if "exclusiveMinimum" in prop else "["
    right = ")" if "exclusiveMaximum" in prop else "]"
    return f"{left}{low:g}, {high:g}{right}"


def input_ranges_section() -> Section:
    """The ranges of every number a schedule may hold, read from the models (``millsim.fields``)."""

    def render() -> str:
        from millsim.schedule import Looper, Schedule, Stand, Strip

        rows = []
        for prefix, model in (("", Schedule), ("strip.", Strip), ("stands[].", Stand), ("loopers[].", Looper)):
            for name, prop in model.model_json_schema()["properties"].items():
                bounds = _range_of(prop)
                if bounds is not None:
                    rows.append([f"`{prefix}{name}`", bounds])
        stands = Schedule.model_json_schema()["properties"]["stands"]
        rows.append(["stands (a looper between each two)", f"[{stands['minItems']}, {stands['maxItems']}]"])
        return table(["field", "accepted"], rows)

    return Section("input-ranges", render)
