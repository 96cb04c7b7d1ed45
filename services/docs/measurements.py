"""Benchmark figures as recorded files: ``docs/measurements/<name>.json``, written by a benchmark's ``--record``.

The README's benchmark tables are rendered from these files by ``make docs``, so every figure there is one
a benchmark printed, with the machine, the command and the time that produced it. Rerunning the benchmark
with ``--record`` and then ``make docs`` moves the README; nothing else does.
"""

import json
import os
import platform
import sys
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

from services.docs.regions import DocsError

MEASUREMENTS = Path("docs") / "measurements"
_VERSIONS = ("numpy", "numba", "scipy", "cvxpy", "clarabel", "eclipse-zenoh")


def machine() -> dict:
    """The CPU, its count, how busy it was (the 1-minute load average when the figures were taken) and the
    versions that move the figures."""
    model = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            model = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    versions = {}
    for package in _VERSIONS:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            continue
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {"cpu": model, "nproc": os.cpu_count(), "load_1min": load, "python": platform.python_version(), **versions}


def write_measurement(root: Path, name: str, figures: dict) -> Path:
    """Record a benchmark's figures with the machine, the command line and the time."""
    path = root / MEASUREMENTS / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {
        "benchmark": name,
        "measured_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "command": " ".join(["benchmarks/" + Path(sys.argv[0]).name, *sys.argv[1:]]),
        "machine": machine(),
        "figures": figures,
    }
    path.write_text(json.dumps(doc, indent=1) + "\n")
    return path


def read_measurement(root: Path, name: str) -> dict:
    path = root / MEASUREMENTS / f"{name}.json"
    try:
        return json.loads(path.read_text())
    except OSError:
        raise DocsError(f"{path}: no recorded measurement (run the benchmark with --record)") from None
    except ValueError as exc:
        raise DocsError(f"{path}: not JSON: {exc}") from None


def provenance(doc: dict) -> str:
    """One line saying when, where and by which command a measurement was taken."""
    m = doc["machine"]
    versions = ", ".join(f"{k} {v}" for k, v in m.items() if k not in ("cpu", "nproc", "load_1min"))
    load = "" if m.get("load_1min") is None else f", load average {m['load_1min']:.1f} at the end"
    return f"Measured {doc['measured_utc']} on {m['nproc']} × {m['cpu']}{load} ({versions}) by `{doc['command']}`."
