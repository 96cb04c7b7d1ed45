"""The ``millsim`` command. Every refusal is one line on stderr and exit status 2, never a traceback.

The analysis, server, plotting and regression stacks are imported inside the subcommand that needs them:
together they take 1.5-2 s to import (numba, cvxpy, uvicorn, zenoh, matplotlib, dask), so ``millsim archive
info`` or ``schedule check`` would otherwise pay for what they never use.
"""

import argparse
import json
import sys
from pathlib import Path

from millsim.errors import MillsimError
from services.archive.export import export_csv
from services.archive.reader import archive_info
from services.bus.keys import DEFAULT_MILL
from services.progress import progress_bar, spinner
from services.shipped import BASELINES_DIR, SCENARIOS_DIR, schedule_file
from services.tables import (
    format_archive_info,
    format_kpi_report,
    format_linear_model,
    format_plant_synthesis,
    format_synthesis,
    format_trim_table,
)


def _print_json(obj) -> None:
    print(json.dumps(obj, indent=None, allow_nan=False))


def cmd_linearize(args) -> None:
    from services.analysis import linear_model_report

    report = linear_model_report(schedule_file(args.schedule), args.looper, args.at)
    if args.json:
        _print_json(report)
    else:
        print(format_linear_model(report))


def cmd_synth(args) -> None:
    from services.analysis import plant_synthesis_report, synthesis_report

    if args.looper is None:
        if args.at == "printed":
            raise MillsimError("--at printed: a plant-wide design is made at the trim of the whole mill")
        with spinner(f"synthesising {args.controller} for every looper together (LMI, Clarabel)"):
            report = plant_synthesis_report(schedule_file(args.schedule), args.controller, args.speed_cascade)
    else:
        if args.speed_cascade:
            raise MillsimError("--speed-cascade: only a plant-wide design (no --looper) has the cascade in its model")
        with spinner(f"synthesising {args.controller} for looper {args.looper} (LMI, Clarabel)"):
            report = synthesis_report(schedule_file(args.schedule), args.looper, args.at, args.controller)
    if args.json:
        _print_json(report)
    elif args.looper is None:
        print(format_plant_synthesis(report))
    else:
        print(format_synthesis(report))


def cmd_simulate(args) -> None:
    from services.analysis import simulate_report

    with progress_bar(f"simulating {Path(args.scenario).stem}") as progress:
        report, runs = simulate_report(args.scenario, args.controllers, progress)
    if args.plot:
        from services.plots import plot_runs

        plot_runs(runs, report["scenario"], args.plot)
    if args.json:
        _print_json(report)
    else:
        print(format_kpi_report(report))


def cmd_schedule_check(args) -> None:
    from services.analysis import trim_table_rows

    name, rows, loopers = trim_table_rows(schedule_file(args.file))
    print(format_trim_table(name, rows, loopers))


def cmd_serve(args) -> None:
    from services.server import serve

    serve(args)


def cmd_watch(args) -> None:
    from services.bus.zenoh_bus import DEFAULT_LISTEN
    from services.watch import watch

    watch(args.connect or list(DEFAULT_LISTEN), args.mill, args.seconds)


def cmd_archive_info(args) -> None:
    info = archive_info(args.file).to_json()
    if args.json:
        _print_json(info)
    else:
        print(format_archive_info(info))


def cmd_archive_repair(args) -> None:
    from services.archive.repair import repair_archive

    _print_json(repair_archive(args.file).to_json())


def cmd_archive_export(args) -> None:
    for path in export_csv(args.file, args.csv):
        print(path)


def cmd_docs(args) -> None:
    from services.docs.build import build_docs, fresh_design_cache, report_outcome

    fresh_design_cache()
    outcome = build_docs(Path(args.root), check=args.check)
    print(report_outcome(outcome))
    if outcome.drifted:
        sys.exit(1)


def cmd_sweep(args) -> None:
    from services.sweep.command import sweep_command

    sweep_command(args)


