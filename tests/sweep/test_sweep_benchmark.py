"""benchmarks/sweep.py runs at a tiny size and reports what it measured; its ratios are not judged here (a
benchmark is not a timed test)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_sweep_benchmark_runs_small_with_json():
    command = [sys.executable, str(ROOT / "benchmarks" / "sweep.py"), "--json", "--members", "4", "--repeats", "1"]
    command += ["--parts", "bar", "memory"]
    done = subprocess.run(command, check=False, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    bar = out["bar"]
    # the sweep and its peer ran the same lanes: 4 members x 3 controllers x paper-fig5's 10 s
    assert bar["sweep"]["member_seconds"] == bar["batch_engine"]["member_seconds"] == 4 * 3 * 10.0
    expected = bar["sweep"]["member_seconds_per_wall_second"] / bar["batch_engine"]["member_seconds_per_wall_second"]
    assert abs(out["throughput_vs_batch_engine"] - expected) < 1e-3
    assert bar["sweep"]["design_s"] > 10 * bar["sweep_designs_cached"]["design_s"]  # the first one designed
    assert [r["members"] for r in out["memory"]["runs"]] == [1, 4]
    assert all(r["peak_rss_mb"] >= r["rss_before_sweep_mb"] > 50 for r in out["memory"]["runs"])
    assert "regress" not in out and "dask" not in out


def test_sweep_benchmark_refuses_a_partial_record():
    command = [sys.executable, str(ROOT / "benchmarks" / "sweep.py"), "--record", "--parts", "bar"]
    done = subprocess.run(command, check=False, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "--record" in done.stderr.splitlines()[-1]
