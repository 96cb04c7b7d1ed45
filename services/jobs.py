"""Batch runs: a bounded run queue in front of a process pool, faster than real time.

A run is one scenario under each of its controller sets and noise seeds: ``millsim.runner.run_scenario``
per (controller set, seed), in one worker process, which also writes the run's MCAP archive and
computes its KPIs (``compare_controllers``-shaped). The server process only books: every accepted run
is written to ``<archive_dir>/<id>.json`` before it is acknowledged, picked up again after a restart,
and resubmitted if its worker process dies, so no accepted run is lost. When ``max_queued_runs`` runs
wait, ``submit`` refuses with ``QueueFull`` and a retry hint.

Statuses: ``queued`` -> ``running`` (with ``progress`` 0..1) -> ``done`` | ``failed`` | ``cancelled``.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import logging
import math
import os
import re
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from millsim.control.base import check_controller_name
from millsim.errors import MillsimError, ScenarioError
from millsim.kpi import mean_kpis, run_kpis
from millsim.physics.trim import isolated_looper, trim_mill
from millsim.runner import build_mill, check_events, design_looper, design_loopers, run_scenario, seeds_of
from millsim.scenario import load_scenario, parse_scenario
from millsim.schedule import load_schedule, parse_schedule, schedule_hash, to_params
from millsim.signals import DisturbanceTable
from millsim.sim.engine import Simulation
from services.archive.metadata import package_versions, schedule_yaml
from services.archive.reader import archive_info
from services.archive.writer import ArchiveError, ArchiveWriter
from services.bus import keys
from services.procs import SPAWN, ignore_interrupts, spawn_pool
from services.settings import SCENARIOS_DIR, SCHEDULES_DIR
from services.telemetry import MillSamples, TelemetryKeys, stand_numbers, telemetry_messages

_log = logging.getLogger(__name__)

STATUSES = ("queued", "running", "done", "failed", "cancelled")
FINISHED = ("done", "failed", "cancelled")
CANCEL_SLOTS = 8192  # > max_queued_runs + workers, so two live runs never share a cancel flag
MAX_ATTEMPTS = 3  # a run whose worker process dies is resubmitted, up to this many times in all
RUN_ID = re.compile(r"^[0-9a-f]{16}$")
ARCHIVE_CHUNK = 2000  # result rows turned into messages at a time
# scenario channels are named for what they move; the bus's event kinds are fewer
EVENT_KINDS = {
    "setpoint": "setpoint_changed",
    "controller": "controller_switched",
    "angle-sensor-loss": "fault",
    "tension-meter-bias": "fault",
    "asr-saturation": "fault",
}


class QueueFull(MillsimError):
    """The run queue holds ``max_queued_runs`` runs; ``retry_after_s`` says when to try again."""

    def __init__(self, message: str, retry_after_s: int):
        super().__init__(message)
        self.retry_after_s = retry_after_s


class UnknownRun(MillsimError):
    """No run has this id."""


class RunCancelled(Exception):
    """Raised inside a worker when its run was cancelled."""


# --- what a worker receives and returns ----------------------------------------------------------------


@dataclass(frozen=True)
class RunSpec:
    """Everything a worker needs for one run; picklable, and rebuilt from the run record after a restart."""

    run_id: str
    slot: int
    scenario: Any  # millsim.scenario.Scenario
    schedule: Any  # millsim.schedule.Schedule
    schedule_document: dict
    schedule_id: str
    mill: str
    archive_path: str
    archive_rate_hz: float
    coil_schedules: dict = field(default_factory=dict)  # name -> Schedule, for coil-change events


@dataclass(frozen=True)
class RunOutcome:
    status: str  # done, failed or cancelled
    message: str = ""
    kpis: dict | None = None
    channels: dict = field(default_factory=dict)  # archive topic -> message count
    wall_s: float = 0.0


_progress_queue = None
_cancel_flags = None


def _init_worker(progress_queue, cancel_flags) -> None:
    """Worker-process initializer: the channels back to the server, and the simulation stack imported."""
    global _progress_queue, _cancel_flags
    _progress_queue, _cancel_flags = progress_queue, cancel_flags
    ignore_interrupts()
    warm_kernel()


def warm_kernel() -> None:
    """Load (or compile, on a fresh checkout) the simulation kernel before the first run needs it."""
    try:
        p = to_params(load_schedule(SCHEDULES_DIR / "paper-table2.yaml"))
        sim = Simulation(isolated_looper(p, 4), [design_looper(p, 4, "hinf")])
        sim.advance(np.zeros((1, sim.layout.n_disturbances)))
    except MillsimError as exc:  # a slower first run, not a broken worker
        _log.warning("kernel warm-up skipped: %s", exc)


def finite_or_none(value):
    """``value`` with every NaN or infinity replaced by None: strict JSON for REST and the run record."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    return value


