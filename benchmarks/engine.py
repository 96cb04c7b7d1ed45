"""Engine speed against a straightforward solve_ivp of the same closed loop, on one core.

Measures, in one run of this script:

* ``rtf_single``: the real-time factor (simulated seconds per wall second) of one 60 s plant-wide run,
  six ismc-hinf loopers, 1 ms control, RK4 one step per period, the disturbances of
  schedules/scenarios/plantwide-paper.yaml, advanced in the runner's blocks of 1000 periods and
  recorded as the scenario says (every period);
* ``rtf_batch``: the aggregate real-time factor (member-seconds per wall second) of
  ``BatchSimulation`` with N = 1, 10, 100 members (seeds 1..N, so different disturbances), over a
  shorter horizon (``--batch-seconds``), recording every period and dropping each advance's Blocks
  before the next and giving their buffer back (``release_records``), as a consumer that reduces them
  does (so the engine records into the same buffer);
* ``rtf_batch_100_record_every_10`` and ``..._1000``: the batch of 100 again, recording one period in
  ten (as 19 of the 22 nightly scenarios do) and in a thousand, so that the cost of the records
  (memory-bound at N = 100) shows beside the engine's own;
* ``rtf_batch_100_blocks_kept``: the batch of 100 keeping every Block to the end, so that each advance
  records into freshly mapped memory (what a consumer that keeps whole traces pays);
* ``rtf_batch_100_own_plants``: the batch of 100 again, each member rolling its own perturbed mill (as a
  robustness sweep does: deformation resistance +-20 % per stand, Young's modulus +-30 %, looper inertia
  +-15 %, ATR and ASR time constants +-50 %, seeded), under the controllers designed at the nominal one;
* ``rtf_batch_100_delay_1``: the batch of 100 again with one period of computation delay (each command
  waits in a queue of the controller state);
* ``speedup_vs_solve_ivp``: ``rtf_single`` over the real-time factor of
  ``millsim.sim.reference.integrate_reference`` (DOP853, rtol 1e-10, on ``millsim.physics.mill.rhs``,
  the numpy reference of the engine's controllers), timed over ``--peer-seconds`` of the disturbed run
  (from t = 1 s) and scaled.

Only the engine is timed: disturbance tables are sampled beforehand (their cost is printed apart) and
the kernel is compiled (or loaded from numba's cache) before the clocks start. The process is pinned
to one CPU; each figure is the best of ``--repeats`` by wall time (``by_cpu_time`` repeats them by
the process's CPU time, for a shared box). The repeats go round-robin over all the figures, solve_ivp
included, so that the ratios compare runs from the same spells of a machine whose speed drifts (a VM's
did by 1.8x over minutes). ``--json`` prints one line; ``--record`` writes docs/measurements/engine.json,
from which ``make docs`` writes the README's table.

    .venv/bin/python benchmarks/engine.py [--json]
"""

import argparse
import json
import os
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from millsim.physics.trim import trim_mill  # noqa: E402
from millsim.runner import BLOCK_PERIODS, build_mill, design_loopers  # noqa: E402
from millsim.scenario import load_scenario  # noqa: E402
from millsim.schedule import load_schedule  # noqa: E402
from millsim.signals import DisturbanceTable  # noqa: E402
from millsim.sim.batch import BatchMember, BatchSimulation  # noqa: E402
from millsim.sim.engine import Simulation  # noqa: E402
from millsim.sim.reference import integrate_reference, reference_controller  # noqa: E402
from millsim.sweep.perturb import perturbed_schedules  # noqa: E402
from services.docs.measurements import machine, write_measurement  # noqa: E402

SCENARIO = ROOT / "schedules" / "scenarios" / "plantwide-paper.yaml"
SINGLE_SECONDS = 60.0
BATCH_SIZES = (1, 10, 100)
# periods per record in the recording peers: as 19 of the 22 nightly scenarios record, and almost not at all
SPARSE_RECORDINGS = (10, 1000)


def pin_to_one_cpu() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def setup(seconds: float):
    scenario = load_scenario(SCENARIO).model_copy(update={"duration_s": seconds})
    p = build_mill(scenario, load_schedule(ROOT / "schedules" / scenario.schedule))
    controllers = design_loopers(p, scenario.controller_sets()[0])
    return scenario, p, controllers


