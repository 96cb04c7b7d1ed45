"""The outputs of a sweep, written to ``--report DIR``: ``summary.json`` (the JSON of ``millsim sweep --json``),
``members.csv`` (one row per member and controller: its draws, its noise seed, its status and every looper's
KPIs) and ``index.html`` (the summary tables and the SVG figures of ``services.sweep.figures``, inline)."""

import csv
import json
from pathlib import Path

from services.sweep.figures import sweep_figures
from services.sweep.run import SweepRun
from services.sweep.template import render_html


def summary_of(run: SweepRun) -> dict:
    """The sweep's JSON summary with the executor and where the time went."""
    return {**run.tally.summary(), "executor": run.executor, "timing_s": run.timing()}


def member_rows(run: SweepRun) -> tuple[list[str], list[list]]:
    """The CSV's header and rows, member by member, controllers in the plan's order."""
    tally, plan = run.tally, run.tally.plan
    loopers = tally.loopers() or [str(n) for n in plan.mill(plan.schedule).looper_numbers]
    kpis = sorted({kpi for o in run.outcomes if o.kpis for row in o.kpis["loopers"].values() for kpi in row})
    header = ["member", "controller", "status", "reason", "noise_seed", *(d.column for d in plan.dimensions)]
    header += [f"looper{n}.{kpi}" for n in loopers for kpi in kpis]
    rows = []
    for o in run.outcomes:
        row = [o.member, o.controller, o.status, o.reason, plan.member_seed(o.member), *tally.draws[o.member]]
        values = (o.kpis or {}).get("loopers", {})
        row += ["" if values.get(n, {}).get(kpi) is None else values[n][kpi] for n in loopers for kpi in kpis]
        rows.append(row)
    return header, rows


def write_report(directory: Path, run: SweepRun, summary: dict | None = None) -> dict[str, Path]:
    """Write summary.json, members.csv and index.html into ``directory``; return their paths."""
    directory.mkdir(parents=True, exist_ok=True)
    summary = summary or summary_of(run)
    paths = {
        "summary": directory / "summary.json",
        "members": directory / "members.csv",
        "html": directory / "index.html",
    }
    paths["summary"].write_text(json.dumps(summary, indent=1, allow_nan=False) + "\n")
    header, rows = member_rows(run)
    with paths["members"].open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)
    paths["html"].write_text(render_html(summary, sweep_figures(run.tally)))
    return paths


def format_summary(summary: dict) -> str:
    """The summary as a terminal table: per controller the failed fraction and, at each looper, the deviations'
    median / p95 / max."""
    kpis = ("theta_rms_deg", "theta_peak_deg", "sigma_rms_mpa", "sigma_peak_mpa")
    head = f"sweep {summary['sweep']}: {summary['samples']} members of {summary['scenario']} ({summary['schedule']})"
    lines = [head, "", f"{'controller':<14} {'looper':>6} {'failed':>7}  " + "  ".join(f"{k:>24}" for k in kpis)]
    cell = lambda d: "-" if d["median"] is None else f"{d['median']:.4g} / {d['p95']:.4g} / {d['max']:.4g}"
    for name, c in summary["controllers"].items():
        for number, row in c["loopers"].items() or {"-": {}}.items():
            cells = "  ".join(f"{cell(row[k]) if k in row else '-':>24}" for k in kpis)
            lines.append(f"{name:<14} {number:>6} {100 * c['failed_fraction']:6.1f}%  {cells}")
    lines += ["", "(median / p95 / max over the members that ran; --json or --report DIR for the rest)"]
    if summary.get("report"):
        lines.append(f"report: {summary['report']}")
    return "\n".join(lines)