def cmd_regress(args) -> None:
    from services.regress.run import regress

    sys.exit(regress(args))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="millsim", description="Hot strip finishing mill simulator")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("linearize", help="linear model in the paper's units (eq 21)")
    p.add_argument("schedule")
    p.add_argument("--looper", type=int, help="one looper's 7-state model; omit for the coupled mill")
    p.add_argument(
        "--at",
        choices=("auto", "printed", "trim"),
        default="auto",
        help="operating point: Table 2's printed speeds where the schedule has them (auto), or the trim",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_linearize)

    p = sub.add_parser("synth", help="design a looper's controller, or without --looper a plant-wide design of all")
    p.add_argument("schedule")
    p.add_argument("--looper", type=int, help="one looper's design; omit for a plant-wide (plant-NAME) design")
    p.add_argument("--at", choices=("auto", "printed", "trim"), default="auto")
    p.add_argument("--controller", default="hinf", help="any controller name (pid, hinf, h2hinf, plant-h2hinf, ...)")
    p.add_argument("--speed-cascade", action="store_true", help="plant-wide: the design model has the cascade")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_synth)

    p = sub.add_parser("simulate", help="run a scenario under each of its controller sets")
    p.add_argument("scenario")
    p.add_argument("--controllers", nargs="+", help="override the scenario's controller list")
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", metavar="FILE.png")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("schedule", help="rolling schedule tools")
    ssub = p.add_subparsers(dest="schedule_command", required=True)
    c = ssub.add_parser("check", help="validate a schedule and print its trim")
    c.add_argument("file", help="a schedule file, or the name of a shipped one (medium, thin.yaml, ...)")
    c.set_defaults(func=cmd_schedule_check)

    p = sub.add_parser("serve", help="live mill + REST + Zenoh (the main job)")
    _add_serve_arguments(p)
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("watch", help="the live loopers in the terminal, from the mill's Zenoh telemetry")
    p.add_argument(
        "--connect", action="append", metavar="ENDPOINT", help="the mill's Zenoh endpoint (tcp/127.0.0.1:7447)"
    )
    p.add_argument("--mill", default=DEFAULT_MILL)
    p.add_argument("--seconds", type=float, help="stop after this long (default: until Ctrl-C)")
    p.set_defaults(func=cmd_watch)

    p = sub.add_parser("archive", help="MCAP archive tools")
    asub = p.add_subparsers(dest="archive_command", required=True)
    c = asub.add_parser("info", help="channels, counts, duration, coil, schedule and controllers of an archive")
    c.add_argument("file")
    c.add_argument("--json", action="store_true", help="everything, metadata included, as one JSON object")
    c.set_defaults(func=cmd_archive_info)
    c = asub.add_parser("repair", help="rewrite a file a killed writer left unfinished from its readable prefix")
    c.add_argument("file")
    c.set_defaults(func=cmd_archive_repair)
    c = asub.add_parser("export")
    c.add_argument("file")
    c.add_argument("--csv", required=True, metavar="DIR")
    c.set_defaults(func=cmd_archive_export)

    p = sub.add_parser("docs", help="write the README's result tables and docs/ figures from fresh runs")
    p.add_argument("--check", action="store_true", help="compare with the README instead; exit 1 if it drifted")
    p.add_argument("--root", default=".", help="the checkout whose README.md and docs/ are written")
    p.set_defaults(func=cmd_docs)

    p = sub.add_parser("sweep", help="robustness sweep: a scenario's members on perturbed plants, on the batch engine")
    p.add_argument("target", help="a sweep definition (file, or shipped name) or a scenario (with --vary)")
    p.add_argument(
        "--vary",
        action="append",
        metavar="FIELD=SPEC",
        help="what varies (repeat): stands.deformation_resistance_mpa=±20%%, stands.*.FIELD (one draw per stand), "
        "loopers.4.inertia_kg_m2=+-15%%, strip.youngs_modulus_mpa=±30%%, loopers.theta_ref_deg=±2, "
        "stands.asr_time_constant_s=0.02..0.08, control_delay_periods=0..2; replaces the definition's",
    )
    p.add_argument("--samples", type=int, help="members (Latin hypercube); default the definition's, or 100")
    p.add_argument("--controllers", nargs="+", help="default: the definition's, else the scenario's")
    p.add_argument("--seed", type=int, help="the sweep's seed (draws and noise)")
    p.add_argument("--dask", metavar="tcp://HOST:8786")
    p.add_argument("--workers", type=int, help="local pool processes (default: all cores)")
    p.add_argument("--report", metavar="DIR", help="write summary.json, members.csv and index.html there")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("regress", help="nightly plant-wide regression")
    p.add_argument("dirs", nargs="*", default=[str(SCENARIOS_DIR)])
    p.add_argument("--report", default="reports/regress", metavar="DIR")
    p.add_argument("--baselines", default=str(BASELINES_DIR), metavar="DIR")
    p.add_argument("--update-baselines", action="store_true")
    p.add_argument("--dask", metavar="tcp://HOST:8786")
    p.add_argument("--workers", type=int)
    p.add_argument(
        "--ismc-rho",
        type=float,
        metavar="RHO",
        help="override rho of every sliding design (ismc-hinf, ismc-h2hinf); 0 switches the sliding-mode term off, "
        "a deliberately worse controller that shows the suite catching a regression (baselines are not updated)",
    )
    p.set_defaults(func=cmd_regress)
    return parser


def _add_serve_arguments(p: argparse.ArgumentParser) -> None:
    """Flags override environment (MILLSIM_*), which overrides the embedded defaults."""
    p.add_argument("--host")
    p.add_argument("--port", type=int)
    p.add_argument("--zenoh-listen", action="append")
    p.add_argument("--zenoh-connect", action="append")
    p.add_argument("--zenoh-config")
    p.add_argument("--mill")
    p.add_argument("--schedule", help="the first coil's schedule: a file, or the name of a shipped one")
    p.add_argument("--archive-dir")
    p.add_argument("--telemetry-rate-hz", type=float)
    p.add_argument(
        "--foxglove-listen",
        metavar="HOST:PORT",
        help="serve the live telemetry to Foxglove (WebSocket, no authentication) on HOST:PORT; off by default",
    )
    p.add_argument("--reports-dir", help="where GET /reports/latest looks for regression reports (default reports)")
    p.add_argument(
        "--control-delay-periods", type=int, help="computation delay of the looper controllers, in control periods"
    )


def main(argv=None) -> None:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except MillsimError as exc:
        print(f"millsim: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except FileNotFoundError as exc:  # a FILE argument that is not there
        print(f"millsim: error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        sys.exit(2)
    except BrokenPipeError:
        sys.exit(0)
    except KeyboardInterrupt:  # Ctrl-C: the server has already stopped cleanly; no traceback
        sys.exit(130)


if __name__ == "__main__":
    main()
