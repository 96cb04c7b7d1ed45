"""The HTML report's template (Jinja2, autoescaped), rendered from the JSON summary and the SVG figures.

Kept in a module rather than a package data file so an installed wheel always has it.
"""

import jinja2
import markupsafe

GATED_COLUMNS = (
    "theta_rms_deg",
    "theta_peak_deg",
    "sigma_rms_mpa",
    "sigma_peak_mpa",
    "settling_time_s",
    "hinf_index",
    "torque_effort_rms_knm",
    "speed_effort_rms_cm_s",
    "u1_rms",
)

TEMPLATE = r"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>millsim regress: {{ "PASS" if s.passed else "FAIL" }}</title>
<style>
 body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em 2em; color: #222; }
 h1 { margin: 0 0 .2em; } h2 { margin-top: 2em; border-bottom: 1px solid #ccc; }
 table { border-collapse: collapse; margin: .5em 0 1em; }
 th, td { border: 1px solid #ddd; padding: 2px 7px; text-align: right; vertical-align: top; }
 th { background: #f3f3f3; } td.l, th.l { text-align: left; }
 .pass { background: #d9f2d9; } .fail { background: #f8d0d0; } .error { background: #f4b183; }
 .new { background: #fff2b3; } .improved { background: #e2f0d9; } .regressed { background: #f8d0d0; font-weight: 600; }
 .badge { padding: 1px 8px; border-radius: 8px; font-weight: 600; }
 .muted { color: #777; } small { color: #555; }
 img, figure.traces svg { max-width: 100%; height: auto; border: 1px solid #eee; } figure.traces { margin: .5em 0; }
 details > summary { cursor: pointer; }
</style></head><body>
<h1>millsim regress <span class="badge {{ 'pass' if s.passed else 'fail' }}">{{ "PASS" if s.passed else "FAIL" }}</span></h1>
<p>{{ s.started_utc }} &middot; {{ s.executor }} &middot; {{ c.scenarios }} scenarios, {{ c.runs }} runs:
 {{ c.runs_passed }} passed, {{ c.runs_failed }} regressed, {{ c.runs_new }} without baseline, {{ c.runs_error }} failed to run
 &middot; {{ "%.1f"|format(s.timing_s.total) }} s (runs {{ "%.1f"|format(s.timing_s.batch) }} s, of which {{ "%.1f"|format(s.timing_s.get("engine", 0)) }} s in the engine, {{ s.designs.count }} controller designs)
 {% if s.ismc_rho is not none %}<br><b>ISMC rho overridden: {{ s.ismc_rho }}</b>{% endif %}
 {% if s.baselines_updated %}<br><b>Baselines updated</b> in {{ s.baselines_dir }} (verdicts below are against the previous ones).{% endif %}
 {% for n in s.notes %}<br>{{ n }}{% endfor %}</p>

<h2 id="summary">Summary</h2>
<table>
<tr><th class="l">scenario</th><th>result</th><th>runs</th><th>pass</th><th class="l">largest change beyond tolerance</th><th class="l">regressions / reason</th></tr>
{% for sc in s.scenarios %}
<tr class="{{ sc.status }}">
 <td class="l"><a href="#sc-{{ sc.name }}">{{ sc.name }}</a></td><td>{{ sc.status|upper }}</td>
 <td>{{ sc.cases|length }}</td><td>{{ sc.cases|selectattr("status", "equalto", "pass")|list|length }}</td>
 <td class="l">{% set w = worst(sc) %}{% if w %}{{ pct(w.change_pct) }} L{{ w.looper }} {{ w.kpi }} <small>{{ w.case }}</small>{% else %}<span class="muted">&ndash;</span>{% endif %}</td>
 <td class="l">{% if sc.error %}{{ sc.error }}{% endif %}
  {% set bad = sc.cases|rejectattr("status", "equalto", "pass")|list %}
  {% for case in bad[:4] %}<div><b>{{ case.key }}</b>: {{ case.reason }}</div>{% endfor %}
  {% if bad|length > 4 %}<div class="muted">and {{ bad|length - 4 }} more runs</div>{% endif %}</td>
</tr>
{% endfor %}
</table>

{% set regs = all_regressions(s) %}
{% if regs %}
<h2 id="regressions">Regressed KPIs</h2>
<table><tr><th class="l">scenario</th><th class="l">run</th><th>looper</th><th class="l">KPI</th><th>baseline</th><th>now</th><th>change</th><th>tolerance</th></tr>
{% for r in regs %}<tr class="regressed"><td class="l">{{ r.scenario }}</td><td class="l">{{ r.case }}</td><td>{{ r.looper }}</td>
 <td class="l">{{ r.kpi }}</td><td>{{ num(r.baseline) }}</td><td>{{ num(r.value) }}</td><td>{{ pct(r.change_pct) }}</td><td>{{ num(r.limit) }}</td></tr>{% endfor %}
</table>
{% endif %}

{% for sc in s.scenarios %}
<h2 id="sc-{{ sc.name }}">{{ sc.name }} <span class="badge {{ sc.status }}">{{ sc.status|upper }}</span></h2>
<p>{{ sc.description }}<br><small>{{ sc.file }} &middot; schedule {{ sc.schedule }}{% if sc.looper %} (isolated looper {{ sc.looper }}){% endif %}
 {% if sc.duration_s %}&middot; {{ sc.duration_s }} s{% endif %}</small></p>
{% if sc.error %}<p class="error">{{ sc.error }}</p>{% endif %}
{% if figures.get(sc.name) %}<figure class="traces" aria-label="angle and tension traces of {{ sc.name }}">{{ figures[sc.name] }}</figure>
{% elif s.figure_errors.get(sc.name) %}<p class="error">figure not drawn: {{ s.figure_errors[sc.name] }}</p>{% endif %}
{% for case in sc.cases %}
{% set open = case.status != "pass" or loop.index <= 3 %}
<details {% if open %}open{% endif %}><summary><b>{{ case.key }}</b> <span class="badge {{ case.status }}">{{ case.status|upper }}</span>
 <small>{{ "%.2f"|format(case.wall_s) }} s on {{ case.worker }}</small> {% if case.reason %}&mdash; {{ case.reason }}{% endif %}</summary>
{% if case.kpis %}
{{ kpi_table(case.kpis) }}
{% endif %}
</details>
{% endfor %}
{% endfor %}
</body></html>
"""


def _num(v) -> str:
    if v is None:
        return "null"
    return f"{v:.4g}"


def _pct(v) -> str:
    return "" if v is None else f"{v:+.1f} %"


def _kpi_table(kpis: dict) -> markupsafe.Markup:
    """A case's KPI table: a row per looper, a cell per gated column with its verdict's class and, where it moved
    beyond its tolerance, the change. Built here rather than in the template: its cells are most of the page, and
    the template's loops over them were most of the time the report took after the last run."""
    esc = markupsafe.escape
    head = "".join(f"<th>{esc(k)}</th>" for k in GATED_COLUMNS)
    rows = []
    for number, row in kpis.items():
        cells = []
        for k in GATED_COLUMNS:
            cell = row.get(k)
            if not cell:
                cells.append('<td class=""></td>')
                continue
            moved = cell["change_pct"] is not None and cell["verdict"] != "ok"
            change = f"<br><small>{esc(_pct(cell['change_pct']))}</small>" if moved else ""
            cells.append(f'<td class="{esc(cell["verdict"])}">{esc(_num(cell["value"]))}{change}</td>')
        rows.append(f"<tr><td>{esc(number)}</td>{''.join(cells)}</tr>")
    return markupsafe.Markup(f"<table><tr><th>looper</th>{head}</tr>\n{''.join(rows)}\n</table>")


def _regressions(summary: dict) -> list[dict]:
    return [
        {"scenario": sc["name"], "case": c["key"], **d}
        for sc in summary["scenarios"]
        for c in sc["cases"]
        for d in c["regressions"]
    ]


def _worst(scenario: dict) -> dict | None:
    """Of the KPIs that moved beyond their tolerance (regressed or improved), the one that moved most."""
    best = None
    for c in scenario["cases"]:
        for number, row in c["kpis"].items():
            for name, cell in row.items():
                if (
                    cell["verdict"] in ("regressed", "improved")
                    and cell["change_pct"] is not None
                    and (best is None or abs(cell["change_pct"]) > abs(best["change_pct"]))
                ):
                    best = {"looper": number, "kpi": name, "case": c["key"], "change_pct": cell["change_pct"]}
    return best


_ENV = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
_ENV.globals.update(num=_num, pct=_pct, worst=_worst, all_regressions=_regressions, kpi_table=_kpi_table)
_TEMPLATE = _ENV.from_string(TEMPLATE)


def render_html(summary: dict, figures_svg: dict[str, str]) -> str:
    """The report; the figures are SVG this package drew (``svg``), inserted as markup, not as text."""
    figures = {name: markupsafe.Markup(svg) for name, svg in figures_svg.items()}
    return _TEMPLATE.render(s=summary, c=summary["counts"], figures=figures)
