"""The report's figures: per scenario, every looper's angle and tension under each controller set (first seed)."""

import io

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from services.regress.results import CaseResult

DPI = 72
COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def scenario_figure_png(results: list[CaseResult], event_times_s: list[float]) -> bytes | None:
    """A PNG with one row per looper, angle (deg) left and tension (MPa) right; None without traces."""
    runs = [r for r in results if r.traces is not None]
    if not runs:
        return None
    numbers = runs[0].traces.looper_numbers
    height_in = 0.6 + 1.45 * len(numbers)
    fig = Figure(figsize=(11, height_in), dpi=DPI)  # a fixed layout: the constrained one costs a third of the time
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(numbers), 2, sharex=True, squeeze=False)
    first_per_set = {}
    for r in runs:
        first_per_set.setdefault(r.controller_set, r)  # one line per controller set: its first traced run
    for k, (colour, r) in enumerate(zip(COLOURS, first_per_set.values())):
        tr, width = r.traces, max(0.7, 1.8 - 0.5 * k)  # later sets thinner, so identical traces stay visible
        label = f"{r.controller_set} ({r.status})" if r.status != "ok" else r.controller_set
        for j in range(len(numbers)):
            axes[j, 0].plot(tr.t_s, tr.theta_deg[:, j], color=colour, lw=width, label=label)
            axes[j, 1].plot(tr.t_s, tr.sigma_mpa[:, j], color=colour, lw=width, label=label)
    ref = runs[0].traces
    for j, n in enumerate(numbers):
        axes[j, 0].plot(ref.t_s, ref.theta_ref_deg[:, j], "k--", lw=0.7, label="reference")
        axes[j, 1].plot(ref.t_s, ref.sigma_ref_mpa[:, j], "k--", lw=0.7, label="reference")
        axes[j, 0].set_ylabel(f"L{n} θ [deg]")
        axes[j, 1].set_ylabel(f"L{n} σ [MPa]")
        for ax in axes[j]:
            ax.yaxis.set_major_locator(MaxNLocator(3))  # tick labels are most of the drawing time
            ax.grid(alpha=0.3)
            for t in event_times_s:
                ax.axvline(t, color="0.5", lw=0.6, ls=":")
    axes[0, 1].legend(loc="upper right", fontsize=8, ncols=len(first_per_set) + 1)
    fig.subplots_adjust(
        left=0.07, right=0.99, top=1 - 0.15 / height_in, bottom=0.45 / height_in, hspace=0.12, wspace=0.16
    )
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()
