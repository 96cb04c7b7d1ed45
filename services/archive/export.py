"""One CSV per channel of an archive (``millsim archive export``): columns ``log_time_s`` then the fields."""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any

from services.archive.reader import iter_messages


def flatten(payload: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested JSON into columns: lists as ``u0_0, u0_1``, objects as ``a_b``.

    >>> flatten({"t": 1.0, "u0": [0.5, 0.25], "x": {"y": 2}})
    {'t': 1.0, 'u0_0': 0.5, 'u0_1': 0.25, 'x_y': 2}
    """
    columns: dict[str, Any] = {}
    for name, value in payload.items():
        _flatten_value(f"{prefix}{name}", value, columns)
    return columns


def _flatten_value(name: str, value: Any, columns: dict[str, Any]) -> None:
    if isinstance(value, dict):
        columns.update(flatten(value, prefix=f"{name}_"))
    elif isinstance(value, list):
        for i, element in enumerate(value):
            _flatten_value(f"{name}_{i}", element, columns)
    else:
        columns[name] = value


def csv_name(topic: str) -> str:
    """File name of a topic's CSV: ``millsim/hsm/looper/4/telemetry`` -> ``millsim_hsm_looper_4_telemetry.csv``."""
    return topic.strip("/").replace("/", "_") + ".csv"


def export_csv(path: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write one CSV per channel into `out_dir`; columns ``log_time_s`` then the flattened fields.

    Two passes over the archive: the first collects each topic's columns (events may differ
    from one to the next), the second streams the rows, so memory stays flat for long runs.
    """
    columns: dict[str, dict[str, None]] = {}  # ordered set of columns per topic
    for message in iter_messages(path):
        columns.setdefault(message.topic, {}).update(dict.fromkeys(flatten(message.payload)))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {topic: out / csv_name(topic) for topic in columns}
    files = {topic: open(p, "w", newline="", encoding="utf-8") for topic, p in paths.items()}  # noqa: SIM115 - closed below
    try:
        writers = {
            topic: csv.DictWriter(files[topic], fieldnames=["log_time_s", *cols], restval="")
            for topic, cols in columns.items()
        }
        for writer in writers.values():
            writer.writeheader()
        for message in iter_messages(path):
            row = flatten(message.payload)
            row["log_time_s"] = message.log_time_ns / 1e9
            writers[message.topic].writerow(row)
    finally:
        for handle in files.values():
            handle.close()
    return list(paths.values())
