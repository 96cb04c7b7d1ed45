"""Running a scenario: schedule -> trim -> linearise -> synthesise -> simulate, as plain function calls.

``run_scenario`` is the one function every executor calls (CLI, job pool, Dask, regression), so a run
with the same scenario, schedule, controller set and seed gives the same result wherever it runs.
"""

import hashlib
import pickle
from collections.abc import Callable, Mapping
from dataclasses import replace

import numpy as np

from millsim.control.base import (
    ControllerOptions,
    LooperController,
    check_controller_name,
    design_controller,
    is_plant_wide,
)
from millsim.control.cache import remembered
from millsim.control.coupled import coupled_model
from millsim.control.plantwide import criterion_of, plant_controllers
from millsim.errors import MillsimError, ScenarioError
from millsim.kpi import mean_kpis, run_kpis
from millsim.params import MillParams
from millsim.physics.linearize import LinearModel, looper_model
from millsim.physics.trim import isolated_looper, trim_mill
from millsim.scenario import CoilChange, ControllerSet, Scenario
from millsim.schedule import Schedule, to_params, trimmed_params
from millsim.setpoint import apply_setpoint
from millsim.signals import DisturbanceTable
from millsim.sim import kernel
from millsim.sim.engine import STATUS_NAMES, Block, Simulation
from millsim.sim.result import SimResult
from millsim.units import CM_S, DEG, KNM, MPA

BLOCK_PERIODS = 1000
DEFAULT_OPTIONS = ControllerOptions()  # frozen, so one shared default is safe


def build_mill(scenario: Scenario, schedule: Schedule) -> MillParams:
    """The plant a scenario runs: the whole mill, or the paper's isolated looper when ``looper`` is set."""
    if scenario.looper is None:
        return to_params(schedule)
    p, op = trimmed_params(schedule)
    return isolated_looper(p, scenario.looper, op)


def scenario_options(scenario: Scenario, options: ControllerOptions = DEFAULT_OPTIONS) -> ControllerOptions:
    """``options`` with the design fields the scenario sets (its ``design`` section)."""
    return replace(options, **scenario.design.overrides())


def design_looper(
    p: MillParams, number: int, name: str, options: ControllerOptions = DEFAULT_OPTIONS, cascade: bool = False
) -> LooperController:
    """Controller ``name`` for looper ``number``: synthesised at that looper's own trimmed operating point, or
    for a plant-wide name, that looper's block of the design of every looper on the coupled mill (with the
    speed cascade in its model when ``cascade``)."""
    if is_plant_wide(check_controller_name(name)):
        j = p.looper_index(number)
        return plant_controllers(coupled_model(p, trim_mill(p), cascade), [name] * p.n_loopers, options)[j]
    return design_controller(name, isolated_model(isolated_looper(p, number)), options)


def isolated_model(segment: MillParams) -> LinearModel:
    """The paper's looper model (``looper_model``) of a two-stand ``segment`` at its trim, made once per process
    for each segment's value: the design cache's key is the model itself, so every design of a looper would
    linearise its segment anew (complex-step Jacobians, about 1.5 ms), and the regression designs the same few
    segments hundreds of times."""
    key = "isolated-model:" + hashlib.sha256(pickle.dumps(segment, protocol=pickle.HIGHEST_PROTOCOL)).hexdigest()
    return remembered(key, lambda: _shared_model(segment))


def _shared_model(segment: MillParams) -> LinearModel:
    op = trim_mill(segment)
    model = looper_model(segment, op.x, op.u)
    for a in (model.A, model.B, model.D):
        a.flags.writeable = False  # shared by every design of this segment: none may change it
    return model


def design_loopers(
    p: MillParams, controller_set: ControllerSet, options: ControllerOptions = DEFAULT_OPTIONS, cascade: bool = False
) -> list[LooperController]:
    """One controller per looper: the plant-wide names of the set designed together on the coupled mill (one
    criterion per mill), every other name on its looper's isolated segment."""
    names = check_controller_names([controller_set.for_looper(n) for n in p.looper_numbers])
    plant = {}
    if any(is_plant_wide(name) for name in names):
        plant = plant_controllers(coupled_model(p, trim_mill(p), cascade), names, options)
    return [plant[j] if j in plant else design_looper(p, n, names[j], options) for j, n in enumerate(p.looper_numbers)]


def check_controller_names(names: list[str]) -> list[str]:
    """``names`` (one per looper of a mill), refusing an unknown name and plant-wide designs of two criteria."""
    for name in names:
        check_controller_name(name)
    criterion_of(names)
    return names


