"""What a run's archive records about itself: package versions, the schedule as YAML, JSON-valued entries.

Shared by the live coils' archives and the batch runs' archives; no mcap here (``writer`` writes them).
"""

from __future__ import annotations

import functools
import json
import platform
from importlib import metadata
from typing import Any

import yaml


@functools.cache  # 10 ms of importlib.metadata, on the telemetry thread at every archive segment otherwise
def package_versions() -> dict[str, str]:
    """Versions of the packages a run's numbers depend on, for archive metadata (do not modify it)."""
    versions = {"python": platform.python_version()}
    for name in ("millsim", "numpy", "scipy", "numba", "cvxpy", "clarabel", "pydantic", "eclipse-zenoh", "mcap"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "absent"
    return versions


def schedule_yaml(document: dict) -> bytes:
    """The schedule document as the ``schedule.yaml`` attachment, in its own key order."""
    return yaml.safe_dump(document, sort_keys=False).encode()


def metadata_text(value: Any) -> str:
    """A value as strict JSON text (MCAP metadata is str -> str); numpy arrays as lists."""
    return json.dumps(value, allow_nan=False, default=lambda o: o.tolist())
