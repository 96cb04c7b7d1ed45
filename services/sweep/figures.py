"""The sweep report's figures as inline SVG (``services.svg_draw``): a few paths per panel cost milliseconds
where the matplotlib figures cost ~0.5 s of a 1000-member sweep of three controllers.

- ``kpi_vs_parameters``: every deviation KPI (the worst looper of each member) against every varied parameter,
  one colour per controller, the axes shared along rows and columns;
- ``distributions``: each deviation KPI's distribution per controller, side by side: the box spans the
  quartiles, the bar in it is the median, the whiskers reach the 5th and 95th percentiles and the members
  beyond them are dots;
- ``failure_region``: where in the hypercube the members failed (crosses) and ran (grey dots), on the two
  parameters that separate failed from good members the most (none when nothing failed).

Points that land on the same half pixel are drawn once (a figure stays a few hundred kB at any sweep size).
"""

import numpy as np

from millsim.sweep.summary import SweepTally
from services.svg_draw import COLOURS, Panel, box_fill, crosses, dots, escape, legend, padded_range, svg_root, text

SHOWN_KPIS = {
    "theta_rms_deg": "θ rms (deg)",
    "theta_peak_deg": "θ peak (deg)",
    "sigma_rms_mpa": "σ rms (MPa)",
    "sigma_peak_mpa": "σ peak (MPa)",
}
MAX_PARAMETERS = 8  # columns of the scatter grid; the rest are in the CSV
FAILED, RAN = "#d62728", "#aaaaaa"
LABELS = {  # each figure's accessible name (the alt text of the PNGs before it)
    "kpi_vs_parameters": "KPI against each varied parameter",
    "distributions": "KPI distributions per controller",
    "failure_region": "failed members in the parameter space",
}

Worst = dict[tuple[str, str], np.ndarray]  # (controller, KPI) -> each member's worst looper's value


def sweep_figures(tally: SweepTally) -> dict[str, str]:
    """The report's SVGs by name."""
    worst = worst_table(tally)
    figures = {
        "kpi_vs_parameters": kpi_vs_parameters(tally, worst),
        "distributions": distributions(tally, worst),
        "failure_region": failure_region(tally),
    }
    return {name: svg for name, svg in figures.items() if svg is not None}


def worst_over_loopers(tally: SweepTally, controller: str, kpi: str) -> np.ndarray:
    """Each member's largest ``kpi`` over the loopers (NaN where it failed)."""
    values = np.array([tally.kpi_values(controller, n, kpi) for n in tally.loopers()])
    if values.size == 0:
        return np.full(tally.plan.samples, np.nan)
    with np.errstate(invalid="ignore"):
        return np.where(np.isnan(values).all(axis=0), np.nan, np.nanmax(np.nan_to_num(values, nan=-np.inf), axis=0))


def worst_table(tally: SweepTally) -> Worst:
    return {(name, kpi): worst_over_loopers(tally, name, kpi) for name in tally.plan.controllers for kpi in SHOWN_KPIS}


def _colour(tally: SweepTally, controller: str) -> str:
    return COLOURS[tally.plan.controllers.index(controller) % len(COLOURS)]


def _controller_legend(tally: SweepTally, x: float, y: float) -> str:
    return legend(x, y, [(name, _colour(tally, name), "dot") for name in tally.plan.controllers])


SCATTER_W, SCATTER_H, SCATTER_LEFT, SCATTER_TOP, SCATTER_GAP = 200, 110, 74, 30, 16


def kpi_vs_parameters(tally: SweepTally, worst: Worst | None = None) -> str | None:
    """A grid of scatter plots, a row per KPI and a column per varied parameter (at most ``MAX_PARAMETERS``)."""
    dims = tally.plan.dimensions[:MAX_PARAMETERS]
    if not dims:
        return None
    worst = worst or worst_table(tally)
    names = tally.plan.controllers
    step_x, step_y = SCATTER_W + SCATTER_GAP, SCATTER_H + SCATTER_GAP
    width = SCATTER_LEFT + len(dims) * step_x
    height = SCATTER_TOP + len(SHOWN_KPIS) * step_y + 24
    body = [_controller_legend(tally, SCATTER_LEFT, 14)]
    x_ranges = [padded_range(tally.draws[:, c]) for c in range(len(dims))]
    for r, (kpi, label) in enumerate(SHOWN_KPIS.items()):
        y_range = padded_range(np.concatenate([worst[name, kpi] for name in names]))
        last_row = r == len(SHOWN_KPIS) - 1
        for c, dim in enumerate(dims):
            panel = Panel(
                SCATTER_LEFT + c * step_x, SCATTER_TOP + r * step_y, SCATTER_W, SCATTER_H, x_ranges[c], y_range
            )
            body += [panel.y_axis(4, labels=c == 0), panel.x_axis(3, labels=last_row), panel.frame()]
            x = panel.px(tally.draws[:, c])
            for name in names:
                body.append(dots(x, panel.py(worst[name, kpi]), _colour(tally, name), 3.0, 0.6, series=name))
            if c == 0:
                body.append(panel.y_label(label, SCATTER_LEFT - 30))
            if last_row:
                body.append(panel.x_label(dim.column))
    members = f"{tally.plan.samples} members, worst looper"
    return svg_root(width, height, f"{LABELS['kpi_vs_parameters']} ({members})", body)


BOX_W, BOX_H, BOX_LEFT, BOX_GAP, BOX_TOP, BOX_BOTTOM = 150, 150, 50, 58, 24, 56


