"""Benchmark tables, rendered from the measurements the benchmarks record (``--record``)."""

from pathlib import Path

import numpy as np

from services.docs.markdown import Section, table
from services.docs.measurements import provenance, read_measurement


def engine_section(root: Path) -> Section:
    def render() -> str:
        doc = read_measurement(root, "engine")
        f = doc["figures"]
        sizes = list(f["rtf_batch"])
        per = lambda d, unit="×": " / ".join(f"{d[n]:g}{unit}" for n in sizes)
        rows = [
            ["one 60 s plant-wide run, six ismc-hinf loopers, 1 ms control (`rtf_single`)", f"{f['rtf_single']:g}×"],
            [f"batch of {' / '.join(sizes)}, aggregate (`rtf_batch`)", per(f["rtf_batch"])],
            [f"µs per member-period at {' / '.join(sizes)}", per(f["us_per_member_period"], "")],
            [
                "speed-up over solve_ivp of the same closed loop (`speedup_vs_solve_ivp`)",
                f"{f['speedup_vs_solve_ivp']:g}×",
            ],
        ]
        rows += [
            [f"batch of {sizes[-1]} recording one period in {key.rsplit('_', 1)[1]} (`{key}`)", f"{f[key]:g}×"]
            for key in f
            if key.startswith("rtf_batch_100_record_every_")
        ]
        peers = {
            "rtf_batch_100_blocks_kept": "keeping every Block",
            "rtf_batch_100_own_plants": "each member on its own perturbed plant",
            "rtf_batch_100_delay_1": "with one period of computation delay",
        }
        rows += [[f"batch of {sizes[-1]} {what} (`{key}`)", f"{f[key]:g}×"] for key, what in peers.items() if key in f]
        rows += [
            [
                "outside the clock: disturbance tables (µs per period), compile or cache load (s)",
                f"{f['outside_the_clock']['disturbance_table_us_per_period']:g} µs, "
                f"{f['outside_the_clock']['compile_or_load_s']:g} s",
            ],
        ]
        return table(["figure", "measured"], rows) + "\n\n" + provenance(doc)

    return Section("bench:engine", render)


def console_bench_section(root: Path) -> Section:
    """``benchmarks/live.py --console-clients 10 --record``: the mill's lag without and with the console's clients."""

    def render() -> str:
        doc = read_measurement(root, "live-console")
        f, c = doc["figures"], doc["figures"]["console"]
        lag = lambda d: f"{d['p50']:.2f} / {d['p99']:.2f} / {d['max']:.1f}"
        cpu = c["mill_process_cpu"]
        rows = [
            ["no console client", lag(c["lag_ms_none"]), f"{cpu['none']:.3f}", "—", "—"],
            [
                f"{c['clients']} clients, {c['stalled_clients']} of them stalled",
                lag(c["lag_ms_clients"]),
                f"{cpu['clients']:.3f}",
                ", ".join(f"{v:g}" for v in c["reader_frames_per_s"]),
                ", ".join(str(v) for v in c["stalled_dropped_frames"]),
            ],
        ]
        headers = ["phase", "lag p50 / p99 / max (ms)", "CPU of the mill's process (cores)"]
        headers += ["frames/s of the slowest reader", "frames the stalled one lost"]
        paired = c["paired_p99_ratios"]
        load = f["load_average_1min"]
        return (
            table(headers, rows)
            + f"\n\nlag p99 with the clients / without: **{c['lag_p99_ratio']:.3f}** over all phases, "
            + f"median {float(np.median(paired)):.3f} of the rounds' ratios ({', '.join(f'{r:g}' for r in paired)}); "
            + "bar: at most 1.2. "
            + f"{c['rounds']} rounds of {c['phase_s']:g} s each way, {c['frame_rate_hz']:g} frames/s per browser, "
            + f"telemetry at {f['telemetry_rate_hz']:g} Hz; the clients' own process used "
            + f"{c['client_process_cpu']:.3f} cores. The bare peer's p99 over the run: "
            + f"{f['bare_pacer_lag_ms']['p99']:.2f} ms; load average {load['start']:.1f} at the start, "
            + f"{load['end']:.1f} at the end (other work on this 2-core machine).\n\n"
            + provenance(doc)
        )

    return Section("bench:live-console", render)


