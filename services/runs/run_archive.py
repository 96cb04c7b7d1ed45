"""The MCAP archive of one batch run: every variant (controller set x seed) side by side under its own mill
name, its events, its controllers' gains, and the run's metadata."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from millsim.errors import ScenarioError
from millsim.physics.trim import trim_mill
from millsim.runner import build_mill, design_loopers
from millsim.scenario import ControllerSet
from millsim.schedule import schedule_hash
from millsim.signals import DisturbanceTable
from millsim.sim.result import SimResult
from services.archive.metadata import package_versions, schedule_yaml
from services.archive.writer import ArchiveWriter
from services.bus import keys
from services.runs.spec import RunSpec
from services.telemetry import MillSamples, TelemetryKeys, stand_numbers, telemetry_messages

ARCHIVE_CHUNK = 2000  # result rows turned into messages at a time
# scenario channels are named for what they move; the bus's event kinds are fewer
EVENT_KINDS = {
    "setpoint": "setpoint_changed",
    "controller": "controller_switched",
    "angle-sensor-loss": "fault",
    "tension-meter-bias": "fault",
    "asr-saturation": "fault",
}


def variant_mill(mill: str, label: str, seed: int) -> str:
    """The mill chunk of one variant's topics: ``hsm.ismc-hinf.seed0``, so variants sit side by side."""
    return f"{mill}.{re.sub(r'[^A-Za-z0-9_-]', '_', label)}.seed{seed}"


def open_run_archive(spec: RunSpec, path: Path) -> ArchiveWriter:
    scenario = spec.scenario
    metadata = {
        "kind": "batch-run",
        "run_id": spec.run_id,
        "mill": spec.mill,
        "scenario": scenario.name,
        "scenario_json": json.dumps(scenario.model_dump(mode="json")),
        "schedule": spec.schedule.name,
        "schedule_id": spec.schedule_id,
        "schedule_hash": schedule_hash(spec.schedule),
        "controller_sets": json.dumps([controller_set.label for controller_set in scenario.controller_sets()]),
        "seed": json.dumps(scenario.seeds if scenario.seeds else scenario.seed),
        "archive_rate_hz": repr(spec.archive_rate_hz),
        "versions": json.dumps(package_versions()),
    }
    return ArchiveWriter(
        path,
        metadata=metadata,
        attachments={"schedule.yaml": schedule_yaml(spec.schedule_document)},
        block_when_full=True,
    )


def archive_controllers(writer: ArchiveWriter, spec: RunSpec, controller_set: ControllerSet) -> None:
    """Gains and gamma of every looper's controller under this set (``LooperController.summary()``)."""
    p = build_mill(spec.scenario, spec.schedule)
    controllers = design_loopers(p, controller_set)  # cache hits: run_scenario designed the same ones
    writer.add_metadata(
        f"millsim.controllers.{controller_set.label}",
        {f"looper{n}": json.dumps(c.summary()) for n, c in zip(p.looper_numbers, controllers)},
    )


def archive_result(
    writer: ArchiveWriter, spec: RunSpec, controller_set: ControllerSet, seed: int, result: SimResult
) -> None:
    """One variant's telemetry at ``archive_rate_hz``, its events, and how it ended."""
    scenario = spec.scenario
    p = build_mill(scenario, spec.schedule)
    mill = variant_mill(spec.mill, controller_set.label, seed)
    events_key = keys.events(mill)
    writer.write(
        events_key,
        "event",
        0,
        {"t": 0.0, "kind": "schedule_loaded", "detail": spec.schedule.name, "controller_set": controller_set.label, "seed": seed},
    )
    stride = archive_stride(scenario, spec.archive_rate_hz)
    table = DisturbanceTable(scenario, p, trim_mill(p), seed)
    lay = table.layout
    tkeys = TelemetryKeys(mill, p.looper_numbers, stand_numbers(p))
    controllers = [controller_set.for_looper(n) for n in p.looper_numbers]
    rows_all = np.arange(0, result.t_s.size, stride)
    for start in range(0, rows_all.size, ARCHIVE_CHUNK):
        rows = rows_all[start : start + ARCHIVE_CHUNK]
        k = np.rint(result.t_s[rows] / scenario.control_period_s).astype(np.int64)
        dist = table.block(int(k[0]), int(k[-1]) + 1)[k - k[0]]
        samples = MillSamples.from_result(
            result, p, rows, k, scenario.control_period_s, dist[:, lay.delta_h], dist[:, lay.delta_k]
        )
        for message in telemetry_messages(samples, _controllers_at(result, controllers, k, scenario), tkeys):
            writer.write(message.key, message.kind, message.log_time_ns, message.payload)
    for event in result.events:
        kind = EVENT_KINDS.get(event["kind"])
        if kind is not None:
            detail = ", ".join(f"{k}={v}" for k, v in event.items() if k not in ("kind", "time_s", "t_s"))
            writer.write(
                events_key,
                "event",
                round(event["t_s"] * 1e9),
                {"t": event["t_s"], "kind": kind, "detail": f"{event['kind']}: {detail}"},
            )
    if not result.ok:
        t_end = float(result.t_s[-1]) if result.t_s.size else 0.0
        writer.write(events_key, "event", round(t_end * 1e9), {"t": t_end, "kind": "fault", "detail": result.message})
    writer.add_metadata(
        f"millsim.events.{controller_set.label}.seed{seed}",
        {"events": json.dumps(result.events), "status": result.status, "message": result.message},
    )


def _controllers_at(result, initial: list[str], k: np.ndarray, scenario) -> list[str]:
    """Controller names for a chunk; a scenario switching controllers mid-run names the chunk's end state."""
    names = list(initial)
    t_end = float(k[-1]) * scenario.control_period_s
    for event in result.events:
        if event["kind"] == "controller" and event["t_s"] <= t_end:
            names[event["looper"] - result.looper_numbers[0]] = event["controller"]
    return names


def archive_stride(scenario, archive_rate_hz: float) -> int:
    """Recorded samples per archived sample; refuses a rate the recording cannot give exactly."""
    record_period_s = scenario.control_period_s * scenario.record_every
    stride = 1.0 / (archive_rate_hz * record_period_s)
    whole = round(stride)
    if whole < 1 or abs(stride - whole) > 1e-6 * stride:
        raise ScenarioError(
            f"archive_rate_hz={archive_rate_hz:g} must be {1 / record_period_s:g} Hz (the scenario's "
            "recording rate) divided by a whole number"
        )
    return whole