def make_sim(scenario, p, controllers) -> Simulation:
    return Simulation(
        p,
        controllers,
        period_s=scenario.control_period_s,
        substeps=scenario.substeps,
        cascade=scenario.speed_cascade,
        record_every=scenario.record_every,
    )


class Clocks:
    """Wall and CPU time of what runs inside ``with``, summed over uses (the box may be shared)."""

    def __init__(self):
        self.wall = self.cpu = 0.0

    def __enter__(self):
        self._wall, self._cpu = time.perf_counter(), time.process_time()

    def __exit__(self, *exc):
        self.wall += time.perf_counter() - self._wall
        self.cpu += time.process_time() - self._cpu


def best(runs: list[Clocks]) -> Clocks:
    out = Clocks()
    out.wall, out.cpu = min(r.wall for r in runs), min(r.cpu for r in runs)
    return out


def time_single(scenario, p, controllers, dist) -> Clocks:
    """Times of one run through ``dist`` in the runner's blocks, each Block dropped and its buffer given back
    (the runner keeps its Blocks, and so records into fresh memory: about 3 % slower on this figure)."""
    sim = make_sim(scenario, p, controllers)
    clocks = Clocks()
    with clocks:
        for k0 in range(0, dist.shape[0], BLOCK_PERIODS):
            sim.advance(dist[k0 : k0 + BLOCK_PERIODS])
            sim.release_records()
    assert sim.status == 0 and sim.k == dist.shape[0], "the benchmark run must not diverge"
    return clocks


def batch_inputs(scenario, p, n_members: int, seconds: float) -> tuple[list, list[np.ndarray]]:
    """Disturbance tables of seeds 1..n_members and their blocks over ``seconds`` (sampled once, unclocked)."""
    op = trim_mill(p)
    tables = [DisturbanceTable(scenario, p, op, seed) for seed in range(1, n_members + 1)]
    n_total = int(round(seconds / scenario.control_period_s))
    blocks = [
        np.stack([t.block(k0, min(k0 + BLOCK_PERIODS, n_total)) for t in tables], axis=-1)
        for k0 in range(0, n_total, BLOCK_PERIODS)
    ]
    return tables, blocks


# a robustness sweep's draws (millsim.sweep.perturb, the one way millsim perturbs a plant)
PERTURBED = [
    "stands.*.deformation_resistance_mpa=±20%",
    "stands.*.asr_time_constant_s=±50%",
    "loopers.*.inertia_kg_m2=±15%",
    "loopers.*.atr_time_constant_s=±50%",
    "strip.youngs_modulus_mpa=±30%",
]


def perturbed_mills(scenario, n_members: int) -> list:
    """``n_members`` mills of the scenario's schedule with the sweep's parameters drawn off nominal (seeded)."""
    schedule = load_schedule(ROOT / "schedules" / scenario.schedule)
    return [build_mill(scenario, s) for s in perturbed_schedules(schedule, PERTURBED, n_members, 15)]


def own_plant_inputs(scenario, mills, seconds: float) -> tuple[list, list[np.ndarray]]:
    """Disturbance tables of seeds 1..N, each on its member's mill, and their blocks (as ``batch_inputs``)."""
    tables = [DisturbanceTable(scenario, q, trim_mill(q), seed) for seed, q in enumerate(mills, 1)]
    n_total = int(round(seconds / scenario.control_period_s))
    blocks = [
        np.stack([t.block(k0, min(k0 + BLOCK_PERIODS, n_total)) for t in tables], axis=-1)
        for k0 in range(0, n_total, BLOCK_PERIODS)
    ]
    return tables, blocks