def live_bench_section(root: Path) -> Section:
    """``benchmarks/live.py --record``: the live mill's lag, drops and loss beside a bare pacer in the same run."""

    def render() -> str:
        doc = read_measurement(root, "live")
        f = doc["figures"]
        lag, bare = f["lag_ms"], f["bare_pacer_lag_ms"]
        steal = "—" if f["steal_fraction"] is None else f"{100 * f['steal_fraction']:.0f} %"
        loss = f["subscriber_loss_fraction"]
        rows = [
            [
                f"live mill, {f['loopers']} loopers + stands at {f['telemetry_rate_hz']:g} Hz, {f['seconds']:.0f} s",
                f"{lag['p50']:.2f} / {lag['p99']:.2f} / {lag['max']:.1f}",
                f"{f['blocks_over_10ms']} of {f['blocks']}",
                f"{f['dropped']} of {f['published'] + f['dropped']}",
                "—" if loss is None else f"{100 * loss:.3f} %",
            ],
            [
                "bare pacer (sleeps to the same deadlines)",
                f"{bare['p50']:.2f} / {bare['p99']:.2f} / {bare['max']:.1f}",
                f"{bare['blocks_over_10ms']}",
                "—",
                "—",
            ],
        ]
        headers = ["process", "lag p50 / p99 / max (ms)", "blocks over 10 ms", "samples dropped", "subscriber loss"]
        load = f["load_average_1min"]
        return (
            table(headers, rows)
            + f"\n\nHypervisor steal {steal} of the CPUs' time; load average {load['start']:.1f} at the start, "
            + f"{load['end']:.1f} at the end.\n\n"
            + provenance(doc)
        )

    return Section("bench:live", render)


def plant_design_bench_section(root: Path) -> Section:
    """``benchmarks/plant_design.py --record``: synthesis times against the isolated designs, the live mill's lag
    while a plant-wide coil is designed."""

    def render() -> str:
        doc = read_measurement(root, "plant_design")
        f = doc["figures"]
        rows = [
            [
                key.split("/")[0],
                f"`plant-{key.split('/')[1]}`",
                f"{v['plant_s']:g} s",
                f"{v['isolated_six_s']:g} s",
                f"{v['ratio']:g}×",
            ]
            for key, v in f["synthesis"].items()
        ]
        synthesis = table(["schedule", "design", "plant-wide, 43 states", "six isolated, 7 states", "ratio"], rows)
        rows = []
        for niceness in sorted({run["niceness"] for run in f["live"]}):
            runs = [run for run in f["live"] if run["niceness"] == niceness]
            design_s = ", ".join(f"{run['design_and_switch_s']:g}" for run in runs)
            rows.append([f"niceness {niceness}, while it designs ({design_s} s)", _lag_cells(runs, "during_design")])
            rows.append([f"niceness {niceness}, as many blocks just before", _lag_cells(runs, "before")])
        stall = table(["design process", "pacing lag (ms): p99 of each run; max of all; blocks"], rows)
        return synthesis + "\n\n" + stall + "\n\n" + provenance(doc)

    return Section("bench:plant-design", render)


def _lag_cells(runs: list[dict], window: str) -> str:
    """The p99 of each run, the largest lag of all, and the blocks over 10 ms of all, in one cell."""
    p99 = ", ".join(f"{run[window]['p99_ms']:g}" for run in runs)
    over, blocks = (sum(run[window][k] for run in runs) for k in ("blocks_over_10ms", "blocks"))
    return f"p99 {p99}; max {max(run[window]['max_ms'] for run in runs):g}; {over} of {blocks} over 10 ms"


