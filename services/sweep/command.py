"""``millsim sweep``: plan the sweep (refused in one line before anything starts), run it on the local pool or a
Dask cluster, print the summary (a table, or ``--json``) and write the report (``--report DIR``)."""

import argparse
import json
from contextlib import nullcontext
from pathlib import Path

from services.progress import progress_bar
from services.regress.executors import open_executor
from services.sweep.load import plan_from_target
from services.sweep.report import format_summary, summary_of, write_report
from services.sweep.run import run_sweep


def sweep_command(args: argparse.Namespace, executor=None) -> dict:
    """Run ``millsim sweep`` with parsed ``args``; ``executor`` (left open) replaces ``--dask``/``--workers``.
    Returns the JSON summary it printed."""
    overrides = {"vary": args.vary, "samples": args.samples, "controllers": args.controllers, "seed": args.seed}
    plan = plan_from_target(args.target, overrides)
    runner = nullcontext(executor) if executor else open_executor(args.dask, args.workers)
    what = f"sweeping {plan.name}: {plan.samples} members x {len(plan.controllers)} controllers"
    with runner as chosen, progress_bar(what) as progress:
        run = run_sweep(plan, chosen, progress)
    summary = summary_of(run)
    if args.report:
        paths = write_report(Path(args.report), run, summary)
        summary["report"] = str(paths["html"])
    print(json.dumps(summary, allow_nan=False) if args.json else format_summary(summary))
    return summary
