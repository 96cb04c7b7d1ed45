"""Robustness sweeps and the batched nightly regression, as ratios against peers measured in the same run:

* ``throughput_vs_batch_engine``: the bar sweep (``--members`` of paper-fig5's looper under ±20 % K and ±30 %
  E, schedules/sweeps/paper-looper-k-e.yaml, three controllers) run end to end in this process (plan, designs
  on an empty design cache, disturbance sampling, the engine, the KPI reduction, and the report: summary,
  CSV and HTML into a temporary folder), its member-seconds simulated per wall second against the batch
  engine's on the same lanes (the same plants, designs, noise, groups and blocks: ``advance_lanes`` through
  pre-sampled blocks, the records given back, nothing reduced). Bar: at least 0.7; the same on the design
  cache the first sweep left (``..._designs_cached``: a second sweep of the same nominal designs); and both
  up to the KPIs, before the report is drawn (``throughput_before_report...``: the issue counts design,
  disturbance sampling and reduction against the engine, not the figures).
  The numba kernel is compiled (or loaded from its cache) before any clock starts;
* ``peak_rss_ratio``: the peak RSS (VmHWM) of the same sweep with ``--memory-members`` (default 100 and
  ``--members``), each alone in a fresh process, the larger over the smaller. Bar: at most 1.2;
* ``dask_2_vs_1_worker``: the bar sweep again (``--dask-members``, default 1000) on a Dask LocalCluster
  (loopback, no dashboard) of one worker over two, beside the local process pool of two; every member's
  status and KPIs must be the same on all three (``kpis_identical``). Each executor runs a small sweep
  first, untimed, so its workers have imported millsim and loaded the kernel before the clock starts;
* ``regress_wall_over_engine``: ``millsim regress`` (the shipped suite, the local pool over all cores) end to
  end in a fresh process, as a nightly job runs it, its wall time over the engine time of its runs (summed over
  the workers), on a warm design cache as a nightly job's stays from night to night;
  ``regress_cold_wall_over_engine`` the run before it, on an empty cache. Bar: at most 2, with every baseline
  passing.

    .venv/bin/python benchmarks/sweep.py [--json] [--record] [--members 1000] [--parts bar memory dask regress]

``--record`` (all four parts) writes docs/measurements/sweep.json, from which ``make docs`` writes the README's
tables. The load average is recorded because the machine may be shared.
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.regress import cache_dir, timed_regress  # noqa: E402 - after the path insert above
from millsim.control.cache import forget_in_memory  # noqa: E402
from millsim.sim.batch import BatchSimulation  # noqa: E402
from millsim.sweep.members import BLOCK_PERIODS as SWEEP_BLOCK_PERIODS  # noqa: E402
from millsim.sweep.members import group_lanes  # noqa: E402
from services.docs.measurements import machine, write_measurement  # noqa: E402
from services.regress.executors import InProcess, LocalPool  # noqa: E402
from services.sweep.load import plan_from_target  # noqa: E402
from services.sweep.report import write_report  # noqa: E402
from services.sweep.run import member_groups, run_sweep  # noqa: E402

DEFINITION = "paper-looper-k-e"
CONTROLLERS = ["pid", "ismc-hinf", "ismc-h2hinf"]
PARTS = ("bar", "memory", "dask", "regress")
WARM_UP_MEMBERS = 8  # enough groups that both workers of a 2-worker executor get one


def bar_plan(members: int):
    return plan_from_target(DEFINITION, {"samples": members, "controllers": CONTROLLERS})


def timed_sweep(members: int, cache: Path, report: Path) -> dict:
    """The bar sweep end to end in this process, on the design cache ``cache`` (on disk only: the designs this
    process holds are dropped first): its clocks and throughput."""
    forget_in_memory()
    with cache_dir(cache):
        start = time.perf_counter()
        plan = bar_plan(members)
        run = run_sweep(plan, InProcess())
        before_report = time.perf_counter()
        write_report(report, run)
        wall = time.perf_counter() - start
    return {
        "wall_s": round(wall, 3),
        "report_s": round(wall - (before_report - start), 3),
        **{k: v for k, v in run.timing().items() if k != "wall_s"},
        "member_seconds_per_wall_second": round(run.member_seconds / wall, 1),
        "member_seconds_per_wall_second_before_report": round(run.member_seconds / (before_report - start), 1),
    }


def timed_engine_peer(members: int, cache: Path) -> dict:
    """The bar sweep's lanes, group by group, on the bare batch engine, advanced in the sweep's blocks as the
    sweep advances them (``advance_lanes``, the records given back): only the advances are clocked; the plants,
    designs, tables and disturbance blocks are made outside the clock, and nothing is reduced."""
    with cache_dir(cache):
        plan = bar_plan(members)
        designs = plan.designs()
    scenario = plan.scenario
    assert not scenario.events, "the peer runs no events"
    n_total = int(round(scenario.duration_s / scenario.control_period_s))
    engine_s = member_seconds = 0.0
    for group in member_groups(plan, designs, 1):
        built = group_lanes(group)
        batch = BatchSimulation(
            built.lanes,
            period_s=scenario.control_period_s,
            substeps=scenario.substeps,
            record_every=scenario.record_every,
        )
        sampler = built.disturbances()
        for k0 in range(0, n_total, SWEEP_BLOCK_PERIODS):
            dist = sampler.block(k0, min(k0 + SWEEP_BLOCK_PERIODS, n_total))
            start = time.perf_counter()
            batch.advance_lanes(dist)
            engine_s += time.perf_counter() - start
            batch.release_records()
        member_seconds += len(built.lanes) * scenario.duration_s
    return {
        "engine_s": round(engine_s, 3),
        "member_seconds": member_seconds,
        "member_seconds_per_wall_second": round(member_seconds / engine_s, 1),
    }


def bar_part(members: int, repeats: int, tmp: Path) -> dict:
    """The sweep on an empty design cache, again on the cache it left, and the engine peer, ``repeats`` times
    round-robin (the best of each): the throughput ratios."""
    warm = tmp / "warm-cache"
    with cache_dir(warm):  # compile or load the kernels, import the report's modules; designs for the peer
        write_report(tmp / "warm-up-report", run_sweep(bar_plan(2), InProcess()))
    runs: dict[str, list[dict]] = {"cold": [], "cached": [], "peer": []}
    for i in range(repeats):
        for kind in ("cold", "cached"):
            runs[kind].append(timed_sweep(members, tmp / f"sweep-cache-{i}", tmp / f"sweep-report-{i}-{kind}"))
        runs["peer"].append(timed_engine_peer(members, warm))
    best = {k: max(v, key=lambda r: r["member_seconds_per_wall_second"]) for k, v in runs.items()}
    peer = best["peer"]["member_seconds_per_wall_second"]
    ratio = lambda kind, key="member_seconds_per_wall_second": round(best[kind][key] / peer, 3)
    before_report = "member_seconds_per_wall_second_before_report"
    return {
        "members": members,
        "controllers": CONTROLLERS,
        "sweep": best["cold"],
        "sweep_designs_cached": best["cached"],
        "batch_engine": best["peer"],
        "throughput_vs_batch_engine": ratio("cold"),
        "throughput_vs_batch_engine_designs_cached": ratio("cached"),
        # the sweep up to its KPIs (plan, designs, sampling, engine, reduction), the report drawn after it
        "throughput_before_report": ratio("cold", before_report),
        "throughput_before_report_designs_cached": ratio("cached", before_report),
        "repeats": repeats,
    }


def peak_rss_mb() -> float:
    """This program's peak resident set (VmHWM: since its exec, unlike ``ru_maxrss``, which Linux carries over
    from the parent a child was forked from)."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmHWM:")) / 1024
    except (OSError, StopIteration):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def memory_child(members: int, cache: Path) -> None:
    """In a fresh process: the bar sweep with its report; prints the peak RSS before the sweep and at its end."""
    before = peak_rss_mb()
    with tempfile.TemporaryDirectory(prefix="millsim-bench-") as report:
        timed_sweep(members, cache, Path(report))
    print(
        json.dumps(
            {"members": members, "rss_before_sweep_mb": round(before, 1), "peak_rss_mb": round(peak_rss_mb(), 1)}
        )
    )