def check_events(scenario: Scenario, p: MillParams, coil_schedules: Mapping[str, Schedule] | None = None) -> None:
    """Refuse a scenario whose events name loopers, setpoints, controllers or coils this mill cannot take.

    Events after a coil change are checked against the next coil's mill.
    """
    for i, ev in sorted(enumerate(scenario.events), key=lambda item: item[1].time_s):
        try:
            number = getattr(ev, "looper", None)
            if number is not None:
                p.looper_index(number)
            if ev.kind == "setpoint":
                apply_setpoint(p, ev.looper, _opt(ev.theta_deg, DEG), _opt(ev.sigma_mpa, MPA))
            if ev.kind == "controller":
                check_controller_name(ev.controller)
            if ev.kind == "coil-change":
                p = _next_coil(scenario, p, ev, coil_schedules)
        except MillsimError as exc:
            raise ScenarioError(f"events.{i} ({ev.kind}): {exc}") from None


def _next_coil(scenario: Scenario, p: MillParams, ev: CoilChange, coil_schedules) -> MillParams:
    if not coil_schedules or ev.schedule not in coil_schedules:
        raise ScenarioError(f"schedule '{ev.schedule}' was not given to run_scenario (coil_schedules)")
    nxt = build_mill(scenario, coil_schedules[ev.schedule])
    if nxt.stands.names != p.stands.names:
        raise ScenarioError(
            f"schedule '{ev.schedule}' has stands {', '.join(nxt.stands.names)}, "
            f"this mill has {', '.join(p.stands.names)}"
        )
    return nxt


def _opt(value, scale):
    return None if value is None else value * scale


def run_scenario(
    scenario: Scenario,
    schedule: Schedule,
    controller_set: ControllerSet,
    seed: int | None = None,
    options: ControllerOptions = DEFAULT_OPTIONS,
    progress: Callable[[float], None] | None = None,
    coil_schedules: Mapping[str, Schedule] | None = None,
) -> SimResult:
    """Simulate one scenario under one controller set; divergence ends the run with its status, not an error.

    A coil-change event continues the run on ``coil_schedules[event.schedule]``: a new Simulation at that
    schedule's trim, its samples appended to the ones before.
    """
    p = build_mill(scenario, schedule)
    check_events(scenario, p, coil_schedules)
    options = scenario_options(scenario, options)
    seed = scenario.seed if seed is None else seed
    sim, table = _start_coil(scenario, p, controller_set, options, seed, k0=0)
    n_total = int(round(scenario.duration_s / scenario.control_period_s))
    events = sorted(scenario.events, key=lambda e: e.time_s)
    blocks, dists, log = [], [], []
    for k_stop, event in _segments(events, scenario):
        while sim.k < k_stop and sim.status == kernel.OK:
            k1 = min(k_stop, sim.k + BLOCK_PERIODS)
            dist = table.block(sim.k, k1)
            block = sim.advance(dist)
            blocks.append(block)
            dists.append(dist[block.k - (k1 - dist.shape[0])])
            if progress:
                progress(sim.k / n_total)
        if sim.status != kernel.OK:
            break
        if event is not None and event.kind == "coil-change":
            assert coil_schedules is not None  # check_events refused a coil change without them
            p = build_mill(scenario, coil_schedules[event.schedule])
            engine_s = sim.engine_s
            sim, table = _start_coil(scenario, p, controller_set, options, seed, k0=sim.k)
            sim.engine_s = engine_s  # the run's engine time, over its coils
            log.append({"t_s": sim.t_s, **event.model_dump()})
        elif event is not None:
            log.append(apply_event(sim, event, options))
    return assemble_result(sim, blocks, dists, log)


def _start_coil(
    scenario: Scenario, p: MillParams, controller_set: ControllerSet, options: ControllerOptions, seed: int, k0: int
) -> tuple[Simulation, DisturbanceTable]:
    """A Simulation of mill ``p`` at its trim whose clock starts at period ``k0``, and its disturbances."""
    sim = Simulation(
        p,
        design_loopers(p, controller_set, options, scenario.speed_cascade),
        period_s=scenario.control_period_s,
        substeps=scenario.substeps,
        cascade=scenario.speed_cascade,
        record_every=scenario.record_every,
        control_delay_periods=scenario.control_delay_periods,
    )
    sim.k = k0
    return sim, DisturbanceTable(scenario, p, sim.op, seed)


def event_period(event, scenario: Scenario) -> int:
    """The control period at which a run of ``scenario`` applies ``event`` (at the end at the latest)."""
    n_total = int(round(scenario.duration_s / scenario.control_period_s))
    return min(n_total, int(round(event.time_s / scenario.control_period_s)))


def _segments(events, scenario: Scenario):
    """(period index to run up to, event to apply there) pairs, ending with the end of the run."""
    for ev in events:
        yield event_period(ev, scenario), ev
    yield int(round(scenario.duration_s / scenario.control_period_s)), None