def _ping() -> int:
    return os.getpid()


def _report_progress(spec: RunSpec, fraction: float) -> None:
    if _cancel_flags is not None and _cancel_flags[spec.slot]:
        raise RunCancelled()
    if _progress_queue is not None:
        _progress_queue.put((spec.run_id, min(1.0, max(0.0, fraction))))


def execute_run(spec: RunSpec) -> RunOutcome:
    """Run every (controller set, seed) of the scenario, archive them in one MCAP file, return the KPIs."""
    started = time.perf_counter()
    part = Path(spec.archive_path + ".part")
    writer = None
    try:
        _report_progress(spec, 0.0)
        writer = _open_run_archive(spec, part)
        kpis = _run_variants(spec, writer)
        writer.close()
        os.replace(part, spec.archive_path)
        return RunOutcome(
            "done", "", finite_or_none(kpis), _channel_counts(spec.archive_path), time.perf_counter() - started
        )
    except RunCancelled:
        return _abandon(writer, part, RunOutcome("cancelled", "cancelled while running"))
    except (MillsimError, ArchiveError) as exc:
        return _abandon(writer, part, RunOutcome("failed", str(exc)))
    except Exception as exc:  # noqa: BLE001 - process boundary: the reason must reach GET /runs/{id}
        _log.exception("run %s failed", spec.run_id)
        return _abandon(writer, part, RunOutcome("failed", f"{type(exc).__name__}: {exc}"))


def _abandon(writer, part: Path, outcome: RunOutcome) -> RunOutcome:
    if writer is not None:
        with contextlib.suppress(MillsimError):
            writer.close()
    part.unlink(missing_ok=True)
    return outcome


def _run_variants(spec: RunSpec, writer) -> dict:
    """``compare_controllers`` with progress, cancellation and the archive: one entry per controller set."""
    scenario = spec.scenario
    seeds = seeds_of(scenario)
    n_variants = len(scenario.controller_sets()) * len(seeds)
    report = {"scenario": scenario.name, "results": {}}
    done = 0
    for cs in scenario.controller_sets():
        results = []
        for seed in seeds:
            # the simulation is most of a variant's time; archiving it is the rest
            result = run_scenario(
                scenario,
                spec.schedule,
                cs,
                seed,
                coil_schedules=spec.coil_schedules,
                progress=lambda f, i=done: _report_progress(spec, (i + 0.8 * f) / n_variants),
            )
            _archive_result(writer, spec, cs, seed, result)
            done += 1
            _report_progress(spec, done / n_variants)
            results.append(result)
        failed = [r for r in results if not r.ok]
        entry = mean_kpis([run_kpis(r, scenario.window_start_s()) for r in results])
        entry.update(
            {
                "seeds": seeds,
                "status": failed[0].status if failed else "ok",
                "message": failed[0].message if failed else "",
            }
        )
        report["results"][cs.label] = entry
        _archive_controllers(writer, spec, cs)
    return report


def variant_mill(mill: str, label: str, seed: int) -> str:
    """The mill chunk of one variant's topics: ``hsm.ismc-hinf.seed0``, so variants sit side by side."""
    return f"{mill}.{re.sub(r'[^A-Za-z0-9_-]', '_', label)}.seed{seed}"


def _open_run_archive(spec: RunSpec, path: Path):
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
        "controller_sets": json.dumps([cs.label for cs in scenario.controller_sets()]),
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


