"""The server side of batch runs: the bounded queue, the process pool behind it, and the run records kept
as JSON next to the archives, so an accepted run survives a restart or a dead worker."""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import math
import os
import re
import secrets
import shutil
import threading
from dataclasses import asdict, dataclass, field
from pathlib import Path

from millsim.errors import MillsimError, shown
from services.procs import SPAWN, spawn_pool, stop_pool
from services.runs.requests import PreparedRun
from services.runs.spec import RunOutcome
from services.runs.sweep_job import PreparedSweep
from services.runs.worker import init_worker, ping
from services.timestamps import utc_now

_log = logging.getLogger(__name__)

STATUSES = ("queued", "running", "done", "failed", "cancelled")
FINISHED = ("done", "failed", "cancelled")
CANCEL_SLOTS = 8192  # > max_queued_runs + workers, so two live runs never share a cancel flag
MAX_ATTEMPTS = 3  # a run whose worker process dies is resubmitted, up to this many times in all
RUN_ID = re.compile(r"^[0-9a-f]{16}$")
PREPARED = {"run": PreparedRun, "sweep": PreparedSweep}  # a record's kind -> how it is rebuilt and run


class QueueFull(MillsimError):
    """The run queue holds ``max_queued_runs`` runs; ``retry_after_s`` says when to try again."""

    def __init__(self, message: str, retry_after_s: int):
        super().__init__(message)
        self.retry_after_s = retry_after_s


class UnknownRun(MillsimError):
    """No run has this id."""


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
    kind: str = "run"  # run (a scenario's variants, archived as MCAP) or sweep (a robustness sweep, its report)

    def public(self) -> dict:
        out = {k: v for k, v in asdict(self).items() if k not in ("request", "version", "attempts", "kind")}
        out["archive_rate_hz"] = self.request.get("archive_rate_hz")
        return out