def apply_event(sim: Simulation, ev, options) -> dict:
    """Apply a scenario event (not a coil change) to ``sim``; the entry of the run's event log."""
    if ev.kind == "setpoint":
        sim.set_setpoint(ev.looper, _opt(ev.theta_deg, DEG), _opt(ev.sigma_mpa, MPA))
    elif ev.kind == "controller":
        cascade = bool(sim.bank.cascade[0])  # the loop as it is now: the cascade may have been switched by an event
        sim.switch_controller(ev.looper, design_looper(sim.params, ev.looper, ev.controller, options, cascade))
    elif ev.kind == "angle-sensor-loss":
        sim.lose_angle_sensor(ev.looper)
    elif ev.kind == "tension-meter-bias":
        sim.bias_tension_meter(ev.looper, ev.bias_mpa * MPA)
    elif ev.kind == "asr-saturation":
        sim.limit_speed_correction(ev.looper, ev.speed_correction_limit_m_s)
    elif ev.kind == "speed-cascade":
        sim.set_cascade(ev.enabled)
    return {"t_s": sim.t_s, **ev.model_dump()}


def assemble_result(sim: Simulation, blocks: list[Block], dists: list[np.ndarray], log: list[dict]) -> SimResult:
    """The SimResult of a run from its Blocks, the disturbances at their samples and its event log."""
    lay, p = sim.layout, sim.params
    cat = lambda attr: np.concatenate([getattr(b, attr) for b in blocks]) if blocks else np.empty((0,))
    x, u, d = cat("x"), cat("u"), np.concatenate(dists)
    w = np.stack([d[:, lay.w_omega] / KNM, d[:, lay.w_xi] / CM_S], axis=-1)
    status = STATUS_NAMES[sim.status]
    message = "" if status == "ok" else f"{status} at t = {sim.t_s:.3f} s"
    return SimResult(
        t_s=cat("k") * sim.period_s,
        theta_rad=x[:, lay.theta],
        omega_rad_s=x[:, lay.omega],
        sigma_pa=x[:, lay.sigma],
        torque_nm=x[:, lay.torque],
        speed_m_s=x[:, lay.speed],
        torque_ref_nm=u[:, lay.torque_ref],
        speed_ref_m_s=u[:, lay.speed_ref],
        u0=cat("u0"),
        u1=cat("u1"),
        s=cat("s"),
        theta_ref_rad=cat("theta_ref"),
        sigma_ref_pa=cat("sigma_ref"),
        speed_ff_m_s=cat("speed_ff"),
        torque_ff_nm=cat("torque_ff"),
        w_paper=w,
        looper_numbers=p.looper_numbers,
        stand_names=p.stands.names,
        controllers={n: c.name for n, c in zip(p.looper_numbers, sim.controllers)},
        status=status,
        message=message,
        events=log,
        engine_s=sim.engine_s,
    )


def seeds_of(scenario: Scenario) -> list[int]:
    return list(scenario.seeds) if scenario.seeds else [scenario.seed]


def compare_controllers(
    scenario: Scenario,
    schedule: Schedule,
    options: ControllerOptions = DEFAULT_OPTIONS,
    keep_results: bool = False,
    coil_schedules: Mapping[str, Schedule] | None = None,
    progress: Callable[[float], None] | None = None,
    on_result: Callable[[ControllerSet, int, SimResult], None] | None = None,
) -> dict:
    """Every controller set of a scenario, KPIs averaged over its noise seeds: the ``simulate --json`` report.

    Peaks of a noisy run depend on the realisation; the mean over the listed seeds is what is compared.
    ``progress(fraction)`` hears of the whole comparison as it runs; ``on_result(controller_set, seed,
    result)`` of each run as soon as it ends (a batch run archives it there).
    """
    seeds = seeds_of(scenario)
    controller_sets = scenario.controller_sets()
    n_runs = len(controller_sets) * len(seeds)
    report: dict = {"scenario": scenario.name, "results": {}}
    runs = {}
    for i, controller_set in enumerate(controller_sets):
        results = []
        for k, seed in enumerate(seeds):
            done = i * len(seeds) + k
            run_progress = None if progress is None else lambda f, done=done: progress((done + f) / n_runs)
            result = run_scenario(
                scenario, schedule, controller_set, seed, options, progress=run_progress, coil_schedules=coil_schedules
            )
            if on_result is not None:
                on_result(controller_set, seed, result)
            results.append(result)
        runs[controller_set.label] = results
        report["results"][controller_set.label] = _mean_report(results, scenario.window_start_s(), seeds)
    if keep_results:
        report["_runs"] = runs
    return report


def _mean_report(results: list[SimResult], window_start_s: float, seeds: list[int]) -> dict:
    failed = [r for r in results if not r.ok]
    entry = mean_kpis([run_kpis(r, window_start_s) for r in results])
    entry.update(
        {
            "seeds": seeds,
            "status": "ok" if not failed else failed[0].status,
            "message": failed[0].message if failed else "",
        }
    )
    return entry
