"""Figures of a run: the paper's Figures 5-7 for one looper, or the six loopers of the mill."""

import matplotlib

matplotlib.use("Agg")  # files only: the service and CI have no display
import matplotlib.pyplot as plt

from millsim.kpi import hinf_index_trace, penalty_and_disturbance
from millsim.sim.result import SimResult
from millsim.units import DEG, MPA

COLOURS = {
    "ismc-hinf": "tab:red",
    "hinf": "tab:blue",
    "ismc-h2hinf": "tab:orange",
    "h2hinf": "tab:purple",
    "pid": "tab:green",
    "pid-swapped": "tab:olive",
    "pid-angle-only": "tab:gray",
}


def _deviations(r: SimResult, j: int):
    return (r.theta_rad[:, j] - r.theta_ref_rad[:, j]) / DEG, (r.sigma_pa[:, j] - r.sigma_ref_pa[:, j]) / MPA


def plot_runs(runs: dict[str, SimResult], title: str, path) -> None:
    """Figures 5-7 (outputs, inputs, H-inf index) for a single looper; angle and tension of each looper otherwise."""
    first = next(iter(runs.values()))
    if len(first.looper_numbers) == 1:
        fig = _paper_figures(runs, title)
    else:
        fig = _mill_figure(runs, title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _paper_figures(runs, title):
    fig, axes = plt.subplots(3, 2, figsize=(12, 10), sharex=True)
    for label, r in runs.items():
        colour = COLOURS.get(label)
        d_theta, d_sigma = _deviations(r, 0)
        u = r.u0[:, 0] + r.u1[:, 0]
        axes[0, 0].plot(r.t_s, d_theta, color=colour, label=label, lw=0.9)
        axes[0, 1].plot(r.t_s, d_sigma, color=colour, label=label, lw=0.9)
        axes[1, 0].plot(r.t_s, u[:, 0], color=colour, label=label, lw=0.7)
        axes[1, 1].plot(r.t_s, u[:, 1], color=colour, label=label, lw=0.7)
        window = r.w_paper[:, 0].any(axis=1).cumsum() > 0  # Figure 7 starts with the external disturbance
        if window.any():
            z, w = penalty_and_disturbance(r, 0, window)
            axes[2, 0].plot(r.t_s[window], hinf_index_trace(r.t_s[window], z, w), color=colour, label=label)
        axes[2, 1].plot(r.t_s, r.s[:, 0, 0], color=colour, label=f"{label} s1", lw=0.7)
    labels = [
        ("delta theta (deg)", "delta sigma (MPa)"),
        ("delta T_u_ref (kN*m)", "delta V_R_ref (cm/s)"),
        ("H-inf index (Fig. 7)", "sliding variable s1 (kN*m)"),
    ]
    for row, pair in zip(axes, labels):
        for ax, text in zip(row, pair):
            ax.set_ylabel(text)
            ax.grid(alpha=0.3)
    axes[0, 0].legend()
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(f"{title}: looper {next(iter(runs.values())).looper_numbers[0]}")
    fig.tight_layout()
    return fig


def _mill_figure(runs, title):
    first = next(iter(runs.values()))
    m = len(first.looper_numbers)
    fig, axes = plt.subplots(m, 2, figsize=(12, 2.0 * m + 1), sharex=True, squeeze=False)
    for label, r in runs.items():
        for j, number in enumerate(r.looper_numbers):
            d_theta, d_sigma = _deviations(r, j)
            axes[j, 0].plot(r.t_s, d_theta, color=COLOURS.get(label), label=label, lw=0.7)
            axes[j, 1].plot(r.t_s, d_sigma, color=COLOURS.get(label), label=label, lw=0.7)
            axes[j, 0].set_ylabel(f"L{number} dtheta (deg)")
            axes[j, 1].set_ylabel(f"L{number} dsigma (MPa)")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig
