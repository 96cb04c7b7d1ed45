"""Plain-text tables for the terminal (the JSON forms are the machine interface)."""


def _table(headers: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    line = lambda cells: "  ".join(c.rjust(w) for c, w in zip(cells, widths))
    return "\n".join([line(headers), line(["-" * w for w in widths])] + [line(r) for r in rows])


def format_trim_table(name: str, stands: list[dict], loopers: list[dict]) -> str:
    s_head = ["stand", "entry_mm", "exit_mm", "red_%", "K_mpa", "V_R_m_s", "v_exit_m_s", "S_f", "S_b"]
    s_rows = [
        [
            r["stand"],
            f"{r['entry_thickness_mm']:.2f}",
            f"{r['exit_thickness_mm']:.2f}",
            f"{r['reduction_pct']:.1f}",
            f"{r['deformation_resistance_mpa']:.0f}",
            f"{r['roll_speed_m_s']:.3f}",
            f"{r['strip_exit_speed_m_s']:.3f}",
            f"{r['forward_slip']:.4f}",
            f"{r['backward_slip']:.4f}",
        ]
        for r in stands
    ]
    l_head = ["looper", "between", "theta_ref_deg", "sigma_ref_mpa", "torque_knm"]
    l_rows = [
        [
            str(r["looper"]),
            r["between"],
            f"{r['theta_ref_deg']:.1f}",
            f"{r['sigma_ref_mpa']:.2f}",
            f"{r['torque_knm']:.3f}",
        ]
        for r in loopers
    ]
    return f"schedule {name}: valid, trimmed\n\n{_table(s_head, s_rows)}\n\n{_table(l_head, l_rows)}"


KPI_COLUMNS = ("theta_rms_deg", "theta_peak_deg", "sigma_rms_mpa", "sigma_peak_mpa", "settling_time_s", "hinf_index")


def format_kpi_report(report: dict) -> str:
    rows = []
    for label, r in report["results"].items():
        for looper, k in r["loopers"].items():
            rows.append([label, looper] + ["-" if k[c] is None else f"{k[c]:.4g}" for c in KPI_COLUMNS] + [r["status"]])
    return f"scenario {report['scenario']}\n" + _table(["controller", "looper", *KPI_COLUMNS, "status"], rows)


def format_linear_model(report: dict) -> str:
    states = report["states"]
    rows = [[s] + [f"{v:.4g}" for v in row] for s, row in zip(states, report["A"])]
    return f"A ({report['operating_point']}):\n" + _table(["state", *states], rows)


def _figure(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def format_synthesis(report: dict) -> str:
    """``millsim synth`` for a terminal: the figures every controller has, the mixed design's, then K."""
    poles = [re for re, _ in report["poles"]]
    lines = [
        f"{report['controller']} at looper {report['looper']} ({report['operating_point']} operating point)",
        f"gamma = {_figure(report['gamma'], '.5f')} (||T_zw||_inf on the paper's z), "
        f"gamma_opt = {_figure(report['gamma_opt'], '.5f')}",
        f"max|K| = {report['max_abs_K']:.4g}, poles' real parts in [{min(poles):.4g}, {max(poles):.4g}] 1/s, "
        f"spectral radius with one period of delay {report['spectral_radius_delay_1']:.6f}",
    ]
    if report.get("gamma_undefined"):
        lines.append(f"gamma undefined: {report['gamma_undefined']}")
    if "h2_norm" in report:
        lines.append(
            f"h2_norm = {report['h2_norm']:.5g} (bound {report['h2_bound']:.5g}), gamma_max = {report['gamma_max']:.5g}"
        )
    lines.append("K:")
    lines += ["  ".join(f"{v:9.4f}" for v in row) for row in report["K"]]
    return "\n".join(lines)