def memory_part(sizes: list[int], tmp: Path) -> dict:
    """Each size alone in a fresh process on one warm design cache; the largest peak over the smallest."""
    runs = []
    for members in sizes:
        command = [sys.executable, __file__, "--memory-child", str(members), "--cache", str(tmp / "warm-cache")]
        out = subprocess.run(command, check=True, capture_output=True, text=True).stdout
        runs.append(json.loads(out.strip().splitlines()[-1]))
    return {"runs": runs, "peak_rss_ratio": round(runs[-1]["peak_rss_mb"] / runs[0]["peak_rss_mb"], 3)}


def timed_on(executor, members: int) -> tuple[float, list]:
    """A warm-up sweep, then the small sweep on ``executor``: its wall time and every member's outcome."""
    run_sweep(bar_plan(WARM_UP_MEMBERS), executor)
    start = time.perf_counter()
    run = run_sweep(bar_plan(members), executor)
    return time.perf_counter() - start, [(o.member, o.controller, o.status, o.kpis) for o in run.outcomes]


def dask_part(members: int, tmp: Path) -> dict:
    from services.regress.executors import DaskCluster, loopback_cluster  # dask: only this part pays its import

    walls, outcomes = {}, {}
    with cache_dir(tmp / "warm-cache"):
        with LocalPool(2) as pool:
            walls["pool_2_workers"], outcomes["pool"] = timed_on(pool, members)
        for workers in (1, 2):
            with (
                loopback_cluster(workers) as cluster,
                DaskCluster(cluster.scheduler_address) as client,
            ):
                key = f"dask_{workers}_worker{'s' if workers > 1 else ''}"
                walls[key], outcomes[key] = timed_on(client, members)
    first = outcomes["pool"]
    return {
        "members": members,
        "wall_s": {k: round(v, 3) for k, v in walls.items()},
        "dask_2_vs_1_worker": round(walls["dask_1_worker"] / walls["dask_2_workers"], 3),
        "pool_2_vs_dask_2_workers": round(walls["dask_2_workers"] / walls["pool_2_workers"], 3),
        "kpis_identical": all(o == first for o in outcomes.values()),
    }


