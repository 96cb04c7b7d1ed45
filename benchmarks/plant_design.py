"""Plant-wide synthesis for seven stands, measured against the six isolated designs of the same family:

    .venv/bin/python benchmarks/plant_design.py [--json] [--record] [--live-seconds S] [--scan]

* **synthesis**: on each shipped schedule (seven stands, a 43-state coupled model), with an empty design
  cache, the wall time of the plant-wide design of each criterion (``plant-hinf``, ``plant-h2hinf``) and, as
  the peer in the same run, of the six isolated designs of the same family; the ratio is what is compared.
* **live**: the live mill rolling in real time (a null bus: no network) while a coil change to
  ``plant-ismc-h2hinf`` is synthesised in its design process (cold cache, a schedule it has not designed);
  the pacing lag of the blocks while the design runs against the same number of blocks just before it,
  with the design process at the server's priority and at ``DESIGN_NICENESS``, alternately.
* ``--scan``: the option ``plant_gamma_max_factor`` (``ControllerOptions``): on each shipped schedule, with
  and without the speed cascade, the coupled norm of the plant-wide mixed design at several factors against
  that of the six isolated mixed designs on the same coupled mill, and the coupled gamma* against one
  looper's.

``--record`` writes the figures to docs/measurements/plant_design.json, from which ``make docs`` renders the
README's table.
"""

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ["MILLSIM_CACHE_DIR"] = tempfile.mkdtemp(prefix="millsim-bench-plant-")  # cold: every design is made

import millsim.control.hinf  # noqa: E402, F401 - cvxpy loaded before the first timing, as in a warm design process
from millsim.control.base import ControllerOptions  # noqa: E402 - after the path insert and the cache
from millsim.control.coupled import coupled_model  # noqa: E402
from millsim.control.plantwide import coupled_gamma, design_plant  # noqa: E402
from millsim.physics.trim import trim_mill  # noqa: E402
from millsim.runner import compare_controllers, design_looper  # noqa: E402
from millsim.scenario import load_scenario  # noqa: E402
from millsim.schedule import load_schedule, to_params  # noqa: E402
from services.docs.measurements import write_measurement  # noqa: E402
from services.live.coils import DESIGN_NICENESS  # noqa: E402

SCHEDULES = ("paper-table2", "thin", "medium", "thick")
CRITERIA = ("hinf", "h2hinf")
SCAN_FACTORS = (1.5, 1.8, 1.9, 2.0, 2.4)
LAG_LIMIT_MS = 10.0


def synthesis_times() -> dict:
    """Per schedule and criterion: the plant-wide design's wall time and the six isolated designs' in total."""
    out = {}
    for name in SCHEDULES:
        p = to_params(load_schedule(ROOT / "schedules" / f"{name}.yaml"))
        coupled = coupled_model(p, trim_mill(p))
        for criterion in CRITERIA:
            t0 = time.perf_counter()
            for n in p.looper_numbers:
                design_looper(p, n, criterion)
            isolated_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            design_plant(coupled, criterion)
            plant_s = time.perf_counter() - t0
            out[f"{name}/{criterion}"] = {
                "states": len(coupled.model.states),
                "plant_s": round(plant_s, 2),
                "isolated_six_s": round(isolated_s, 2),
                "ratio": round(plant_s / isolated_s, 2),
            }
            print(f"  {name:12s} plant-{criterion:7s} {plant_s:6.2f} s, six isolated {isolated_s:5.2f} s", flush=True)
    return out


class _NullBus:
    """The live mill's publisher, publishing nowhere: the benchmark measures pacing, not the network."""

    def publish(self, key, payload) -> bool:
        return True

    def publish_event(self, t, kind, detail, **fields) -> bool:
        return True

    def stats(self) -> dict:
        return {"published": 0, "dropped": 0, "failed": 0, "queue_depth": 0}


def live_stall(seconds_before: float, niceness: int, sigma_offset_mpa: float) -> dict:
    """The pacing lag while a plant-wide coil change is designed in a design process of ``niceness``, against
    the same number of blocks before it. The next coil is thick.yaml with every tension reference moved by
    ``sigma_offset_mpa``: a model no design was made for, so the design is cold."""
    from services.live.coils import CoilPlan, DesignPool, design_coil
    from services.live.config import LiveConfig
    from services.live.mill import LiveMill
    from services.live.pacing import tune_for_real_time
    from services.schedule_store import ScheduleStore

    store = ScheduleStore(None)
    first = store.add_file(ROOT / "schedules" / "paper-table2.yaml")
    document = yaml.safe_load((ROOT / "schedules" / "thick.yaml").read_text())
    document["name"] = f"thick-{sigma_offset_mpa:g}"
    for looper in document["loopers"]:
        looper["sigma_ref_mpa"] += sigma_offset_mpa
    second = store.add(document)
    pool = DesignPool(niceness=niceness)
    config = LiveConfig(mill="bench", block_periods=5, record_every=10, archive_dir=None, lag_window=200_000)
    mill = LiveMill(config, _NullBus(), pool)
    try:
        pool.warm.result(timeout=120)
        mill.install_coil(design_coil(CoilPlan(first.schedule, first.id, first.document, "ismc-hinf")))
        tune_for_real_time()
        mill.start()
        time.sleep(seconds_before)
        count_before = mill.lag.count
        t0 = time.perf_counter()
        mill.request_coil(CoilPlan(second.schedule, second.id, second.document, "plant-ismc-h2hinf"))
        while (mill.state().get("schedule") or {}).get("name") != second.schedule.name:
            time.sleep(0.05)
        design_s = time.perf_counter() - t0
        lags = mill.lag.values_s() * 1e3
        during, before = lags[count_before - mill.lag.count :], lags[: count_before - mill.lag.count]
        before = before[-during.size :]
    finally:
        mill.close()
        pool.shutdown()
    summary = lambda a: {
        "p50_ms": round(float(np.percentile(a, 50)), 2),
        "p99_ms": round(float(np.percentile(a, 99)), 2),
        "max_ms": round(float(a.max()), 2),
        "blocks_over_10ms": int((a > LAG_LIMIT_MS).sum()),
        "blocks": int(a.size),
    }
    return {
        "niceness": niceness,
        "design_and_switch_s": round(design_s, 1),
        "during_design": summary(during),
        "before": summary(before),
    }