def distributions(tally: SweepTally, worst: Worst | None = None) -> str | None:
    """A panel per KPI, a box per controller; None when no member ran."""
    worst = worst or worst_table(tally)
    names = tally.plan.controllers
    width = BOX_LEFT + len(SHOWN_KPIS) * (BOX_W + BOX_GAP) - BOX_GAP + 10
    body, drawn = [], False
    for i, (kpi, label) in enumerate(SHOWN_KPIS.items()):
        data = [worst[name, kpi][np.isfinite(worst[name, kpi])] for name in names]
        y_range = padded_range(np.concatenate(data))
        panel = Panel(BOX_LEFT + i * (BOX_W + BOX_GAP), BOX_TOP, BOX_W, BOX_H, (0.0, float(len(names))), y_range)
        body += [panel.y_axis(4), panel.frame(), panel.title(label)]
        for k, (name, values) in enumerate(zip(names, data)):
            if values.size:
                body.append(_box(panel, k, values, name, _colour(tally, name)))
            x = float(panel.px(k + 0.5))
            y = BOX_TOP + BOX_H + 10
            body.append(text(x, y, name, "end", f'transform="rotate(-30 {x:.1f} {y:.1f})"'))
        if not any(d.size for d in data):
            body.append(text(panel.x0 + BOX_W / 2, BOX_TOP + BOX_H / 2, "no member ran", "middle", 'fill="#777"'))
        drawn = drawn or any(d.size for d in data)
    if not drawn:
        return None
    label = f"{LABELS['distributions']} (worst looper; box: quartiles, whiskers: 5-95 %, dots: beyond)"
    return svg_root(width, BOX_TOP + BOX_H + BOX_BOTTOM, label, body)


def _box(panel: Panel, k: int, values: np.ndarray, name: str, colour: str) -> str:
    """One controller's box at slot ``k``, with a tooltip of its numbers."""
    p5, q1, median, q3, p95 = np.percentile(values, [5, 25, 50, 75, 95]).tolist()
    centre = float(panel.px(k + 0.5))
    half = min(14.0, 0.3 * panel.width / (panel.x_range[1] - panel.x_range[0]))
    y5, y25, y50, y75, y95 = panel.py([p5, q1, median, q3, p95]).tolist()
    line = lambda x1, y1, x2, y2, extra='stroke="#333"': (
        f'<line x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" y2="{y2:.1f}" {extra}/>'
    )
    tip = f"{name}: median {median:.4g}, quartiles {q1:.4g}-{q3:.4g}, 5-95 % {p5:.4g}-{p95:.4g} ({values.size} members)"
    parts = ["<g>", f"<title>{escape(tip)}</title>"]
    parts += [line(centre, y95, centre, y75), line(centre, y25, centre, y5)]
    parts += [line(centre - half / 2, y, centre + half / 2, y) for y in (y5, y95)]
    parts.append(
        f'<rect x="{centre - half:.1f}" y="{y75:.1f}" width="{2 * half:.1f}" height="{max(0.5, y25 - y75):.1f}" '
        f'{box_fill(colour)} class="box"/>'
    )
    parts.append(line(centre - half, y50, centre + half, y50, 'stroke="#000" stroke-width="2"'))
    beyond = values[(values < p5) | (values > p95)]
    parts.append(dots(np.full(beyond.size, centre), panel.py(beyond), "#444", 2.5, 0.7, series=name))
    parts.append("</g>")
    return "".join(parts)


def separating_dimensions(tally: SweepTally) -> list[int]:
    """The (at most two) dimensions whose draws differ most between failed and good members, in units of their
    hypercube coordinate."""
    u = tally.plan.unit_cube()
    failed = np.any([tally.failed(name) for name in tally.plan.controllers], axis=0)
    if not failed.any() or failed.all() or u.shape[1] == 0:
        return list(range(min(2, u.shape[1])))
    gap = np.abs(u[failed].mean(axis=0) - u[~failed].mean(axis=0))
    return [int(k) for k in np.argsort(-gap)[:2]]


REGION_W, REGION_H, REGION_LEFT, REGION_GAP, REGION_TOP = 210, 190, 62, 70, 42


def failure_region(tally: SweepTally) -> str | None:
    """A panel per controller that had failures: every member at its draws of the two separating parameters,
    failed ones as red crosses; None when nothing failed."""
    names = [name for name in tally.plan.controllers if tally.failed(name).any()]
    dims = separating_dimensions(tally)
    if not names or not dims:
        return None
    x = tally.draws[:, dims[0]]
    y = tally.draws[:, dims[1]] if len(dims) > 1 else np.random.default_rng(0).uniform(-1, 1, x.size)
    x_label = tally.plan.dimensions[dims[0]].column
    y_label = tally.plan.dimensions[dims[1]].column if len(dims) > 1 else "(jitter)"
    width = REGION_LEFT + len(names) * (REGION_W + REGION_GAP) - REGION_GAP + 10
    body = [legend(REGION_LEFT, 14, [("ran", RAN, "dot"), ("failed", FAILED, "cross")])]
    titles = []
    for i, name in enumerate(names):
        failed = tally.failed(name)
        panel = Panel(
            REGION_LEFT + i * (REGION_W + REGION_GAP), REGION_TOP, REGION_W, REGION_H, padded_range(x), padded_range(y)
        )
        titles.append(f"{name}: {int(failed.sum())} of {failed.size} failed")
        body += [panel.y_axis(4), panel.x_axis(3), panel.frame(), panel.title(titles[-1])]
        body.append(dots(panel.px(x[~failed]), panel.py(y[~failed]), RAN, 3.5, series="ran"))
        body.append(crosses(panel.px(x[failed]), panel.py(y[failed]), FAILED, series="failed"))
        body += [panel.x_label(x_label), panel.y_label(y_label, REGION_LEFT - 16)]
    height = REGION_TOP + REGION_H + 34
    return svg_root(width, height, f"{LABELS['failure_region']}: {'; '.join(titles)}", body)
