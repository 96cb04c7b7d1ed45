"""Figures for the HTML reports drawn as inline SVG by hand (the nightly regression's traces, a sweep's scatter
and box plots): a few strings per panel cost milliseconds where a matplotlib figure cost 0.5-1 s, scale with
the page and need no image decoding.

The pieces are plain functions that return SVG markup: the root element with its accessible name, a panel's
frame, ticks and labels (``Panel``), a polyline of a trace, and markers (dots, crosses) as one compact path
per series. Text and attribute values are escaped here, so a caller may pass names from a request.
"""

from dataclasses import dataclass
from xml.sax.saxutils import escape, quoteattr

import numpy as np

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf", "#7f7f7f")
SVG_NS = "http://www.w3.org/2000/svg"
GRID = "#e4e4e4"
FRAME = "#bbb"


def svg_root(width: float, height: float, label: str, body: list[str]) -> str:
    """An ``<svg>`` of ``width`` x ``height`` px that scales with the page, named ``label`` for a screen reader
    (``role="img"``, ``aria-label`` and a ``<title>`` a pointer shows), around ``body``."""
    head = (
        f'<svg xmlns="{SVG_NS}" width="{width:.0f}" height="{height:.0f}" viewBox="0 0 {width:.0f} {height:.0f}" '
        f'role="img" aria-label={quoteattr(label)} font-family="sans-serif" font-size="10">'
        f"<title>{escape(label)}</title>"
    )
    return "".join([head, *body, "</svg>"])


def text(x: float, y: float, content: str, anchor: str = "start", extra: str = "") -> str:
    """A ``<text>`` at (x, y) px, ``content`` escaped; ``extra`` is further attributes, written as given."""
    anchored = "" if anchor == "start" else f' text-anchor="{anchor}"'
    return f'<text x="{x:.1f}" y="{y:.1f}"{anchored}{" " + extra if extra else ""}>{escape(content)}</text>'


def tick_label(value: float) -> str:
    """A tick's number: four significant digits, no ``-0``."""
    return f"{value:.4g}" if value != 0 else "0"


def nice_ticks(low: float, high: float, count: int) -> list[float]:
    """At most ``count`` + 1 round values (1, 2, 2.5 or 5 times a power of ten apart) within [low, high].

    >>> nice_ticks(0.78, 1.22, 3)
    [0.8, 1.0, 1.2]
    >>> nice_ticks(-0.05, 1.05, 4)
    [0.0, 0.5, 1.0]
    """
    if not (np.isfinite(low) and np.isfinite(high)) or high <= low:
        return [float(low)] if np.isfinite(low) else []
    raw = (high - low) / max(1, count)
    power = 10.0 ** np.floor(np.log10(raw))
    step = next(m * power for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * power >= raw * (1 - 1e-9))
    first = np.ceil(low / step - 1e-9) * step
    ticks = np.arange(first, high + step * 1e-9, step)
    return [0.0 if abs(v) < step * 1e-9 else float(v) for v in ticks.tolist()]