def regress_part(tmp: Path) -> dict:
    """``millsim regress`` on an empty design cache, then again on the cache it left, in a fresh process as a
    nightly job runs it (``regress_child``): this one may run threads by now (Dask's), and a command's pool is
    forked only from a process that runs none (``services.procs.command_pool``)."""
    command = [sys.executable, __file__, "--regress-child", "--cache", str(tmp / "regress-cache")]
    out = subprocess.run(command, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def regress_child(cache: Path) -> None:
    """In a fresh process: the two regressions of ``regress_part``; prints their figures."""
    dirs = [str(ROOT / "schedules" / "scenarios")]
    with tempfile.TemporaryDirectory(prefix="millsim-bench-") as tmp, cache_dir(cache):
        cold = timed_regress(dirs, Path(tmp) / "regress-cold")
        warm = timed_regress(dirs, Path(tmp) / "regress-warm")
    figures = {
        "cold": cold,
        "warm": warm,
        "regress_wall_over_engine": round(warm["wall_s"] / warm["engine_s"], 3),
        "regress_cold_wall_over_engine": round(cold["wall_s"] / cold["engine_s"], 3),
        "all_passed": all(r["exit_code"] == 0 and r["runs_passed"] == r["runs"] for r in (cold, warm)),
    }
    print(json.dumps(figures))


def headline(figures: dict) -> dict:
    """The ratios of the issue's JSON line, from the parts that ran."""
    keys = {
        "bar": ["throughput_vs_batch_engine", "throughput_vs_batch_engine_designs_cached"],
        "memory": ["peak_rss_ratio"],
        "dask": ["dask_2_vs_1_worker", "kpis_identical"],
        "regress": ["regress_wall_over_engine", "all_passed"],
    }
    return {key: figures[part][key] for part, names in keys.items() if part in figures for key in names}


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    parser.add_argument("--record", action="store_true", help="write docs/measurements/sweep.json for make docs")
    parser.add_argument("--members", type=int, default=1000, help="members of the bar sweep (default 1000)")
    parser.add_argument("--memory-members", type=int, nargs=2, help="the two sizes compared (default 100, --members)")
    parser.add_argument("--dask-members", type=int, default=1000, help="members of the pool and Dask sweeps")
    parser.add_argument("--repeats", type=int, default=2, help="of the bar sweep and its peer, round-robin")
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    parser.add_argument("--memory-child", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--regress-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--cache", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.record and set(args.parts) != set(PARTS):
        parser.error("--record: the README's tables need every part; drop --parts")
    if min(args.members, args.dask_members, args.repeats) < 1:
        parser.error("--members, --dask-members and --repeats must be at least 1")
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.memory_child:
        memory_child(args.memory_child, args.cache)
        return
    if args.regress_child:
        regress_child(args.cache)
        return
    figures: dict = {"load_average_1min": {"start": os.getloadavg()[0]}}
    with tempfile.TemporaryDirectory(prefix="millsim-bench-") as tmp:
        tmp = Path(tmp)
        if "bar" in args.parts or "memory" in args.parts:
            bar = bar_part(args.members, args.repeats, tmp)  # also warms the design cache the memory runs share
            if "bar" in args.parts:
                figures["bar"] = bar
        if "memory" in args.parts:
            figures["memory"] = memory_part(args.memory_members or [max(1, args.members // 10), args.members], tmp)
        if "dask" in args.parts:
            figures["dask"] = dask_part(args.dask_members, tmp)
        if "regress" in args.parts:
            figures["regress"] = regress_part(tmp)
    figures["load_average_1min"]["end"] = os.getloadavg()[0]
    figures = {**headline(figures), **figures}
    if args.record:
        write_measurement(ROOT, "sweep", figures)
    print(json.dumps({**figures, "machine": machine()}) if args.json else _text(figures))


def _text(figures: dict) -> str:
    lines = [f"{k}: {v}" for k, v in headline(figures).items()]
    for part in PARTS:
        if part in figures:
            lines.append(f"{part}: {json.dumps(figures[part])}")
    load = figures["load_average_1min"]
    return "\n".join(lines + [f"load average {load['start']:.1f} at the start, {load['end']:.1f} at the end"])


if __name__ == "__main__":
    main()