class RunQueue:
    """The bounded queue of batch runs and the process pool that runs them."""

    def __init__(self, archive_dir: Path, mill: str, workers: int, max_queued: int, stop_s: float = 5.0):
        if max_queued + workers >= CANCEL_SLOTS:
            raise ValueError(f"max_queued_runs + workers must stay below {CANCEL_SLOTS}")
        self.archive_dir = Path(archive_dir)
        self.mill, self.workers, self.max_queued = mill, workers, max_queued
        self.stop_s = stop_s  # close() kills a worker still running this long after its cancel flag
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
        pool = spawn_pool(self.workers, initializer=init_worker, initargs=(self._progress, self._cancel))
        # spawn every worker now, not when the first runs arrive
        self._warm = [pool.submit(ping) for _ in range(self.workers)]
        return pool

    def wait_ready(self, timeout_s: float) -> None:
        """Wait until every worker process has started and imported the simulation stack."""
        cf.wait(self._warm, timeout=timeout_s)

    def close(self) -> None:
        """Stop: runs still queued or running stay on disk as queued, and resume at the next start. A running
        run stops at its next progress report, or is killed after ``stop_s``."""
        with self._lock:
            self._closing = True
            for slot in self._slots.values():
                self._cancel[slot] = 1
        if self._pool is not None:
            stop_pool(self._pool, self.stop_s)
        self._progress.put(None)
        if self._pump.is_alive():
            self._pump.join()
        self._progress.close()
        self._progress.join_thread()

    # --- requests --------------------------------------------------------------------------------------

    def submit(self, prepared: PreparedRun | PreparedSweep) -> RunRecord:
        """Accept a validated run, persist it and queue it; ``QueueFull`` when ``max_queued`` wait already."""
        with self._lock:
            queued = sum(1 for r in self._records.values() if r.status == "queued")
            if queued >= self.max_queued:
                retry = self._retry_after_s(queued)
                raise QueueFull(f"runs: the queue holds {queued} runs, its limit; retry in {retry} s", retry)
            record = RunRecord(
                id=secrets.token_hex(8),
                status="queued",
                created_utc=utc_now(),
                scenario=prepared.name,
                request={**prepared.request(), "kind": prepared.kind},
                kind=prepared.kind,
            )
            self._records[record.id] = record
            self._persist(record)
            self._dispatch(record, prepared)
            return _copy(record)

    def get(self, run_id: str, kind: str = "run") -> RunRecord:
        with self._lock:
            record = self._records.get(run_id) if RUN_ID.fullmatch(run_id or "") else None
            if record is None or record.kind != kind:
                raise UnknownRun(f"{kind}: no {kind} has id {shown(run_id)}")
            return _copy(record)

    def list(self, kind: str = "run") -> list[RunRecord]:
        with self._lock:
            records = [r for r in self._records.values() if r.kind == kind]
            return [_copy(r) for r in sorted(records, key=lambda r: r.created_utc)]

    def archive_path(self, run_id: str) -> Path:
        record = self.get(run_id)
        path = self._output(record)
        if record.status != "done" or not path.is_file():
            raise UnknownRun(f"run {run_id}: no archive (status {record.status})")
        return path

    def sweep_file(self, sweep_id: str, name: str) -> Path:
        """A file of a finished sweep's report (index.html, members.csv, summary.json)."""
        record = self.get(sweep_id, "sweep")
        path = self._output(record) / name
        if record.status != "done" or not path.is_file():
            raise UnknownRun(f"sweep {sweep_id}: no {name} (status {record.status})")
        return path

    def cancel_or_delete(self, run_id: str, kind: str = "run") -> RunRecord | None:
        """Cancel a queued or running run (returns it); forget a finished one and its archive (returns None)."""
        with self._lock:
            record = self._records.get(run_id) if RUN_ID.fullmatch(run_id or "") else None
            if record is None or record.kind != kind:
                raise UnknownRun(f"{kind}: no {kind} has id {shown(run_id)}")
            if record.status in FINISHED:
                del self._records[run_id]
                _remove(self._output(record))
                self._record_file(run_id).unlink(missing_ok=True)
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

    def _dispatch(self, record: RunRecord, prepared: PreparedRun | PreparedSweep) -> None:
        slot = self._next_slot
        self._next_slot = (self._next_slot + 1) % CANCEL_SLOTS
        self._cancel[slot] = 0
        fn, spec = prepared.job(record.id, slot, self.mill, self._output(record))
        record.attempts += 1
        try:
            future = self._pool.submit(fn, spec)
        except cf.process.BrokenProcessPool:
            _log.warning("run worker pool broken; starting a new one")
            self._pool.shutdown(wait=False)
            self._pool = self._new_pool()
            future = self._pool.submit(fn, spec)
        self._slots[record.id] = slot
        self._futures[record.id] = future
        future.add_done_callback(lambda f, run_id=record.id, p=prepared: self._done(run_id, p, f))

    def _done(self, run_id: str, prepared: PreparedRun | PreparedSweep, future: cf.Future) -> None:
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

    def _retry(self, record: RunRecord, prepared: PreparedRun | PreparedSweep) -> None:
        if record.attempts >= MAX_ATTEMPTS:
            self._finish(record, RunOutcome("failed", f"its worker process died {record.attempts} times"))
            return
        _log.warning("run %s lost its worker process; resubmitting (attempt %d)", record.id, record.attempts + 1)
        record.status, record.progress = "queued", 0.0
        self._touch(record)
        self._dispatch(record, prepared)

    def _finish(self, record: RunRecord, outcome: RunOutcome) -> None:
        record.status, record.message = outcome.status, outcome.message
        record.finished_utc = utc_now()
        if outcome.status == "done":
            record.kpis, record.channels, record.progress = outcome.kpis, outcome.channels, 1.0
            self._mean_wall_s = 0.8 * self._mean_wall_s + 0.2 * outcome.wall_s
        else:
            _remove(self._output(record))
        self._touch(record)

    def _discard_archive_of_unfinished(self, run_id: str, record: RunRecord | None) -> None:
        # a run cancelled (or deleted) while its worker finished it anyway leaves no archive behind
        if record is None or record.status != "done":
            for kind in PREPARED.values():
                _remove(kind.output(self.archive_dir, run_id))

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
                    record.status, record.started_utc = "running", utc_now()
                    self._persist(record)
                record.progress = fraction
                record.version += 1

    def _retry_after_s(self, queued: int) -> int:
        return int(min(600, max(1, math.ceil(self._mean_wall_s * (queued + 1) / self.workers))))

    # --- persistence -----------------------------------------------------------------------------------

    def _record_file(self, run_id: str) -> Path:
        return self.archive_dir / f"{run_id}.json"

    def _output(self, record: RunRecord) -> Path:
        """What a run writes: its MCAP archive, or a sweep's report directory."""
        return PREPARED[record.kind].output(self.archive_dir, record.id)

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
                    prepared = PREPARED[record.kind].from_request(record.request)
                except (MillsimError, KeyError) as exc:
                    self._finish(record, RunOutcome("failed", f"cannot resume after restart: {exc}"))
                    continue
                record.status, record.progress = "queued", 0.0
                self._touch(record)
                self._dispatch(record, prepared)


def _copy(record: RunRecord) -> RunRecord:
    return RunRecord(**asdict(record))


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)