def padded_range(values: np.ndarray, pad: float = 0.05) -> tuple[float, float]:
    """The finite values' range widened by ``pad`` of its span each side (a unit span around a single value)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0, 1.0
    low, high = float(finite.min()), float(finite.max())
    if high - low < 1e-12 * max(1.0, abs(high)):
        return low - 0.5, high + 0.5
    return low - pad * (high - low), high + pad * (high - low)


@dataclass(frozen=True)
class Panel:
    """A plotting area of ``width`` x ``height`` px at (x0, y0), showing ``x_range`` x ``y_range`` of the data."""

    x0: float
    y0: float
    width: float
    height: float
    x_range: tuple[float, float]
    y_range: tuple[float, float]

    def px(self, x) -> np.ndarray:
        low, high = self.x_range
        return self.x0 + self.width * (np.asarray(x, dtype=float) - low) / (high - low)

    def py(self, y) -> np.ndarray:
        low, high = self.y_range
        return self.y0 + self.height * (high - np.asarray(y, dtype=float)) / (high - low)

    def frame(self) -> str:
        box = f'x="{self.x0:.1f}" y="{self.y0:.1f}" width="{self.width:.1f}" height="{self.height:.1f}"'
        return f'<rect {box} fill="none" stroke="{FRAME}"/>'

    def y_axis(self, count: int = 4, labels: bool = True) -> str:
        """Horizontal grid lines at round values, their numbers left of the frame."""
        out = []
        for v in nice_ticks(*self.y_range, count):
            y = float(self.py(v))
            out.append(
                f'<line x1="{self.x0:.1f}" y1="{y:.1f}" x2="{self.x0 + self.width:.1f}" y2="{y:.1f}" stroke="{GRID}"/>'
            )
            if labels:
                out.append(text(self.x0 - 3, y + 3, tick_label(v), "end"))
        return "".join(out)

    def x_axis(self, count: int = 3, labels: bool = True) -> str:
        """Vertical grid lines at round values, their numbers under the frame."""
        out = []
        bottom = self.y0 + self.height
        for v in nice_ticks(*self.x_range, count):
            x = float(self.px(v))
            out.append(f'<line x1="{x:.1f}" y1="{self.y0:.1f}" x2="{x:.1f}" y2="{bottom:.1f}" stroke="{GRID}"/>')
            if labels:
                out.append(text(x, bottom + 11, tick_label(v), "middle"))
        return "".join(out)

    def x_label(self, label: str) -> str:
        return text(self.x0 + self.width / 2, self.y0 + self.height + 24, label, "middle")

    def y_label(self, label: str, offset: float = 36) -> str:
        x, y = self.x0 - offset, self.y0 + self.height / 2
        return text(x, y, label, "middle", f'transform="rotate(-90 {x:.1f} {y:.1f})"')

    def title(self, label: str) -> str:
        return text(self.x0 + self.width / 2, self.y0 - 5, label, "middle", 'font-weight="bold"')


def _points(x: np.ndarray, y: np.ndarray, resolution_px: float) -> tuple[list[float], list[float]]:
    """The finite points, each drawn position once (points closer than ``resolution_px`` coincide on screen)."""
    keep = np.isfinite(x) & np.isfinite(y)
    grid = np.unique(np.round(np.stack([x[keep], y[keep]]) / resolution_px), axis=1) * resolution_px
    # Python floats (the same values) format several times faster than numpy scalars
    return grid[0].tolist(), grid[1].tolist()


def _series(name: str | None) -> str:
    return "" if name is None else f" data-series={quoteattr(name)}"


def dots(x, y, colour: str, diameter_px=3.0, opacity=1.0, series: str | None = None, resolution_px=0.5) -> str:
    """A dot per point, as one path of zero-length round-capped strokes (a dozen bytes a point), named
    ``series`` (``data-series``); NaN skipped."""
    xs, ys = _points(np.asarray(x, dtype=float), np.asarray(y, dtype=float), resolution_px)
    if not xs:
        return ""
    d = "".join(f"M{a:.1f} {b:.1f}h0" for a, b in zip(xs, ys))
    faded = f' stroke-opacity="{opacity:g}"' if opacity < 1 else ""
    return (
        f'<path d="{d}" fill="none" stroke="{colour}" stroke-width="{diameter_px:g}" stroke-linecap="round"'
        f"{faded}{_series(series)}/>"
    )


def crosses(x, y, colour: str, size_px=6.0, width_px=1.2, series: str | None = None, resolution_px=0.5) -> str:
    """An x per point, as one path named ``series`` (``data-series``); NaN skipped."""
    xs, ys = _points(np.asarray(x, dtype=float), np.asarray(y, dtype=float), resolution_px)
    if not xs:
        return ""
    r = size_px / 2
    d = "".join(
        f"M{a - r:.1f} {b - r:.1f}l{size_px:g} {size_px:g}m0 {-size_px:g}l{-size_px:g} {size_px:g}"
        for a, b in zip(xs, ys)
    )
    return f'<path d="{d}" fill="none" stroke="{colour}" stroke-width="{width_px:g}"{_series(series)}/>'


def box_fill(colour: str) -> str:
    """A box plot's box paint: the series colour at half opacity, a dark outline."""
    return f'fill="{colour}" fill-opacity="0.5" stroke="#333"'


def legend(x: float, y: float, entries: list[tuple[str, str, str]]) -> str:
    """A row of (label, colour, mark) from (x, y) px, mark ``dot``, ``cross`` or ``box``."""
    out = []
    for label, colour, mark in entries:
        if mark == "dot":
            out.append(dots([x + 5], [y - 3.5], colour, 6.0, resolution_px=0.1))
        elif mark == "cross":
            out.append(crosses([x + 5], [y - 3.5], colour, resolution_px=0.1))
        else:
            out.append(f'<rect x="{x:.1f}" y="{y - 8:.1f}" width="10" height="9" {box_fill(colour)}/>')
        out.append(text(x + 14, y, label))
        x += 26 + 6 * len(label)
    return "".join(out)


def polyline(
    x: np.ndarray, y: np.ndarray, colour: str, width: float, dash: str | None = None, points: int = 300
) -> str:
    """A trace through (x, y) px, NaN skipped, decimated to at most ``points`` vertices."""
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    stride = max(1, -(-x.size // points))
    xy = np.empty(2 * x[::stride].size)
    xy[0::2], xy[1::2] = x[::stride], y[::stride]
    # one %-format of every vertex at once: twice as fast as a formatted string per vertex (and numpy scalars
    # format several times slower than Python floats); the regression draws 1400 traces as its scenarios complete
    vertices = ("%.1f,%.1f " * (xy.size // 2) % tuple(xy.tolist()))[:-1]
    dashed = f' stroke-dasharray="{dash}"' if dash else ""
    return f'<polyline points="{vertices}" fill="none" stroke="{colour}" stroke-width="{width}"{dashed}/>'