def time_batch(
    scenario,
    p,
    controllers,
    tables,
    blocks,
    record_every: int | None = None,
    keep: bool = False,
    mills=None,
    delay_periods: int = 0,
) -> Clocks:
    """Times of ``BatchSimulation.advance_with`` through ``blocks``; ``record_every`` overrides the scenario's.
    The returned Blocks are dropped at once and their buffer given back, as by a consumer that reduces each
    advance before the next (so the engine writes the same record buffer again), or with ``keep`` all kept
    to the end; ``mills`` gives each member its own plant (default: all roll ``p``); ``delay_periods`` the
    computation delay."""
    mills = mills or [p] * len(tables)
    batch = BatchSimulation(
        [
            BatchMember(q, controllers, t, scenario.speed_cascade, control_delay_periods=delay_periods)
            for q, t in zip(mills, tables)
        ],
        period_s=scenario.control_period_s,
        substeps=scenario.substeps,
        record_every=record_every or scenario.record_every,
    )
    clocks, kept = Clocks(), []
    for dist in blocks:
        with clocks:
            out = batch.advance_with(dist)
        if keep:
            kept.append(out)
        del out
        if not keep:
            batch.release_records()  # nothing of the Blocks is in use: the next advance may write their memory
    assert batch.running.all(), "the benchmark batch must not diverge"
    return clocks