def _second_half_trend_per_h(samples: list[dict], key: str) -> float:
    """Least-squares slope of a soak sample series over the second half of the run, per hour: what is left of
    a growth once the warm-up (designs, kernels, the archive folder filling to its limit) is over."""
    half = samples[-1]["t_s"] / 2
    t, y = np.array([(s["t_s"], s[key]) for s in samples if s["t_s"] >= half], dtype=float).T
    return float(np.polyfit(t / 3600.0, y, 1)[0])


def soak_section(root: Path) -> Section:
    """The soak benchmark's figures (``benchmarks/soak.py --record``)."""

    def render() -> str:
        doc = read_measurement(root, "soak")
        f = doc["figures"]
        churn = f["churn"]
        grown = lambda key, unit: (
            f"{f[key]['after_warm_up']:g} → {f[key]['end']:g} {unit} (max {f[key]['max']:g}; "
            f"trend {f[key]['trend_per_h']:+g} {unit}/h)"
        )
        rows = [
            ["minutes under churn", f"{f['minutes']:g}"],
            [
                "churn",
                f"{churn['coil_changes']} coil changes, {churn['setpoints']} setpoints, {churn['runs']} runs, "
                f"{churn['subscribers']} subscribers, {churn['hostile']} hostile inputs",
            ],
            [
                "lag p50 / p99 / max (ms), the mill's own, per-minute windows",
                f"{f['lag_p50_ms']:.2f} / {f['lag_p99_ms_median']:.2f} (worst {f['lag_p99_ms_worst']:.1f}) "
                f"/ {f['lag_max_ms']:.1f}",
            ],
            [
                "lag p50 / p99 / max (ms) of a bare process sleeping to 5 ms deadlines meanwhile",
                f"{f['peer_lag_p50_ms']:.2f} / {f['peer_lag_p99_ms']:.2f} / {f['peer_lag_max_ms']:.1f}",
            ],
            ["samples dropped (fraction)", f"{f['samples_dropped']} ({f['drop_fraction']:.2g})"],
            ["server RSS after 2 min → end", grown("server_rss_mb", "MB")],
            ["RSS with its children", grown("family_rss_mb", "MB")],
            ["open files of the server", grown("open_files", "")],
            [
                "trend over the second half of the run (server RSS, with children, open files), per hour",
                " / ".join(
                    f"{_second_half_trend_per_h(f['samples'], key):+.3g}"
                    for key in ("server_rss_mb", "family_rss_mb", "open_files")
                ),
            ],
            ["archive folder at the end (segments of 300 s, pruned at 200 MB)", f"{f['archive_mb_end']:g} MB"],
            ["5xx answers; exit after SIGTERM", f"{churn['errors_5xx']}; {f['exit_code']} in {f['stop_s']:g} s"],
        ]
        return table(["figure", "measured"], rows) + "\n\n" + provenance(doc)

    return Section("bench:soak", render)


