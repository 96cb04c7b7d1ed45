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
from millsim.kpi import mean_kpis, run_kpis
from millsim.physics.trim import isolated_looper
from millsim.runner import design_looper, run_scenario, seeds_of
from millsim.schedule import load_schedule, to_params
from millsim.sim.engine import Simulation
from services.archive.reader import archive_info
from services.archive.writer import ArchiveError
from services.procs import ignore_interrupts
from services.runs.run_archive import archive_controllers, archive_result, open_run_archive
from services.runs.spec import RunOutcome, RunSpec
from services.settings import SCHEDULES_DIR

_log = logging.getLogger(__name__)


class RunCancelled(Exception):
    """Raised inside a worker when its run was cancelled."""


_progress_queue = None
_cancel_flags = None


def init_worker(progress_queue, cancel_flags) -> None:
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


def ping() -> int:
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
            archive_result(writer, spec, cs, seed, result)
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
        archive_controllers(writer, spec, cs)
    return report


def _channel_counts(path: str) -> dict[str, int]:
    return archive_info(path).channels
