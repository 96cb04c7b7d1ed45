"""Wall time of the full nightly suite, and the speed-up of the process pool and of a 2-worker Dask
LocalCluster over one worker, all in the same run:

    .venv/bin/python benchmarks/regress.py [--json] [--cold] [DIR ...]

Every run is ``millsim regress`` end to end (load, synthesis, runs, figures, report). The pool's time
includes starting its processes, as ``millsim regress`` does; a cluster is started before its clock
starts, as ``--dask`` runs on an existing cluster, so each executor is also compared with its own one-worker
run. All timed runs share a warm synthesis cache (warmed first); ``--cold`` also reports the warming run,
the pool on an empty cache, the cost of a fresh machine. The load average is printed because the machine
may be shared.
"""

import argparse
import json
import os
import sys
import tempfile
import time
from contextlib import contextmanager, redirect_stdout
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from services.cli import build_parser  # noqa: E402 - after the path insert above
from services.regress.executors import loopback_cluster  # noqa: E402
from services.regress.run import regress  # noqa: E402


@contextmanager
def cache_dir(path: Path):
    old = os.environ.get("MILLSIM_CACHE_DIR")
    os.environ["MILLSIM_CACHE_DIR"] = str(path)
    try:
        yield
    finally:
        if old is None:
            del os.environ["MILLSIM_CACHE_DIR"]
        else:
            os.environ["MILLSIM_CACHE_DIR"] = old


def timed_regress(dirs: list[str], report: Path, *flags: str) -> dict:
    args = build_parser().parse_args(["regress", *dirs, "--report", str(report), *flags])
    t0 = time.perf_counter()
    with redirect_stdout(sys.stderr):  # regress's own lines, so stdout holds only the figures
        code = regress(args)
    wall = time.perf_counter() - t0
    summary = json.loads((report / "summary.json").read_text())
    return {
        "wall_s": round(wall, 2),
        "batch_s": round(summary["timing_s"]["batch"], 2),
        "engine_s": round(summary["timing_s"]["engine"], 2),  # the runs' advances, summed over the workers
        "exit_code": code,
        "executor": summary["executor"],
        "scenarios": summary["counts"]["scenarios"],
        "runs": summary["counts"]["runs"],
        "runs_passed": summary["counts"]["runs_passed"],
    }


def cluster_run(dirs: list[str], report: Path, workers: int) -> dict:
    with loopback_cluster(workers) as cluster:
        return timed_regress(dirs, report, "--dask", cluster.scheduler_address)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="*", default=[str(ROOT / "schedules" / "scenarios")])
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    parser.add_argument("--cold", action="store_true", help="also time the pool on an empty synthesis cache")
    args = parser.parse_args(argv)
    cores = os.cpu_count() or 1
    figures = {"nproc": cores, "loadavg_before": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory(prefix="millsim-bench-") as tmp:
        tmp = Path(tmp)
        with cache_dir(tmp / "cold-cache"):
            cold = timed_regress(args.dirs, tmp / "cold", "--workers", str(cores))
        if args.cold:
            figures["pool_cold"] = cold
        with cache_dir(tmp / "cold-cache"):  # warm from here on
            figures["one_worker"] = timed_regress(args.dirs, tmp / "one", "--workers", "1")
            figures["pool"] = timed_regress(args.dirs, tmp / "pool", "--workers", str(cores))
            figures["cluster_1_worker"] = cluster_run(args.dirs, tmp / "cluster-1", 1)
            figures["cluster_2_workers"] = cluster_run(args.dirs, tmp / "cluster-2", 2)
    base = figures["one_worker"]["wall_s"]
    figures["speedup_pool"] = round(base / figures["pool"]["wall_s"], 2)
    figures["speedup_cluster_2_workers"] = round(base / figures["cluster_2_workers"]["wall_s"], 2)
    figures["speedup_cluster_2_over_1_worker"] = round(
        figures["cluster_1_worker"]["wall_s"] / figures["cluster_2_workers"]["wall_s"], 2
    )
    figures["loadavg_after"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(figures))
        return
    print(f"nproc {cores}, load average {figures['loadavg_before']:.1f} before, {figures['loadavg_after']:.1f} after")
    if args.cold:
        print(f"pool, cold synthesis cache   {cold['wall_s']:7.1f} s  ({cold['runs']} runs)")
    print(f"pool, 1 worker, warm cache    {base:7.1f} s")
    print(
        f"pool, {cores} workers               {figures['pool']['wall_s']:7.1f} s  "
        f"speed-up {figures['speedup_pool']:.2f}x"
    )
    print(f"LocalCluster, 1 worker        {figures['cluster_1_worker']['wall_s']:7.1f} s")
    print(
        f"LocalCluster, 2 workers       {figures['cluster_2_workers']['wall_s']:7.1f} s  speed-up "
        f"{figures['speedup_cluster_2_workers']:.2f}x over the 1-worker pool, "
        f"{figures['speedup_cluster_2_over_1_worker']:.2f}x over the 1-worker cluster"
    )


if __name__ == "__main__":
    main()