def sweep_bench_section(root: Path) -> Section:
    """``benchmarks/sweep.py --record``: the bar sweep against the bare batch engine, memory at two sizes, the
    pool against Dask."""

    def render() -> str:
        doc = read_measurement(root, "sweep")
        f = doc["figures"]
        bar, memory, dask = f["bar"], f["memory"], f["dask"]
        small, large = memory["runs"][0], memory["runs"][-1]
        walls = dask["wall_s"]
        rows = [
            [
                f"the bar sweep: {bar['members']} members of paper-fig5's looper (±20 % K, ±30 % E) × "
                f"{', '.join(bar['controllers'])}, in one process, report included: member-seconds per wall second",
                _sweep_cell(bar["sweep"]),
            ],
            ["the same sweep again, on the design cache it left", _sweep_cell(bar["sweep_designs_cached"])],
            [
                "the bare batch engine on the same lanes, in the same blocks (only the advances clocked)",
                f"{bar['batch_engine']['member_seconds_per_wall_second']:g} ({bar['batch_engine']['engine_s']:g} s)",
            ],
            [
                "`throughput_vs_batch_engine` (bar: at least 0.7), with the designs cached",
                f"{_against_bar(f['throughput_vs_batch_engine'], at_least=0.7)}, "
                f"{f['throughput_vs_batch_engine_designs_cached']:g}",
            ],
            [
                "the same two up to the KPIs, before the report is drawn (design, sampling and reduction against "
                "the engine, as the issue counts them)",
                f"{bar['throughput_before_report']:g}, {bar['throughput_before_report_designs_cached']:g}",
            ],
            [
                f"peak RSS of {small['members']} / {large['members']} members, each in a fresh process "
                "(`peak_rss_ratio`, bar: at most 1.2)",
                f"{_against_bar(f['peak_rss_ratio'], at_most=1.2)}: {small['peak_rss_mb']:g} / "
                f"{large['peak_rss_mb']:g} MB, {small['rss_before_sweep_mb']:g} / {large['rss_before_sweep_mb']:g} MB "
                "before the sweep",
            ],
            [
                f"{dask['members']} members on the process pool of 2 / a LocalCluster of 1 / of 2 workers (wall)",
                f"{walls['pool_2_workers']:g} / {walls['dask_1_worker']:g} / {walls['dask_2_workers']:g} s",
            ],
            [
                "`dask_2_vs_1_worker`; every member's KPIs the same on all three",
                f"**{f['dask_2_vs_1_worker']:g}×**; {'yes' if f['kpis_identical'] else '**no**'}",
            ],
        ]
        return table(["figure", "measured"], rows) + "\n\n" + _load_line(f) + " " + provenance(doc)

    return Section("bench:sweep", render)


def _sweep_cell(s: dict) -> str:
    parts = ", ".join(
        f"{what} {s[key]:g} s"
        for what, key in (
            ("design", "design_s"),
            ("engine", "engine_s"),
            ("disturbances", "disturbances_s"),
            ("KPI reduction", "reduction_s"),
            ("report", "report_s"),
        )
    )
    return f"{s['member_seconds_per_wall_second']:g} ({parts} of {s['wall_s']:g} s)"


def _against_bar(value: float, at_least: float | None = None, at_most: float | None = None) -> str:
    """A figure in bold, and whether it meets its bar."""
    met = (at_least is None or value >= at_least) and (at_most is None or value <= at_most)
    return f"**{value:g}** ({'met' if met else '**not met**'})"


def _load_line(figures: dict) -> str:
    return f"Load average {figures['load_average_1min']['start']:.1f} at the start (a shared machine)."


def regress_bench_section(root: Path) -> Section:
    """The nightly regression's wall time against its runs' engine time (``benchmarks/sweep.py --record``)."""

    def render() -> str:
        doc = read_measurement(root, "sweep")
        f = doc["figures"]
        r = f["regress"]
        cold, warm = r["cold"], r["warm"]
        both = lambda key, fmt="{:g}": [fmt.format(cold[key]), fmt.format(warm[key])]
        rows = [
            ["wall time, `millsim regress` end to end (s)", *both("wall_s")],
            ["of which the designs and the runs (s)", *both("batch_s")],
            ["engine time of the runs, summed over the workers (s)", *both("engine_s")],
            [
                "wall / engine (`regress_wall_over_engine`, bar: at most 2)",
                f"{r['regress_cold_wall_over_engine']:g}",
                _against_bar(r["regress_wall_over_engine"], at_most=2.0),
            ],
            ["runs passing their baselines", *(f"{c['runs_passed']} of {c['runs']}" for c in (cold, warm))],
        ]
        return (
            table(["", "empty design cache", "the cache it left"], rows)
            + f"\n\n{warm['scenarios']} scenarios on the {warm['executor']}. "
            + _load_line(f)
            + " "
            + provenance(doc)
        )

    return Section("bench:regress", render)