def _archive_controllers(writer, spec: RunSpec, cs) -> None:
    """Gains and gamma of every looper's controller under this set (``LooperController.summary()``)."""
    p = build_mill(spec.scenario, spec.schedule)
    controllers = design_loopers(p, cs)  # cache hits: run_scenario designed the same ones
    writer.add_metadata(
        f"millsim.controllers.{cs.label}",
        {f"looper{n}": json.dumps(c.summary()) for n, c in zip(p.looper_numbers, controllers)},
    )


def _archive_result(writer, spec: RunSpec, cs, seed: int, result) -> None:
    """One variant's telemetry at ``archive_rate_hz``, its events, and how it ended."""
    scenario = spec.scenario
    p = build_mill(scenario, spec.schedule)
    mill = variant_mill(spec.mill, cs.label, seed)
    events_key = keys.events(mill)
    writer.write(
        events_key,
        "event",
        0,
        {"t": 0.0, "kind": "schedule_loaded", "detail": spec.schedule.name, "controller_set": cs.label, "seed": seed},
    )
    stride = archive_stride(scenario, spec.archive_rate_hz)
    table = DisturbanceTable(scenario, p, trim_mill(p), seed)
    lay = table.layout
    tkeys = TelemetryKeys(mill, p.looper_numbers, stand_numbers(p))
    controllers = [cs.for_looper(n) for n in p.looper_numbers]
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
        f"millsim.events.{cs.label}.seed{seed}",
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


def _channel_counts(path: str) -> dict[str, int]:
    return archive_info(path).channels


# --- the server side -----------------------------------------------------------------------------------


@dataclass
class RunRecord:
    """What the server knows of a run; persisted as JSON next to the archive."""

    id: str
    status: str
    created_utc: str
    scenario: str
    request: dict  # scenario, schedule_document, schedule_id, archive_rate_hz: enough to run it again
    progress: float = 0.0
    started_utc: str | None = None
    finished_utc: str | None = None
    message: str = ""
    kpis: dict | None = None
    channels: dict = field(default_factory=dict)
    attempts: int = 0
    version: int = 0  # bumped on every change, for the progress stream

    def public(self) -> dict:
        out = {k: v for k, v in asdict(self).items() if k not in ("request", "version", "attempts")}
        out["archive_rate_hz"] = self.request.get("archive_rate_hz")
        return out


@dataclass(frozen=True)
class PreparedRun:
    """A validated run request: the scenario to run and the schedule it runs on."""

    scenario: Any
    schedule: Any
    schedule_document: dict
    schedule_id: str
    archive_rate_hz: float
    coil_schedules: dict = field(default_factory=dict)  # name -> Schedule, for coil-change events
    coil_documents: dict = field(default_factory=dict)  # the same by name, as documents

    def request(self) -> dict:
        return {
            "scenario": self.scenario.model_dump(mode="json"),
            "schedule_document": self.schedule_document,
            "schedule_id": self.schedule_id,
            "archive_rate_hz": self.archive_rate_hz,
            "coil_documents": self.coil_documents,
        }


def check_run(scenario, schedule, archive_rate_hz: float, max_run_sim_s: float, coil_schedules=None) -> None:
    """Refuse, before queuing, what the worker would only refuse later: one line naming the field."""
    p = build_mill(scenario, schedule)
    check_events(scenario, p, coil_schedules)
    for i, cs in enumerate(scenario.controller_sets()):
        for n in p.looper_numbers:
            try:
                check_controller_name(cs.for_looper(n))
            except MillsimError as exc:
                raise ScenarioError(f"controllers.{i}: {exc}") from None
    DisturbanceTable(scenario, p, trim_mill(p), scenario.seed)  # refuses targets this mill lacks
    archive_stride(scenario, archive_rate_hz)
    total_s = scenario.duration_s * len(scenario.controller_sets()) * len(seeds_of(scenario))
    if total_s > max_run_sim_s:
        raise ScenarioError(
            f"duration_s: {scenario.duration_s:g} s x {len(scenario.controller_sets())} controller "
            f"sets x {len(seeds_of(scenario))} seeds = {total_s:g} s of simulated time, above the "
            f"limit of {max_run_sim_s:g} s per run"
        )