def gamma_max_scan() -> dict:
    """The plant-wide mixed design's coupled norm at several ``plant_gamma_max_factor`` values, against the six
    isolated mixed designs' on the same coupled mill, with and without the cascade."""
    out = {}
    for name in SCHEDULES:
        p = to_params(load_schedule(ROOT / "schedules" / f"{name}.yaml"))
        isolated = [design_looper(p, n, "h2hinf") for n in p.looper_numbers]
        looper_gamma_opt = min(c.gamma_opt for c in isolated)
        for cascade in (False, True):
            coupled = coupled_model(p, trim_mill(p), cascade)
            reference = coupled_gamma(coupled, coupled.gain([c.K for c in isolated]))
            row = {"isolated_designs_gamma": round(reference, 3)}
            for factor in SCAN_FACTORS:
                s = design_plant(coupled, "h2hinf", replace(ControllerOptions(), plant_gamma_max_factor=factor))
                row[f"factor_{factor:g}"] = round(s.gamma / reference, 3)
            row["coupled_gamma_opt_per_looper_gamma_opt"] = round(s.gamma_opt / looper_gamma_opt, 3)
            out[f"{name}/{'cascade' if cascade else 'no cascade'}"] = row
            print(f"  {name:12s} cascade={cascade!s:5s} {row}", flush=True)
    return out


def plantwide_paper_scan() -> dict:
    """On plantwide-paper, ``plant-ismc-h2hinf`` at each factor against the isolated ``ismc-hinf`` designs (what
    issue 14 measured against): the worst ratio over the loopers of theta rms and sigma rms, looper 1's theta
    peak."""
    path = ROOT / "schedules" / "scenarios" / "plantwide-paper.yaml"
    scenario = load_scenario(path)
    schedule = load_schedule(ROOT / "schedules" / scenario.schedule)
    kpis = lambda name, options: compare_controllers(
        scenario.model_copy(update={"controllers": [name]}), schedule, options
    )["results"][name]["loopers"]
    today = kpis("ismc-hinf", ControllerOptions())
    out = {}
    for factor in SCAN_FACTORS:
        plant = kpis("plant-ismc-h2hinf", replace(ControllerOptions(), plant_gamma_max_factor=factor))
        worst = lambda key, plant=plant: round(max(plant[n][key] / today[n][key] for n in plant), 3)
        out[f"factor_{factor:g}"] = {
            "worst_theta_rms_per_ismc_hinf": worst("theta_rms_deg"),
            "worst_sigma_rms_per_ismc_hinf": worst("sigma_rms_mpa"),
            "looper_1_theta_peak_deg": round(plant["1"]["theta_peak_deg"], 3),
        }
        print(f"  plantwide-paper factor {factor:g}: {out[f'factor_{factor:g}']}", flush=True)
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--record", action="store_true", help="write docs/measurements/plant_design.json")
    parser.add_argument("--live-seconds", type=float, default=12.0, help="rolling before the coil change, s")
    parser.add_argument("--live-runs", type=int, default=3, help="coil changes at each design niceness")
    parser.add_argument("--scan", action="store_true", help="also scan plant_gamma_max_factor")
    args = parser.parse_args(argv)
    print("synthesis (cold cache):", flush=True)
    figures = {"synthesis": synthesis_times()}
    print("live mill while a plant-wide coil is designed (cold cache, a schedule not designed yet):", flush=True)
    # alternating, so that both settings see the same spells of a shared machine
    settings = [(0, DESIGN_NICENESS)[i % 2] for i in range(2 * args.live_runs)]
    figures["live"] = [live_stall(args.live_seconds, niceness, 0.01 * (i + 1)) for i, niceness in enumerate(settings)]
    for row in figures["live"]:
        print(f"  {row}", flush=True)
    if args.scan:
        print("plant_gamma_max_factor scan (plant-wide coupled norm / isolated designs' coupled norm):", flush=True)
        figures["gamma_max_scan"] = gamma_max_scan()
        figures["gamma_max_scan_plantwide_paper"] = plantwide_paper_scan()
    if args.json:
        print(json.dumps(figures))
    if args.record:
        print(f"recorded {write_measurement(ROOT, 'plant_design', figures)}")


if __name__ == "__main__":
    main()
