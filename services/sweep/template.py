"""The sweep report's HTML (Jinja2, autoescaped), rendered from the JSON summary and the SVG figures; kept in a
module so an installed wheel always has it."""

import jinja2
import markupsafe

TEMPLATE = r"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>millsim sweep {{ s.sweep }}</title>
<style>
 body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em 2em; color: #222; }
 h1 { margin: 0 0 .2em; } h2 { margin-top: 1.8em; border-bottom: 1px solid #ccc; }
 table { border-collapse: collapse; margin: .5em 0 1em; }
 th, td { border: 1px solid #ddd; padding: 2px 7px; text-align: right; vertical-align: top; }
 th { background: #f3f3f3; } td.l, th.l { text-align: left; }
 .bad { background: #f8d0d0; } .good { background: #d9f2d9; }
 .muted { color: #777; } figure.sweep { margin: .5em 0; }
 figure.sweep svg { max-width: 100%; height: auto; border: 1px solid #eee; }
</style></head><body>
<h1>millsim sweep {{ s.sweep }}</h1>
<p>scenario <b>{{ s.scenario }}</b> on schedule <b>{{ s.schedule }}</b> &middot; {{ s.samples }} members (Latin hypercube,
 seed {{ s.seed }}) under {{ s.controllers|length }} controllers designed at the nominal schedule &middot; feed-forward from
 the {{ "nominal schedule's trim" if s.feedforward == "nominal" else "member's own trim" }}<br>
 <small>{{ s.executor }} &middot; {{ "%.1f"|format(s.timing_s.wall_s) }} s, {{ "%.0f"|format(s.timing_s.member_seconds_per_wall_second) }}
 simulated member-seconds per second (engine {{ "%.1f"|format(s.timing_s.engine_s) }} s, disturbances
 {{ "%.1f"|format(s.timing_s.disturbances_s) }} s, KPIs {{ "%.1f"|format(s.timing_s.reduction_s) }} s, designs {{ "%.1f"|format(s.timing_s.design_s) }} s)</small></p>

<h2>What varied</h2>
<table><tr><th class="l">parameter</th><th class="l">as</th><th>from</th><th>to</th></tr>
{% for d in s.dimensions %}<tr><td class="l">{{ d.column }}</td><td class="l">{{ d.mode }}</td><td>{{ num(d.low) }}</td><td>{{ num(d.high) }}</td></tr>{% endfor %}
</table>

<h2>Controllers</h2>
<table><tr><th class="l">controller</th><th>failed</th><th class="l">why</th>
{% for k in shown %}<th>{{ k }}<br><small>median / p95 / max, worst looper</small></th>{% endfor %}</tr>
{% for name, c in s.controllers.items() %}<tr class="{{ 'bad' if c.failed_fraction > 0 else '' }}"><td class="l">{{ name }}</td>
 <td>{{ "%.1f"|format(100 * c.failed_fraction) }} %</td>
 <td class="l">{% for status, n in c.failed_by_status.items() %}{{ status }} {{ n }}{% if not loop.last %}, {% endif %}{% endfor %}</td>
 {% for k in shown %}{% set w = worst_looper(c, k) %}<td>{% if w %}{{ num(w.median) }} / {{ num(w.p95) }} / {{ num(w.max) }}{% else %}<span class="muted">&ndash;</span>{% endif %}</td>{% endfor %}
</tr>{% endfor %}
</table>

{% if figures.get("distributions") %}<figure class="sweep" id="distributions">{{ figures.distributions }}</figure>{% endif %}

<h2>KPIs against each parameter</h2>
{% if figures.get("kpi_vs_parameters") %}<figure class="sweep" id="kpi-vs-parameters">{{ figures.kpi_vs_parameters }}</figure>{% endif %}

<h2>Where members failed</h2>
{% if figures.get("failure_region") %}<figure class="sweep" id="failure-region">{{ figures.failure_region }}</figure>
{% else %}<p class="good">No member failed under any controller (no slack strip, divergence, strip break or angle out of range).</p>{% endif %}
{% if s.failures %}
<table><tr><th>member</th><th class="l">controller</th><th class="l">status</th><th class="l">reason</th>{% for d in s.dimensions %}<th>{{ d.column }}</th>{% endfor %}</tr>
{% for f in s.failures %}<tr><td>{{ f.member }}</td><td class="l">{{ f.controller }}</td><td class="l">{{ f.status }}</td><td class="l">{{ f.reason }}</td>
 {% for d in s.dimensions %}<td>{{ num(f.parameters[d.column]) }}</td>{% endfor %}</tr>{% endfor %}
</table>
{% if s.failures_total > s.failures|length %}<p class="muted">{{ s.failures_total - s.failures|length }} more failures in members.csv</p>{% endif %}
{% endif %}

<h2>Worst members</h2>
{% for name, c in s.controllers.items() %}
<h3>{{ name }}</h3>
<table><tr><th>member</th>{% for d in s.dimensions %}<th>{{ d.column }}</th>{% endfor %}{% for k in shown %}<th>{{ k }}<br><small>worst looper</small></th>{% endfor %}</tr>
{% for m in c.worst_members %}<tr><td>{{ m.member }}</td>{% for d in s.dimensions %}<td>{{ num(m.parameters[d.column]) }}</td>{% endfor %}
 {% for k in shown %}<td>{{ num(member_worst(m, k)) }}</td>{% endfor %}</tr>{% endfor %}
</table>
{% endfor %}

<h2>Every looper</h2>
{% for name, c in s.controllers.items() %}
<h3>{{ name }}</h3>
<table><tr><th>looper</th><th class="l">KPI</th><th>median</th><th>p95</th><th>max</th><th>without</th></tr>
{% for number, row in c.loopers.items() %}{% for k, d in row.items() %}<tr><td>{{ number }}</td><td class="l">{{ k }}</td>
 <td>{{ num(d.median) }}</td><td>{{ num(d.p95) }}</td><td>{{ num(d.max) }}</td><td>{{ d.get("missing", "") }}</td></tr>{% endfor %}{% endfor %}
</table>
{% endfor %}
<p class="muted">Every member and controller: members.csv; the numbers above: summary.json.</p>
</body></html>
"""

SHOWN = ("theta_rms_deg", "theta_peak_deg", "sigma_rms_mpa", "sigma_peak_mpa")


def _num(v) -> str:
    return "null" if v is None else f"{v:.4g}"


def _worst_looper(controller: dict, kpi: str) -> dict | None:
    """The distribution of ``kpi`` at the looper whose median is the largest."""
    rows = [row[kpi] for row in controller["loopers"].values() if kpi in row and row[kpi]["median"] is not None]
    return max(rows, key=lambda d: d["median"]) if rows else None


def _member_worst(member: dict, kpi: str) -> float | None:
    values = [row.get(kpi) for row in member["loopers"].values() if row.get(kpi) is not None]
    return max(values) if values else None


_ENV = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
_ENV.globals.update(num=_num, worst_looper=_worst_looper, member_worst=_member_worst)
_TEMPLATE = _ENV.from_string(TEMPLATE)


def render_html(summary: dict, figures_svg: dict[str, str]) -> str:
    """The report; the figures are SVG ``services.sweep.figures`` drew (names escaped there), inserted as markup,
    not as text."""
    figures = {name: markupsafe.Markup(svg) for name, svg in figures_svg.items()}
    return _TEMPLATE.render(s=summary, figures=figures, shown=SHOWN)