def prepare_run(
    scenario_doc,
    schedule_ref: str | None,
    resolve_schedule: Callable,
    *,
    controllers=None,
    seeds=None,
    archive_rate_hz: float = 100.0,
    max_run_sim_s: float = 3600.0,
) -> PreparedRun:
    """Validate a run request: a scenario by name (``schedules/scenarios/``) or inline, and its schedule.

    ``resolve_schedule(ref)`` returns ``(schedule, document, schedule_id)`` for a stored id or a schedule
    file name, or raises a ``MillsimError``.
    """
    scenario = load_named_scenario(scenario_doc) if isinstance(scenario_doc, str) else parse_scenario(scenario_doc)
    update = {}
    if controllers:
        update["controllers"] = list(controllers)
    if seeds:
        update["seeds"] = list(seeds)
    if update:
        scenario = parse_scenario({**scenario.model_dump(mode="json"), **update})
    schedule, document, schedule_id = resolve_schedule(schedule_ref or scenario.schedule)
    coils = {name: resolve_schedule(name) for name in scenario.coil_change_schedules()}
    coil_schedules = {name: c[0] for name, c in coils.items()}
    check_run(scenario, schedule, archive_rate_hz, max_run_sim_s, coil_schedules)
    return PreparedRun(
        scenario,
        schedule,
        document,
        schedule_id,
        archive_rate_hz,
        coil_schedules,
        {name: c[1] for name, c in coils.items()},
    )


def load_named_scenario(name: str, directory: Path | None = None):
    """A scenario file of ``schedules/scenarios/`` by name (``paper-fig5`` or ``paper-fig5.yaml``)."""
    directory = directory or SCENARIOS_DIR
    stem = name.removesuffix(".yaml").removesuffix(".yml")
    known = sorted(p.stem for p in directory.glob("*.yaml"))
    if not re.fullmatch(r"[A-Za-z0-9_.\-]+", stem) or stem not in known:
        raise ScenarioError(f"scenario: '{name}' is not a scenario in {directory.name}/ ({', '.join(known)})")
    return load_scenario(directory / f"{stem}.yaml")


