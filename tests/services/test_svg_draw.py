"""The SVG pieces the reports share: names from a request come out escaped and parse back as given, ticks are
round values inside the range, marker paths hold one mark per distinct point, and a polyline skips NaN."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from services.svg_draw import Panel, crosses, dots, legend, nice_ticks, polyline, svg_root, text

SVG = "{http://www.w3.org/2000/svg}"
HOSTILE = "</title><script>alert('x')</script> & \"quoted\""


def test_text_and_names_are_escaped_and_read_back_as_given():
    root = ET.fromstring(svg_root(100, 50, HOSTILE, [text(1, 2, HOSTILE), legend(0, 10, [(HOSTILE, "#000", "box")])]))
    assert root.get("aria-label") == HOSTILE and root.find(f"{SVG}title").text == HOSTILE
    assert [t.text for t in root.iter(f"{SVG}text")] == [HOSTILE, HOSTILE]
    assert root.find(f"{SVG}script") is None and not list(root.iter("script"))
    path = ET.fromstring(dots([1.0], [2.0], "#000", series=HOSTILE))
    assert path.get("data-series") == HOSTILE


@pytest.mark.parametrize(
    ("low", "high", "count"), [(0.0, 1.0, 4), (0.013, 0.0171, 3), (-3.2e5, 7.7e5, 4), (1.0, 1.0, 3)]
)
def test_ticks_are_round_and_inside_the_range(low, high, count):
    ticks = nice_ticks(low, high, count)
    assert 1 <= len(ticks) <= count + 1 and ticks == sorted(ticks)
    assert all(low - 1e-12 <= t <= high + 1e-12 for t in ticks)
    if len(ticks) > 1:
        step = ticks[1] - ticks[0]
        mantissa = step / 10 ** np.floor(np.log10(step))
        assert min(abs(mantissa - m) for m in (1, 2, 2.5, 5)) < 1e-6
        assert np.allclose(np.diff(ticks), step)


def test_markers_one_per_distinct_point_nan_skipped():
    x = np.array([1.0, 1.1, 5.0, np.nan, 7.0])
    y = np.array([2.0, 2.1, 5.0, 1.0, np.inf])
    assert dots(x, y, "#000").count("M") == 2  # (1, 2) and (1.1, 2.1) fall on the same half pixel
    assert crosses(x, y, "#000").count("M") == 2
    assert dots([np.nan], [1.0], "#000") == ""


def test_a_panel_maps_its_ranges_onto_its_frame():
    panel = Panel(10, 20, 200, 100, (0.0, 2.0), (-1.0, 1.0))
    assert panel.px([0.0, 2.0]).tolist() == [10.0, 210.0] and panel.py([1.0, -1.0]).tolist() == [20.0, 120.0]
    grid = ET.fromstring(f'<svg xmlns="http://www.w3.org/2000/svg">{panel.y_axis(4)}{panel.x_axis(2)}</svg>')
    labels = [t.text for t in grid.iter(f"{SVG}text")]
    assert labels == ["-1", "-0.5", "0", "0.5", "1", "0", "1", "2"]


def test_a_polyline_skips_nan_and_keeps_at_most_its_points():
    x = np.arange(1000.0)
    y = np.where(x == 3, np.nan, x)
    points = ET.fromstring(polyline(x, y, "#000", 1.0, points=100)).get("points").split()
    assert len(points) == 100 and "3.0,3.0" not in points
