"""The report's figures as inline SVG: per scenario, every looper's angle and tension under each controller set
(its first seed), the references dashed and the events dotted.

Drawn by the process that writes the report, as each scenario's last case comes back: a few polylines of
decimated traces (``services.svg_draw``) cost milliseconds, where a matplotlib figure cost 0.5-1 s (22 of them
took longer than the runs). The SVG scales with the page and needs no image decoding.
"""

from xml.sax.saxutils import escape

import numpy as np

from services import svg_draw
from services.regress.results import CaseResult

COLOURS = svg_draw.COLOURS[:6]  # a seventh controller set takes the first colour again, as it always has
PANEL_W, PANEL_H = 470, 84  # px of one panel's plotting area
LEFT, GAP, TOP, BOTTOM = 64, 26, 22, 28  # margins around the panels
POINTS = 300  # per trace, at most


def scenario_figure_svg(results: list[CaseResult], event_times_s: list[float]) -> str | None:
    """An SVG with one row per looper, angle (deg) left and tension (MPa) right; None without traces."""
    runs = [r for r in results if r.traces is not None]
    if not runs:
        return None
    first_per_set: dict[str, CaseResult] = {}
    for r in runs:
        first_per_set.setdefault(r.controller_set, r)
    numbers = runs[0].traces.looper_numbers
    width = LEFT + 2 * PANEL_W + GAP + 12
    height = TOP + len(numbers) * (PANEL_H + 8) + BOTTOM
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="10">'
    ]
    parts.append(_legend(first_per_set, width))
    ref = runs[0].traces
    t_max = max(float(r.traces.t_s[-1]) for r in first_per_set.values() if r.traces.t_s.size) if ref.t_s.size else 1.0
    for j, n in enumerate(numbers):
        y0 = TOP + j * (PANEL_H + 8)
        for col, (attr, ref_attr, unit) in enumerate(
            (("theta_deg", "theta_ref_deg", "θ [deg]"), ("sigma_mpa", "sigma_ref_mpa", "σ [MPa]"))
        ):
            x0 = LEFT + col * (PANEL_W + GAP)
            traces = [(getattr(r.traces, attr)[:, j], r.traces.t_s) for r in first_per_set.values()]
            reference = (getattr(ref, ref_attr)[:, j], ref.t_s)
            parts.append(_panel(x0, y0, traces, reference, t_max, event_times_s, f"L{n} {unit}", j == len(numbers) - 1))
    parts.append("</svg>")
    return "".join(parts)


def _legend(sets: dict[str, CaseResult], width: int) -> str:
    items, x = [], LEFT
    for k, (label, r) in enumerate(sets.items()):
        text = f"{label} ({r.status})" if r.status != "ok" else label
        items.append(
            f'<line x1="{x}" y1="10" x2="{x + 16}" y2="10" stroke="{COLOURS[k % len(COLOURS)]}" stroke-width="2"/>'
        )
        items.append(f'<text x="{x + 20}" y="13">{escape(text)}</text>')
        x += 28 + 6 * len(text)
    items.append(
        f'<line x1="{x}" y1="10" x2="{x + 16}" y2="10" stroke="#000" stroke-dasharray="4 3"/><text x="{x + 20}" y="13">reference</text>'
    )
    return "".join(items)


def _panel(x0, y0, traces, reference, t_max, event_times_s, label, last_row) -> str:
    values = np.concatenate([v for v, _ in traces] + [reference[0]])
    values = values[np.isfinite(values)]
    low, high = (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)
    if high - low < 1e-9:
        low, high = low - 0.5, high + 0.5
    pad = 0.06 * (high - low)
    low, high = low - pad, high + pad
    sx = lambda t: x0 + PANEL_W * np.asarray(t) / t_max
    sy = lambda v: y0 + PANEL_H * (high - np.asarray(v)) / (high - low)
    out = [f'<rect x="{x0}" y="{y0}" width="{PANEL_W}" height="{PANEL_H}" fill="none" stroke="#ccc"/>']
    for t in event_times_s:
        out.append(
            f'<line x1="{sx(t):.1f}" y1="{y0}" x2="{sx(t):.1f}" y2="{y0 + PANEL_H}" stroke="#888" stroke-dasharray="1 2"/>'
        )
    for k, (v, t) in enumerate(traces):
        width = max(0.7, 1.8 - 0.5 * k)  # later sets thinner, so identical traces stay visible
        out.append(svg_draw.polyline(sx(t), sy(v), COLOURS[k % len(COLOURS)], width, points=POINTS))
    out.append(svg_draw.polyline(sx(reference[1]), sy(reference[0]), "#000", 0.7, dash="4 3", points=POINTS))
    for frac in (0.0, 0.5, 1.0):  # three ticks: the ends and the middle of the range shown
        v = high - frac * (high - low)
        out.append(f'<text x="{x0 - 3}" y="{y0 + frac * PANEL_H + 3:.1f}" text-anchor="end">{v:.4g}</text>')
    out.append(f'<text x="{x0 + 4}" y="{y0 + 11}" fill="#444">{escape(label)}</text>')
    if last_row:
        for frac in (0.0, 0.25, 0.5, 0.75, 1.0):
            out.append(
                f'<text x="{x0 + frac * PANEL_W:.1f}" y="{y0 + PANEL_H + 12}" text-anchor="middle">{frac * t_max:.3g}</text>'
            )
        out.append(f'<text x="{x0 + PANEL_W / 2}" y="{y0 + PANEL_H + 24}" text-anchor="middle">t [s]</text>')
    return "".join(out)