class RunQueue:
    """The bounded queue of batch runs and the process pool that runs them."""

    def __init__(self, archive_dir: Path, mill: str, workers: int, max_queued: int):
        if max_queued + workers >= CANCEL_SLOTS:
            raise ValueError(f"max_queued_runs + workers must stay below {CANCEL_SLOTS}")
        self.archive_dir = Path(archive_dir)
        self.mill, self.workers, self.max_queued = mill, workers, max_queued
        self._progress = SPAWN.Queue()
        self._cancel = SPAWN.RawArray("b", CANCEL_SLOTS)
        self._lock = threading.RLock()
        self._records: dict[str, RunRecord] = {}
        self._futures: dict[str, cf.Future] = {}
        self._slots: dict[str, int] = {}
        self._next_slot = 0
        self._closing = False
        self._mean_wall_s = 5.0
        self._pool = None
        self._warm: list[cf.Future] = []
        self._pump = threading.Thread(target=self._pump_progress, name="millsim-run-progress", daemon=True)

    # --- lifetime --------------------------------------------------------------------------------------

    def start(self) -> None:
        self.archive_dir.mkdir(parents=True, exist_ok=True)
        self._pool = self._new_pool()
        self._pump.start()
        self._recover()

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        pool = spawn_pool(self.workers, initializer=_init_worker, initargs=(self._progress, self._cancel))
        # spawn every worker now, not when the first runs arrive
        self._warm = [pool.submit(_ping) for _ in range(self.workers)]
        return pool

    def wait_ready(self, timeout_s: float) -> None:
        """Wait until every worker process has started and imported the simulation stack."""
        cf.wait(self._warm, timeout=timeout_s)

    def close(self) -> None:
        """Stop: runs still queued or running stay on disk as queued, and resume at the next start."""
        with self._lock:
            self._closing = True
            for slot in self._slots.values():
                self._cancel[slot] = 1
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        self._progress.put(None)
        if self._pump.is_alive():
            self._pump.join()
        self._progress.close()
        self._progress.join_thread()

    # --- requests --------------------------------------------------------------------------------------

    def submit(self, prepared: PreparedRun) -> RunRecord:
        """Accept a validated run, persist it and queue it; ``QueueFull`` when ``max_queued`` wait already."""
        with self._lock:
            queued = sum(1 for r in self._records.values() if r.status == "queued")
            if queued >= self.max_queued:
                retry = self._retry_after_s(queued)
                raise QueueFull(f"runs: the queue holds {queued} runs, its limit; retry in {retry} s", retry)
            record = RunRecord(
                id=secrets.token_hex(8),
                status="queued",
                created_utc=_utc_now(),
                scenario=prepared.scenario.name,
                request=prepared.request(),
            )
            self._records[record.id] = record
            self._persist(record)
            self._dispatch(record, prepared)
            return _copy(record)

    def get(self, run_id: str) -> RunRecord:
        with self._lock:
            record = self._records.get(run_id) if RUN_ID.fullmatch(run_id or "") else None
            if record is None:
                raise UnknownRun(f"run: no run has id '{run_id}'")
            return _copy(record)

    def list(self) -> list[RunRecord]:
        with self._lock:
            return [_copy(r) for r in sorted(self._records.values(), key=lambda r: r.created_utc)]

    def archive_path(self, run_id: str) -> Path:
        record = self.get(run_id)
        path = self._archive_file(run_id)
        if record.status != "done" or not path.is_file():
            raise UnknownRun(f"run {run_id}: no archive (status {record.status})")
        return path

    def cancel_or_delete(self, run_id: str) -> RunRecord | None:
        """Cancel a queued or running run (returns it); forget a finished one and its archive (returns None)."""
        with self._lock:
            record = self._records.get(run_id) if RUN_ID.fullmatch(run_id or "") else None
            if record is None:
                raise UnknownRun(f"run: no run has id '{run_id}'")
            if record.status in FINISHED:
                del self._records[run_id]
                for path in (self._archive_file(run_id), self._record_file(run_id)):
                    path.unlink(missing_ok=True)
                return None
            self._finish(record, RunOutcome("cancelled", "cancelled by request"))
            slot = self._slots.get(run_id)
            if slot is not None:
                self._cancel[slot] = 1  # a running worker stops at its next progress report
            future = self._futures.get(run_id)
            if future is not None:
                future.cancel()  # a run not yet handed to a worker never starts
            return _copy(record)

    def counts(self) -> dict[str, int]:
        with self._lock:
            return {s: sum(1 for r in self._records.values() if r.status == s) for s in STATUSES}

    # --- dispatch and bookkeeping ----------------------------------------------------------------------

    def _dispatch(self, record: RunRecord, prepared: PreparedRun) -> None:
        slot = self._next_slot
        self._next_slot = (self._next_slot + 1) % CANCEL_SLOTS
        self._cancel[slot] = 0
        spec = RunSpec(
            record.id,
            slot,
            prepared.scenario,
            prepared.schedule,
            prepared.schedule_document,
            prepared.schedule_id,
            self.mill,
            str(self._archive_file(record.id)),
            prepared.archive_rate_hz,
            prepared.coil_schedules,
        )
        record.attempts += 1
        try:
            future = self._pool.submit(execute_run, spec)
        except cf.process.BrokenProcessPool:
            _log.warning("run worker pool broken; starting a new one")
            self._pool.shutdown(wait=False)
            self._pool = self._new_pool()
            future = self._pool.submit(execute_run, spec)
        self._slots[record.id] = slot
        self._futures[record.id] = future
        future.add_done_callback(lambda f, run_id=record.id, p=prepared: self._done(run_id, p, f))

    def _done(self, run_id: str, prepared: PreparedRun, future: cf.Future) -> None:
        with self._lock:
            record = self._records.get(run_id)
            if self._futures.get(run_id) is future:
                self._futures.pop(run_id, None)
                self._slots.pop(run_id, None)
            if record is None or record.status in FINISHED:
                self._discard_archive_of_unfinished(run_id, record)
                return
            if self._closing:
                return  # stays queued on disk; the next start runs it
            if future.cancelled():
                self._finish(record, RunOutcome("cancelled", "cancelled by request"))
                return
            exc = future.exception()
            if isinstance(exc, cf.process.BrokenProcessPool):
                self._retry(record, prepared)
            elif exc is not None:
                self._finish(record, RunOutcome("failed", f"{type(exc).__name__}: {exc}"))
            else:
                self._finish(record, future.result())

    def _retry(self, record: RunRecord, prepared: PreparedRun) -> None:
        if record.attempts >= MAX_ATTEMPTS:
            self._finish(record, RunOutcome("failed", f"its worker process died {record.attempts} times"))
            return
        _log.warning("run %s lost its worker process; resubmitting (attempt %d)", record.id, record.attempts + 1)
        record.status, record.progress = "queued", 0.0
        self._touch(record)
        self._dispatch(record, prepared)

    def _finish(self, record: RunRecord, outcome: RunOutcome) -> None:
        record.status, record.message = outcome.status, outcome.message
        record.finished_utc = _utc_now()
        if outcome.status == "done":
            record.kpis, record.channels, record.progress = outcome.kpis, outcome.channels, 1.0
            self._mean_wall_s = 0.8 * self._mean_wall_s + 0.2 * outcome.wall_s
        else:
            self._archive_file(record.id).unlink(missing_ok=True)
        self._touch(record)

    def _discard_archive_of_unfinished(self, run_id: str, record: RunRecord | None) -> None:
        # a run cancelled (or deleted) while its worker finished it anyway leaves no archive behind
        if record is None or record.status != "done":
            self._archive_file(run_id).unlink(missing_ok=True)

    def _touch(self, record: RunRecord) -> None:
        record.version += 1
        self._persist(record)

    def _pump_progress(self) -> None:
        while True:
            try:
                item = self._progress.get()
            except (EOFError, OSError):
                return
            if item is None:
                return
            run_id, fraction = item
            with self._lock:
                record = self._records.get(run_id)
                if record is None or record.status in FINISHED:
                    continue
                if record.status == "queued":
                    record.status, record.started_utc = "running", _utc_now()
                    self._persist(record)
                record.progress = fraction
                record.version += 1

    def _retry_after_s(self, queued: int) -> int:
        return int(min(600, max(1, math.ceil(self._mean_wall_s * (queued + 1) / self.workers))))

    # --- persistence -----------------------------------------------------------------------------------

    def _record_file(self, run_id: str) -> Path:
        return self.archive_dir / f"{run_id}.json"

    def _archive_file(self, run_id: str) -> Path:
        return self.archive_dir / f"{run_id}.mcap"

    def _persist(self, record: RunRecord) -> None:
        path = self._record_file(record.id)
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(asdict(record), allow_nan=False))
        os.replace(tmp, path)

    def _recover(self) -> None:
        """Load the runs of earlier starts; those not finished run again from their stored request."""
        for path in sorted(self.archive_dir.glob("*.json")):
            if not RUN_ID.fullmatch(path.stem):
                continue
            try:
                record = RunRecord(**json.loads(path.read_text()))
            except (OSError, ValueError, TypeError) as exc:
                _log.error("run record %s unreadable, ignored: %s", path, exc)
                continue
            with self._lock:
                self._records[record.id] = record
                if record.status in FINISHED:
                    continue
                try:
                    req = record.request
                    coils = req.get("coil_documents", {})
                    prepared = PreparedRun(
                        parse_scenario(req["scenario"]),
                        parse_schedule(req["schedule_document"]),
                        req["schedule_document"],
                        req["schedule_id"],
                        req["archive_rate_hz"],
                        {name: parse_schedule(doc) for name, doc in coils.items()},
                        coils,
                    )
                except (MillsimError, KeyError) as exc:
                    self._finish(record, RunOutcome("failed", f"cannot resume after restart: {exc}"))
                    continue
                record.status, record.progress = "queued", 0.0
                self._touch(record)
                self._dispatch(record, prepared)


def _copy(record: RunRecord) -> RunRecord:
    return RunRecord(**asdict(record))


def _utc_now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
