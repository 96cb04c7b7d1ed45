"""Plain-text tables for the terminal (the JSON forms are the machine interface)."""

import json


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


def format_plant_synthesis(report: dict) -> str:
    """``millsim synth`` without ``--looper``: the coupled norms, the delay check, then each looper's K block."""
    lines = [
        f"{report['controller']} on the coupled mill ({report['operating_point']}, "
        f"speed cascade {'on' if report['speed_cascade'] else 'off'}), synthesised in {report['synthesis_s']:.1f} s",
        f"gamma = {report['gamma']:.5f} (coupled closed loop), gamma_opt = {_figure(report['gamma_opt'], '.5f')}, "
        f"isolated designs of the family on the same mill: {report['gamma_isolated_designs']:.5f}",
        f"spectral radius with one period of delay {report['spectral_radius_delay_1']:.6f}, "
        f"max|K| = {report['max_abs_K']:.4g}",
    ]
    for number, entry in report["loopers"].items():
        lines.append(f"looper {number} K:")
        lines += ["  ".join(f"{v:9.4f}" for v in row) for row in entry["K"]]
    return "\n".join(lines)


def format_archive_info(info: dict) -> str:
    """``millsim archive info``: what, how long, which coil and controllers, then the channels and their counts."""
    record = dict(info["metadata"].get("millsim", {}))
    controllers = record.pop("controllers", None)
    state = "complete" if info["complete"] else "incomplete: its writer never finished (read up to its last chunk)"
    t0 = 0.0 if info["start_ns"] is None else info["start_ns"] / 1e9
    fields = [
        ("archive", f"{info['path']} ({state})"),
        (
            "duration",
            f"{info['duration_s']:.3f} s of log time, t = {t0:.3f} s on; "
            f"{info['message_count']} messages on {len(info['channels'])} channels",
        ),
        *((key, _short(value)) for key, value in record.items()),
    ]
    if controllers:
        fields.append(("loopers", _controllers_line(controllers)))
    others = [name for name in info["metadata"] if name != "millsim"]
    if others:
        fields.append(("metadata", ", ".join(others)))
    if info["attachments"]:
        fields.append(("attached", ", ".join(info["attachments"])))
    width = max(len(key) for key, _ in fields)
    lines = [f"{key:<{width}}  {value}" for key, value in fields]
    rows = [[topic, str(count)] for topic, count in info["channels"].items()]
    return "\n".join(lines) + ("\n\n" + _table(["channel", "messages"], rows) if rows else "")


def _controllers_line(text: str) -> str:
    """Per looper: controller and gamma, from the ``controllers`` metadata entry (JSON by looper number)."""
    try:
        by_looper = json.loads(text)
    except ValueError:
        return _short(text)
    if not isinstance(by_looper, dict):
        return _short(text)
    parts = []
    for number, summary in by_looper.items():
        gamma = summary.get("gamma") if isinstance(summary, dict) else None
        name = summary.get("controller", "?") if isinstance(summary, dict) else str(summary)
        parts.append(f"{number}: {name}" + ("" if gamma is None else f" (γ {gamma:.3f})"))
    return ", ".join(parts)


def _short(value: str, width: int = 100) -> str:
    return value if len(value) <= width else value[: width - 1] + "…"
