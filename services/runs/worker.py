"""What runs in a run worker process: every (controller set, seed) of one scenario, archived in one MCAP file,
with progress and cancellation through the channels the queue hands each worker at start."""

from __future__ import annotations

import contextlib
import logging
import math
import os
import time
from pathlib import Path

import numpy as np

from millsim.errors import MillsimError
from millsim.physics.trim import isolated_looper
from millsim.runner import compare_controllers, design_looper
from millsim.schedule import load_schedule, to_params
from millsim.sim.engine import Simulation
from services.archive.reader import archive_info
from services.archive.writer import ArchiveError, ArchiveWriter
from services.runs.run_archive import archive_controllers, archive_result, open_run_archive
from services.runs.spec import RunOutcome, RunSpec
from services.shipped import DEFAULT_SCHEDULE

_log = logging.getLogger(__name__)


class RunCancelled(Exception):
    """Raised inside a worker when its run was cancelled."""


_progress_queue = None
_cancel_flags = None


def init_worker(progress_queue, cancel_flags) -> None:
    """Worker-process initializer (after ``services.procs``'s own): the channels back to the server, and the
    simulation stack imported."""
    global _progress_queue, _cancel_flags
    _progress_queue, _cancel_flags = progress_queue, cancel_flags
    warm_kernel()


def warm_kernel() -> None:
    """Load (or compile, on a fresh checkout) the simulation kernel before the first run needs it."""
    try:
        p = to_params(load_schedule(DEFAULT_SCHEDULE))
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


def ping() -> int:
    return os.getpid()


def report_progress(spec: RunSpec, fraction: float) -> None:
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
        report_progress(spec, 0.0)
        writer = open_run_archive(spec, part)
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


def _run_variants(spec: RunSpec, writer: ArchiveWriter) -> dict:
    """``compare_controllers`` with progress and cancellation, each run archived as it ends."""
    report = compare_controllers(
        spec.scenario,
        spec.schedule,
        coil_schedules=spec.coil_schedules,
        progress=lambda fraction: report_progress(spec, fraction),
        on_result=lambda controller_set, seed, result: archive_result(writer, spec, controller_set, seed, result),
    )
    for controller_set in spec.scenario.controller_sets():
        archive_controllers(writer, spec, controller_set)
    return report


def _channel_counts(path: str) -> dict[str, int]:
    return archive_info(path).channels
