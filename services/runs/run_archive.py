"""The MCAP archive of one batch run: every variant (controller set x seed) side by side under its own mill
name, its events, its controllers' gains, and the run's metadata."""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from millsim.errors import ScenarioError
from millsim.params import MillParams
from millsim.physics.trim import trim_mill
from millsim.runner import build_mill, design_loopers, scenario_options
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
    "coil-change": "schedule_loaded",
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


@dataclass(frozen=True)
class _Coil:
    """One coil of a run: the mill it rolls and the first control period it rolls from."""

    first_k: int
    params: MillParams


def archive_controllers(writer: ArchiveWriter, spec: RunSpec, controller_set: ControllerSet) -> None:
    """Gains and gamma of every looper's controller under this set (``LooperController.summary()``): the first
    coil's as ``millsim.controllers.<set>``, each coil change's as ``millsim.controllers.<set>.<schedule>``."""
    coils = {"": spec.schedule} | {f".{ref}": schedule for ref, schedule in spec.coil_schedules.items()}
    for suffix, schedule in coils.items():
        p = build_mill(spec.scenario, schedule)
        options = scenario_options(spec.scenario)  # as run_scenario designs, so these are its designs, from the cache
        controllers = design_loopers(p, controller_set, options, spec.scenario.speed_cascade)
        writer.add_metadata(
            f"millsim.controllers.{controller_set.label}{suffix}",
            {f"looper{n}": json.dumps(c.summary()) for n, c in zip(p.looper_numbers, controllers)},
        )


def archive_result(
    writer: ArchiveWriter, spec: RunSpec, controller_set: ControllerSet, seed: int, result: SimResult
) -> None:
    """One variant's telemetry at ``archive_rate_hz``, each coil's samples with its own mill, then its events and
    how it ended."""
    scenario = spec.scenario
    mill = variant_mill(spec.mill, controller_set.label, seed)
    writer.write(
        keys.events(mill),
        "event",
        0,
        {
            "t": 0.0,
            "kind": "schedule_loaded",
            "detail": spec.schedule.name,
            "controller_set": controller_set.label,
            "seed": seed,
        },
    )
    rows = np.arange(0, result.t_s.size, archive_stride(scenario, spec.archive_rate_hz))
    k = np.rint(result.t_s[rows] / scenario.control_period_s).astype(np.int64)
    coils = _coils_rolled(spec, result)
    seq: dict[str, int] = {}  # one count per key across the coils, as on the bus
    for coil, end_k in zip(coils, [c.first_k for c in coils[1:]] + [None]):
        in_coil = (k >= coil.first_k) if end_k is None else (k >= coil.first_k) & (k < end_k)
        tkeys = TelemetryKeys(mill, coil.params.looper_numbers, stand_numbers(coil.params), seq)
        names = [controller_set.for_looper(n) for n in coil.params.looper_numbers]
        _archive_samples(writer, spec, seed, result, coil.params, rows[in_coil], k[in_coil], tkeys, names)
    _archive_events(writer, keys.events(mill), result)
    writer.add_metadata(
        f"millsim.events.{controller_set.label}.seed{seed}",
        {"events": json.dumps(result.events), "status": result.status, "message": result.message},
    )


def _coils_rolled(spec: RunSpec, result: SimResult) -> list[_Coil]:
    """The scenario's mill from period 0, then the mill of each coil change from the period it took effect."""
    coils = [_Coil(0, build_mill(spec.scenario, spec.schedule))]
    for event in result.events:
        if event["kind"] == "coil-change":
            first_k = round(event["t_s"] / spec.scenario.control_period_s)
            coils.append(_Coil(first_k, build_mill(spec.scenario, spec.coil_schedules[event["schedule"]])))
    return coils


def _archive_samples(
    writer: ArchiveWriter,
    spec: RunSpec,
    seed: int,
    result: SimResult,
    p: MillParams,
    rows: np.ndarray,
    k: np.ndarray,
    tkeys: TelemetryKeys,
    controllers: list[str],
) -> None:
    """Rows ``rows`` (periods ``k``) of one coil, with the gauge and resistance disturbances its run had."""
    scenario = spec.scenario
    table = DisturbanceTable(scenario, p, trim_mill(p), seed)  # the table run_scenario drew for this coil
    lay = table.layout
    for start in range(0, rows.size, ARCHIVE_CHUNK):
        chunk, k_chunk = rows[start : start + ARCHIVE_CHUNK], k[start : start + ARCHIVE_CHUNK]
        dist = table.block(int(k_chunk[0]), int(k_chunk[-1]) + 1)[k_chunk - k_chunk[0]]
        samples = MillSamples.from_result(
            result, p, chunk, k_chunk, scenario.control_period_s, dist[:, lay.delta_h], dist[:, lay.delta_k]
        )
        names = _controllers_at(result, controllers, k_chunk, scenario.control_period_s)
        for message in telemetry_messages(samples, names, tkeys):
            writer.write(message.key, message.kind, message.log_time_ns, message.payload)


def _archive_events(writer: ArchiveWriter, events_key: str, result: SimResult) -> None:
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


def _controllers_at(result: SimResult, initial: list[str], k: np.ndarray, period_s: float) -> list[str]:
    """Controller names for a chunk; a scenario switching controllers mid-run names the chunk's end state, and
    a coil change starts again from the controller set's own."""
    names = list(initial)
    t_end = float(k[-1]) * period_s
    for event in result.events:
        if event["t_s"] > t_end:
            break
        if event["kind"] == "coil-change":
            names = list(initial)
        elif event["kind"] == "controller":
            names[event["looper"] - result.looper_numbers[0]] = event["controller"]
    return names


def archive_stride(scenario, archive_rate_hz: float) -> int:
    """Recorded samples per archived sample; refuses a rate the recording cannot give exactly."""
    record_period_s = scenario.control_period_s * scenario.record_every
    product = archive_rate_hz * record_period_s
    stride = 1.0 / product if math.isfinite(product) and product > 0.0 else math.inf
    whole = round(stride) if math.isfinite(stride) else 0
    if whole < 1 or abs(stride - whole) > 1e-6 * stride:
        raise ScenarioError(
            f"archive_rate_hz={archive_rate_hz:g} must be {1 / record_period_s:g} Hz (the scenario's "
            "recording rate) divided by a whole number"
        )
    return whole