def time_solve_ivp(scenario, p, controllers, dist, seconds: float) -> Clocks:
    """Times of integrate_reference over ``seconds`` from t = 1 s; the peer runs its own first second, untimed
    (its numpy controllers start from a fresh state, not from the kernel's)."""
    start_k = int(round(1.0 / scenario.control_period_s))
    n = int(round(seconds / scenario.control_period_s))
    sim = make_sim(scenario, p, controllers)
    controller = reference_controller(sim)
    integrate_reference(sim, dist[:start_k], controller=controller)
    clocks = Clocks()
    with clocks:
        integrate_reference(sim, dist[start_k : start_k + n], controller=controller)
    return clocks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    parser.add_argument("--record", action="store_true", help="write docs/measurements/engine.json for make docs")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch-seconds", type=float, default=10.0, help="simulated seconds per batch member")
    parser.add_argument("--peer-seconds", type=float, default=1.0, help="simulated seconds of the solve_ivp peer")
    args = parser.parse_args()
    pin_to_one_cpu()

    scenario, p, controllers = setup(SINGLE_SECONDS)
    n_single = int(round(SINGLE_SECONDS / scenario.control_period_s))
    start = time.perf_counter()
    dist = DisturbanceTable(scenario, p, trim_mill(p), scenario.seed).block(0, n_single)
    table_us = (time.perf_counter() - start) / n_single * 1e6

    start = time.perf_counter()
    make_sim(scenario, p, controllers).advance(dist[:10])  # compile, or load numba's cache
    BatchSimulation([BatchMember(p, controllers, DisturbanceTable(scenario, p, trim_mill(p), 1))] * 2).advance(10)
    warmup_s = time.perf_counter() - start

    inputs = {n: batch_inputs(scenario, p, n, args.batch_seconds) for n in BATCH_SIZES}
    mills = perturbed_mills(scenario, BATCH_SIZES[-1])
    own_inputs = own_plant_inputs(scenario, mills, args.batch_seconds)
    cases = {
        "single": lambda: time_single(scenario, p, controllers, dist),
        **{str(n): partial(time_batch, scenario, p, controllers, *inputs[n]) for n in BATCH_SIZES},
        **{
            f"every_{r}": partial(time_batch, scenario, p, controllers, *inputs[BATCH_SIZES[-1]], r)
            for r in SPARSE_RECORDINGS
        },
        "kept": partial(time_batch, scenario, p, controllers, *inputs[BATCH_SIZES[-1]], keep=True),
        "own_plants": partial(time_batch, scenario, p, controllers, *own_inputs, mills=mills),
        "delay_1": partial(time_batch, scenario, p, controllers, *inputs[BATCH_SIZES[-1]], delay_periods=1),
        "peer": lambda: time_solve_ivp(scenario, p, controllers, dist, args.peer_seconds),
    }
    runs = {name: [] for name in cases}
    for _ in range(args.repeats):  # round-robin: every figure samples the same spells of a machine whose speed drifts
        for name, case in cases.items():
            runs[name].append(case())
    timed = {name: best(r) for name, r in runs.items()}
    single, kept, peer = timed["single"], timed["kept"], timed["peer"]
    batches = {str(n): timed[str(n)] for n in BATCH_SIZES}
    rtf_single = SINGLE_SECONDS / single.wall
    batch_rtf = lambda n, clocks: n * args.batch_seconds / clocks.wall
    rtf_batch = {n: batch_rtf(int(n), c) for n, c in batches.items()}
    rtf_peer = args.peer_seconds / peer.wall

    result = {
        "rtf_single": round(rtf_single, 1),
        "rtf_batch": {n: round(v, 1) for n, v in rtf_batch.items()},
        "speedup_vs_solve_ivp": round(rtf_single / rtf_peer, 1),
        "machine": machine(),  # also recorded beside the figures by --record
        "rtf_solve_ivp": round(rtf_peer, 3),
        "us_per_member_period": {n: round(1e3 / v, 3) for n, v in rtf_batch.items()},
        # the same batch of 100 recording one period in 10, and in 1000: what the records cost
        **{
            f"rtf_batch_100_record_every_{r}": round(batch_rtf(BATCH_SIZES[-1], timed[f"every_{r}"]), 1)
            for r in SPARSE_RECORDINGS
        },
        # the same batch of 100 keeping every Block: each advance records into freshly mapped memory
        "rtf_batch_100_blocks_kept": round(batch_rtf(BATCH_SIZES[-1], kept), 1),
        # the same batch of 100, each member on its own perturbed mill
        "rtf_batch_100_own_plants": round(batch_rtf(BATCH_SIZES[-1], timed["own_plants"]), 1),
        # the same batch of 100 with one period of computation delay
        "rtf_batch_100_delay_1": round(batch_rtf(BATCH_SIZES[-1], timed["delay_1"]), 1),
        "by_cpu_time": {
            "rtf_single": round(SINGLE_SECONDS / single.cpu, 1),
            "rtf_batch": {n: round(int(n) * args.batch_seconds / c.cpu, 1) for n, c in batches.items()},
            "rtf_solve_ivp": round(args.peer_seconds / peer.cpu, 3),
        },
        "settings": {
            "single_s": SINGLE_SECONDS,
            "batch_s": args.batch_seconds,
            "solve_ivp_s": f"{args.peer_seconds:g} from t = 1 s, scaled",
            "repeats": f"{args.repeats}, round-robin",
            "record_every": scenario.record_every,
            "one_cpu": hasattr(os, "sched_setaffinity"),
        },
        "outside_the_clock": {
            "disturbance_table_us_per_period": round(table_us, 2),
            "compile_or_load_s": round(warmup_s, 1),
        },
    }
    if args.record:
        write_measurement(ROOT, "engine", {k: v for k, v in result.items() if k != "machine"})
    if args.json:
        print(json.dumps(result))
        return
    print(f"machine: {result['machine']}")
    print(f"one 60 s plant-wide run: {rtf_single:,.0f}x real time ({single.wall / n_single * 1e6:.2f} us per period)")
    for n, v in rtf_batch.items():
        print(f"batch of {n:>3}: {v:,.0f}x real time in aggregate ({1e3 / v:.3f} us per member-period)")
    for r in SPARSE_RECORDINGS:
        sparse_rtf = result[f"rtf_batch_100_record_every_{r}"]
        print(
            f"batch of 100 recording every {r}th period: {sparse_rtf:,.0f}x "
            f"({1e3 / sparse_rtf:.3f} us per member-period; the difference is what recording costs)"
        )
    kept_rtf = result["rtf_batch_100_blocks_kept"]
    print(
        f"batch of 100 keeping every block: {kept_rtf:,.0f}x ({1e3 / kept_rtf:.3f} us per member-period; "
        "each advance's records in fresh memory)"
    )
    own_rtf, delayed_rtf = result["rtf_batch_100_own_plants"], result["rtf_batch_100_delay_1"]
    print(f"batch of 100 with one period of delay: {delayed_rtf:,.0f}x ({1e3 / delayed_rtf:.3f} us per member-period)")
    print(
        f"batch of 100, each member on its own perturbed mill: {own_rtf:,.0f}x "
        f"({1e3 / own_rtf:.3f} us per member-period)"
    )
    print(
        f"solve_ivp peer: {rtf_peer:.3f}x real time ({args.peer_seconds:g} s from t = 1 s, scaled); "
        f"engine speed-up {rtf_single / rtf_peer:,.0f}x"
    )
    print(f"outside the clock: disturbance table {table_us:.2f} us per period, compile/load {warmup_s:.1f} s")
    print(f"by CPU time instead of wall time: {result['by_cpu_time']}")


if __name__ == "__main__":
    main()
