"""The three outputs of a regression run, written to ``--report DIR``: ``summary.json`` (the data),
``junit.xml`` (one testcase per run, for CI systems) and ``index.html`` (summary first, then per scenario
the loopers' traces, inline SVG, and the KPI table). The HTML and JUnit files are both rendered from the summary.
"""

import json
import xml.etree.ElementTree as ET
from dataclasses import asdict
from pathlib import Path

from services.regress.outcome import ScenarioOutcome, SuiteOutcome
from services.regress.template import render_html

SUMMARY_SCHEMA = 1


def summary_of(outcome: SuiteOutcome) -> dict:
    """The JSON summary: counts, timing and, per scenario and case, the status, reason and KPI deltas."""
    designs = outcome.batch.designs
    return {
        "schema": SUMMARY_SCHEMA,
        "passed": outcome.passed,
        "started_utc": outcome.started_utc,
        "executor": outcome.batch.executor,
        "timing_s": outcome.timing_s,
        "counts": outcome.counts(),
        "baselines_dir": str(outcome.baselines_dir),
        "baselines_updated": outcome.baselines_updated,
        "ismc_rho": outcome.ismc_rho,
        "notes": outcome.notes,
        "figure_errors": outcome.batch.figure_errors,
        "designs": {
            "count": len(designs),
            "wall_s_sum": round(sum(d.wall_s for d in designs), 3),
            "failed": [asdict(d) for d in designs if d.error],
        },
        "scenarios": [_scenario_summary(s) for s in outcome.scenarios],
    }


def _scenario_summary(s: ScenarioOutcome) -> dict:
    sc = s.entry.scenario
    return {
        "name": s.name,
        "file": str(s.entry.path),
        "status": s.status,
        "error": s.error,
        "description": sc.description if sc else "",
        "schedule": sc.schedule if sc else None,
        "looper": sc.looper if sc else None,
        "duration_s": sc.duration_s if sc else None,
        "cases": [_case_summary(r, v) for r, v in zip(s.results, s.verdicts)],
    }


def _case_summary(r, v) -> dict:
    gated = {(d.looper, d.kpi): d for d in v.deltas}
    kpis = {}
    for number, row in (r.kpis or {}).get("loopers", {}).items():
        kpis[number] = {}
        for name, value in row.items():
            d = gated.get((number, name))
            kpis[number][name] = {
                "value": value,
                "baseline": d.baseline if d else None,
                "change_pct": d.change_pct if d else None,
                "verdict": d.verdict if d else "not gated",
            }
    delta = lambda d: {**asdict(d), "change_pct": d.change_pct}
    return {
        "key": r.key,
        "controller_set": r.controller_set,
        "seed": r.seed,
        "run_status": r.status,
        "status": v.status,
        "reason": v.reason,
        "wall_s": round(r.wall_s, 3),
        "worker": r.worker,
        "regressions": [delta(d) for d in v.regressions],
        "improvements": [delta(d) for d in v.improvements],
        "kpis": kpis,
    }


def junit_xml(summary: dict) -> bytes:
    """One testsuite per scenario and one testcase per run: a regression is a failure, a failed run an error."""
    root = ET.Element("testsuites", name="millsim regress", time=f"{summary['timing_s'].get('total', 0):.3f}")
    totals = {"tests": 0, "failures": 0, "errors": 0}
    for s in summary["scenarios"]:
        suite = ET.SubElement(root, "testsuite", name=s["name"], file=s["file"])
        cases = s["cases"] or [{"key": "load", "status": "error", "reason": s["error"], "wall_s": 0.0}]
        if s["error"] and s["cases"]:
            cases = cases + [{"key": "baseline", "status": "error", "reason": s["error"], "wall_s": 0.0}]
        counts = {"tests": len(cases), "failures": 0, "errors": 0}
        for c in cases:
            tc = ET.SubElement(
                suite, "testcase", classname=f"millsim.regress.{s['name']}", name=c["key"], time=f"{c['wall_s']:.3f}"
            )
            if c["status"] == "error":
                counts["errors"] += 1
                ET.SubElement(tc, "error", message=c["reason"], type=c.get("run_status", "error")).text = c["reason"]
            elif c["status"] in ("fail", "new"):
                counts["failures"] += 1
                detail = "\n".join(_delta_line(d) for d in c.get("regressions", [])) or c["reason"]
                ET.SubElement(
                    tc, "failure", message=c["reason"], type="regression" if c["status"] == "fail" else "no-baseline"
                ).text = detail
        for k, v in counts.items():
            suite.set(k, str(v))
            totals[k] += v
    for k, v in totals.items():
        root.set(k, str(v))
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def _delta_line(d: dict) -> str:
    pct = "" if d["change_pct"] is None else f" ({d['change_pct']:+.1f} %)"
    limit = "" if d["limit"] is None else f", tolerance {d['limit']:.4g}"
    return f"looper {d['looper']} {d['kpi']}: baseline {d['baseline']} -> {d['value']}{pct}{limit}"


def write_report(directory: Path, summary: dict, figures: dict[str, str]) -> dict[str, Path]:
    """Write index.html, junit.xml and summary.json into ``directory`` (``figures``: SVG by scenario); return their
    paths."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = {"html": directory / "index.html", "junit": directory / "junit.xml", "summary": directory / "summary.json"}
    # compact: an indent makes json use its pure-Python encoder, several times slower on a suite's summary
    paths["summary"].write_text(json.dumps(summary, separators=(",", ":"), allow_nan=False) + "\n")
    paths["junit"].write_bytes(junit_xml(summary))
    paths["html"].write_text(render_html(summary, figures))
    return paths
