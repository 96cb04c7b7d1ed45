"""The sweep report's SVG figures, from a tally whose numbers the test chose (tests/sweep/tallies.py): each is
well-formed SVG with an accessible name, a point per member that ran in every scatter panel, a box per
controller and KPI with the members beyond 5-95 % as dots, and the failed members as crosses where they
failed."""

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from services.sweep.figures import LABELS, SHOWN_KPIS, failure_region, separating_dimensions, sweep_figures
from services.sweep.template import render_html
from tests.sweep.tallies import failing_corner, synthetic_tally

SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def tally():
    return synthetic_tally()


@pytest.fixture(scope="module")
def figures(tally):
    return {name: ET.fromstring(svg) for name, svg in sweep_figures(tally).items()}


def _series(root, name: str) -> list[ET.Element]:
    return [p for p in root.iter(f"{SVG}path") if p.get("data-series") == name]


def _marks(path: ET.Element) -> np.ndarray:
    """The (x, y) px of each marker of a path (each starts with an absolute move)."""
    return np.array([[float(a), float(b)] for a, b in re.findall(r"M(-?[\d.]+) (-?[\d.]+)", path.get("d"))])


def test_every_figure_is_svg_with_an_accessible_name(figures):
    assert set(figures) == {"kpi_vs_parameters", "distributions", "failure_region"}
    for name, root in figures.items():
        assert root.tag == f"{SVG}svg" and root.get("role") == "img"
        assert root.get("aria-label").startswith(LABELS[name])
        assert root.find(f"{SVG}title").text == root.get("aria-label")
        width, height = float(root.get("width")), float(root.get("height"))
        assert root.get("viewBox") == f"0 0 {width:.0f} {height:.0f}" and width > 250 and height > 150
        assert "nan" not in ET.tostring(root, encoding="unicode").lower()


def test_the_scatter_grid_has_a_point_per_member_that_ran(tally, figures):
    root = figures["kpi_vs_parameters"]
    panels = len(SHOWN_KPIS) * len(tally.plan.dimensions)
    for name in tally.plan.controllers:
        paths = _series(root, name)
        ran = int((~tally.failed(name)).sum())
        assert len(paths) == panels and [len(_marks(p)) for p in paths] == [ran] * panels, name
    assert int((~tally.failed("hinf")).sum()) < tally.plan.samples  # the failed members are not drawn
    labels = [t.text for t in root.iter(f"{SVG}text")]
    assert set(SHOWN_KPIS.values()) <= set(labels) and {d.column for d in tally.plan.dimensions} <= set(labels)
    assert set(tally.plan.controllers) <= set(labels)  # the legend


def test_a_scatter_puts_each_member_at_its_draw_and_its_kpi(tally, figures):
    """Member m's KPIs rise with m: in the first column's panels, read left to right (the members in the order
    of their first draw), the heights rank the members by index (SVG's y grows downwards)."""
    by_draw = np.argsort(tally.draws[:, 0])
    for path in _series(figures["kpi_vs_parameters"], "pid")[:: len(tally.plan.dimensions)]:
        marks = _marks(path)
        left_to_right = marks[np.argsort(marks[:, 0]), 1]
        assert np.array_equal(np.argsort(left_to_right), np.argsort(-by_draw))


def test_the_distributions_have_a_box_per_controller_and_kpi_and_dots_beyond_the_whiskers(tally, figures):
    root = figures["distributions"]
    boxes = [r for r in root.iter(f"{SVG}rect") if r.get("class") == "box"]
    assert len(boxes) == len(SHOWN_KPIS) * len(tally.plan.controllers)
    titles = [t.text for g in root.iter(f"{SVG}g") for t in g.findall(f"{SVG}title")]
    assert len(titles) == len(boxes) and titles[0].startswith("pid: median ")
    for name in tally.plan.controllers:
        ran = int((~tally.failed(name)).sum())
        assert sum(f"({ran} members)" in t for t in titles if t.startswith(f"{name}:")) == len(SHOWN_KPIS)
        # members beyond the 5th and 95th percentiles: with values evenly spread, as many below as above
        beyond = int(np.sum(np.abs(np.arange(ran) - (ran - 1) / 2) > 0.45 * (ran - 1)))
        assert [len(_marks(p)) for p in _series(root, name)] == [beyond] * len(SHOWN_KPIS), name


def test_the_failed_members_are_crosses_where_they_failed(tally, figures):
    assert separating_dimensions(tally) == [0, 1]
    root = figures["failure_region"]
    failed = tally.failed("hinf")
    assert failed.sum() == failing_corner(tally.plan.unit_cube()).sum() > 0
    (crosses,) = _series(root, "failed")  # one panel: only hinf failed
    (ran,) = _series(root, "ran")
    assert len(_marks(crosses)) == failed.sum() and len(_marks(ran)) == (~failed).sum()
    # the corner is high in the first parameter (right) and low in the second (down, SVG's y grows downwards)
    cross_centres = _marks(crosses) + [3.0, 3.0]
    assert cross_centres[:, 0].min() > np.median(_marks(ran)[:, 0])
    assert cross_centres[:, 1].min() > np.median(_marks(ran)[:, 1]) - 10
    title = f"hinf: {failed.sum()} of {tally.plan.samples} failed"
    assert title in [t.text for t in root.iter(f"{SVG}text")] and title in root.get("aria-label")


def test_no_failure_region_when_nothing_failed():
    tally = synthetic_tally(samples=10, failing=())
    assert failure_region(tally) is None and set(sweep_figures(tally)) == {"kpi_vs_parameters", "distributions"}


def test_the_report_puts_each_figure_inline_as_markup(tally):
    summary = tally.summary() | {
        "executor": "test",
        "timing_s": dict.fromkeys(
            ("wall_s", "member_seconds_per_wall_second", "engine_s", "disturbances_s", "reduction_s", "design_s"), 1.0
        ),
    }
    html = render_html(summary, sweep_figures(tally))
    figures = re.findall(r'<figure class="sweep" id="([a-z-]+)">(<svg.*?</svg>)</figure>', html)
    assert [name for name, _ in figures] == ["distributions", "kpi-vs-parameters", "failure-region"]
    for _, svg in figures:
        ET.fromstring(svg)
    assert "data:image/png" not in html and "No member failed" not in html
