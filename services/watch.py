"""``millsim watch``: the live loopers and stands in the terminal, from the mill's Zenoh telemetry, as a table
that refreshes (rich). It reads only: a peer session that listens nowhere and connects to the mill."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

from services.bus import keys

REFRESH_HZ = 4
PIPE_WIDTH = 120  # columns of the table when the output is not a terminal


@dataclass
class MillView:
    """The latest telemetry of each looper and stand and the last events, updated from Zenoh's threads."""

    mill: str
    loopers: dict[int, dict[str, Any]] = field(default_factory=dict)
    stands: dict[int, dict[str, Any]] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    samples: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_message(self, key: str, payload: dict[str, Any]) -> None:
        parsed = keys.parse_telemetry_key(key)
        with self.lock:
            if parsed is not None:
                (self.loopers if parsed.unit == "looper" else self.stands)[parsed.number] = payload
                self.samples += 1
            elif key == keys.events(self.mill):
                self.events = [*self.events[-4:], payload]


def render(view: MillView, waited_s: float):
    """The table of the loopers, a line of the stands' speeds, and the last events."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    with view.lock:
        loopers, stands, events = dict(view.loopers), dict(view.stands), list(view.events)
        samples = view.samples
    t = max((p.get("t", 0.0) for p in loopers.values()), default=None)
    table = Table(title=f"mill {view.mill}" + ("" if t is None else f", t = {t:.2f} s"), title_justify="left")
    for header in ("looper", "controller", "θ deg", "θ_r deg", "σ MPa", "σ_r MPa", "torque kN·m", "seq"):
        table.add_column(header, justify="right", no_wrap=True)  # a name like plant-ismc-h2hinf stays whole
    for n, p in sorted(loopers.items()):
        table.add_row(
            str(n),
            p.get("controller", "?"),
            f"{p['theta_deg']:.3f}",
            f"{p['theta_ref_deg']:.2f}",
            f"{p['sigma_mpa']:.3f}",
            f"{p['sigma_ref_mpa']:.2f}",
            f"{p['torque_knm']:.3f}",
            str(p.get("seq", "")),
        )
    parts: list[Any] = [table]
    if stands:
        parts.append(Text("stands m/s: " + "  ".join(f"F{n} {p['speed_m_s']:.3f}" for n, p in sorted(stands.items()))))
    parts += [Text(f"t={e.get('t', 0):.2f} s {e.get('kind')}: {e.get('detail')}", style="dim") for e in events]
    if not samples:
        parts.append(Text(f"waiting for telemetry ({waited_s:.0f} s)…", style="yellow"))
    return Group(*parts)


def _console():
    """The terminal, or for a pipe a console wide enough for the whole table (rich would give a pipe 80
    columns and cut the controller names and figures short)."""
    import sys

    from rich.console import Console

    return Console() if sys.stdout.isatty() else Console(width=PIPE_WIDTH)


def watch(connect: list[str], mill: str, seconds: float | None = None) -> MillView:
    """Show the mill until Ctrl-C (or for ``seconds``); returns what it saw last."""
    from rich.live import Live

    from services.bus.zenoh_bus import subscription

    view = MillView(keys.check_mill(mill))
    started = time.monotonic()
    with (
        subscription(keys.everything(mill), view.on_message, connect),
        Live(render(view, 0.0), console=_console(), refresh_per_second=REFRESH_HZ) as live,
    ):
        while seconds is None or time.monotonic() - started < seconds:
            time.sleep(1.0 / REFRESH_HZ)
            live.update(render(view, time.monotonic() - started))
    return view
