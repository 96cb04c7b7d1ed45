"""The sweep report's figures, drawn cheaply (one Agg figure each, small markers, no layout engine):

- ``kpi_vs_parameters``: every deviation KPI (the worst looper of each member) against every varied parameter,
  one colour per controller;
- ``distributions``: each deviation KPI's distribution per controller, side by side;
- ``failure_region``: where in the hypercube the members failed, on the two parameters that separate failed
  from good members the most (none when nothing failed).
"""

import io

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from millsim.sweep.summary import SweepTally

DPI = 72
COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf", "#7f7f7f")
SHOWN_KPIS = {
    "theta_rms_deg": "θ rms (deg)",
    "theta_peak_deg": "θ peak (deg)",
    "sigma_rms_mpa": "σ rms (MPa)",
    "sigma_peak_mpa": "σ peak (MPa)",
}
MAX_PARAMETERS = 8  # columns of the scatter grid; the rest are in the CSV


def sweep_figures(tally: SweepTally) -> dict[str, bytes]:
    """The report's PNGs by name."""
    figures = {"kpi_vs_parameters": kpi_vs_parameters(tally), "distributions": distributions(tally)}
    region = failure_region(tally)
    if region is not None:
        figures["failure_region"] = region
    return {name: png for name, png in figures.items() if png is not None}


def worst_over_loopers(tally: SweepTally, controller: str, kpi: str) -> np.ndarray:
    """Each member's largest ``kpi`` over the loopers (NaN where it failed)."""
    values = np.array([tally.kpi_values(controller, n, kpi) for n in tally.loopers()])
    if values.size == 0:
        return np.full(tally.plan.samples, np.nan)
    with np.errstate(invalid="ignore"):
        return np.where(np.isnan(values).all(axis=0), np.nan, np.nanmax(np.nan_to_num(values, nan=-np.inf), axis=0))


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _figure(width_in: float, height_in: float, rows: int, cols: int):
    fig = Figure(figsize=(width_in, height_in), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, squeeze=False)


def _colour(tally: SweepTally, controller: str) -> str:
    return COLOURS[tally.plan.controllers.index(controller) % len(COLOURS)]


def kpi_vs_parameters(tally: SweepTally) -> bytes | None:
    dims = tally.plan.dimensions[:MAX_PARAMETERS]
    if not dims:
        return None
    kpis = list(SHOWN_KPIS)
    fig, axes = _figure(2.4 * len(dims) + 0.6, 1.9 * len(kpis) + 0.6, len(kpis), len(dims))
    for r, kpi in enumerate(kpis):
        for name in tally.plan.controllers:
            y = worst_over_loopers(tally, name, kpi)
            for c in range(len(dims)):
                axes[r, c].scatter(tally.draws[:, c], y, s=4, color=_colour(tally, name), alpha=0.6, lw=0, label=name)
        axes[r, 0].set_ylabel(SHOWN_KPIS[kpi])
    for c, d in enumerate(dims):
        axes[-1, c].set_xlabel(d.column, fontsize=8)
    for ax in axes.flat:
        ax.xaxis.set_major_locator(MaxNLocator(3))
        ax.yaxis.set_major_locator(MaxNLocator(4))
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    axes[0, -1].legend(loc="upper right", fontsize=7, markerscale=3)
    fig.subplots_adjust(
        left=0.6 / fig.get_figwidth(), right=0.99, top=0.97, bottom=0.5 / fig.get_figheight(), wspace=0.3
    )
    return _png(fig)


def distributions(tally: SweepTally) -> bytes | None:
    names = list(tally.plan.controllers)
    fig, axes = _figure(2.6 * len(SHOWN_KPIS) + 0.4, 2.6, 1, len(SHOWN_KPIS))
    drawn = False
    for ax, (kpi, label) in zip(axes[0], SHOWN_KPIS.items()):
        data = [worst_over_loopers(tally, name, kpi) for name in names]
        data = [d[~np.isnan(d)] for d in data]
        if not any(d.size for d in data):
            continue
        drawn = True
        box = ax.boxplot([d if d.size else [np.nan] for d in data], whis=(5, 95), showfliers=True, patch_artist=True)
        for patch, name in zip(box["boxes"], names):
            patch.set_facecolor(_colour(tally, name))
            patch.set_alpha(0.5)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=30, fontsize=7)
        ax.set_title(label, fontsize=9)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, axis="y")
    fig.subplots_adjust(left=0.05, right=0.99, top=0.88, bottom=0.3, wspace=0.35)
    return _png(fig) if drawn else None


def separating_dimensions(tally: SweepTally) -> list[int]:
    """The (at most two) dimensions whose draws differ most between failed and good members, in units of their
    hypercube coordinate."""
    u = tally.plan.unit_cube()
    failed = np.any([tally.failed(name) for name in tally.plan.controllers], axis=0)
    if not failed.any() or failed.all() or u.shape[1] == 0:
        return list(range(min(2, u.shape[1])))
    gap = np.abs(u[failed].mean(axis=0) - u[~failed].mean(axis=0))
    return [int(k) for k in np.argsort(-gap)[:2]]


def failure_region(tally: SweepTally) -> bytes | None:
    names = [name for name in tally.plan.controllers if tally.failed(name).any()]
    dims = separating_dimensions(tally)
    if not names or not dims:
        return None
    fig, axes = _figure(3.2 * len(names) + 0.4, 3.0, 1, len(names))
    x = tally.draws[:, dims[0]]
    y = tally.draws[:, dims[1]] if len(dims) > 1 else np.random.default_rng(0).uniform(-1, 1, x.size)
    for ax, name in zip(axes[0], names):
        failed = tally.failed(name)
        ax.scatter(x[~failed], y[~failed], s=5, color="0.7", lw=0, label="ran")
        ax.scatter(x[failed], y[failed], s=14, color="#d62728", marker="x", lw=1, label="failed")
        ax.set_title(f"{name}: {failed.sum()} of {failed.size} failed", fontsize=9)
        ax.set_xlabel(tally.plan.dimensions[dims[0]].column, fontsize=8)
        ax.set_ylabel(tally.plan.dimensions[dims[1]].column if len(dims) > 1 else "(jitter)", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.subplots_adjust(left=0.08, right=0.99, top=0.88, bottom=0.2, wspace=0.35)
    return _png(fig)
