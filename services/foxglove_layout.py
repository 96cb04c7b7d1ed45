"""The Foxglove layout shipped as ``docs/foxglove-layout.json``: the six loopers' angle and tension against their
references, the stands' roll speeds and the events, on the topics of the archives and of Foxglove live, so the
same layout reads a live mill and its MCAP files. Plots run on log time (simulated time in an archive, the
wall clock live).

    python -m services.foxglove_layout > docs/foxglove-layout.json

>>> paths = [s["value"] for c in layout()["configById"].values() for s in c.get("paths", [])]
>>> '"millsim/hsm/looper/4/telemetry".sigma_mpa' in paths
True
"""

import json
import sys
from typing import Any

from services.bus import keys

LOOPERS = range(1, 7)
STANDS = range(1, 8)
COLORS = ("#4e98e2", "#f5774d", "#61cbff", "#b1dc85", "#f7df71", "#c49cff", "#ff8fb6")


def message_path(topic: str, field: str) -> str:
    """A Foxglove message path; the topic is quoted because it has no leading slash."""
    return f"{json.dumps(topic)}.{field}"


def _plot(title: str, series: list[tuple[str, str, str]]) -> dict[str, Any]:
    return {
        "title": title,
        "paths": [
            {"value": message_path(topic, field), "enabled": True, "timestampMethod": "receiveTime", "label": label}
            for topic, field, label in series
        ],
        "showLegend": True,
        "legendDisplay": "floating",
        "isSynced": True,
        "xAxisVal": "timestamp",
        "followingViewWidth": 20,
    }


def _split(ids: list, direction: str) -> Any:
    """A mosaic tree of equal panes."""
    if len(ids) == 1:
        return ids[0]
    half = len(ids) // 2
    return {
        "direction": direction,
        "first": _split(ids[:half], direction),
        "second": _split(ids[half:], direction),
        "splitPercentage": 100 * half / len(ids),
    }


def layout(mill: str = keys.DEFAULT_MILL) -> dict[str, Any]:
    configs: dict[str, Any] = {}
    for quantity, field, unit in (("theta", "theta_deg", "deg"), ("sigma", "sigma_mpa", "MPa")):
        for n in LOOPERS:
            topic = keys.looper_telemetry(n, mill)
            configs[f"Plot!{quantity}{n}"] = _plot(
                f"looper {n} {quantity} ({unit})",
                [(topic, field, field), (topic, field.replace("_", "_ref_", 1), "reference")],
            )
    configs["Plot!stands"] = _plot(
        "stand roll speed (m/s)", [(keys.stand_telemetry(n, mill), "speed_m_s", f"F{n}") for n in STANDS]
    )
    for i, series in enumerate(configs["Plot!stands"]["paths"]):
        series["color"] = COLORS[i % len(COLORS)]
    configs["RawMessages!events"] = {"topicPath": json.dumps(keys.events(mill)), "diffEnabled": False}
    rows = [
        _split([f"Plot!theta{n}" for n in LOOPERS], "row"),
        _split([f"Plot!sigma{n}" for n in LOOPERS], "row"),
        {"direction": "row", "first": "Plot!stands", "second": "RawMessages!events", "splitPercentage": 65},
    ]
    return {
        "configById": configs,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {
            "direction": "column",
            "first": rows[0],
            "second": _split(rows[1:], "column"),
            "splitPercentage": 34,
        },
    }


def main() -> None:
    json.dump(layout(), sys.stdout, indent=2, ensure_ascii=False)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
