"""Sweeps through the REST API: queued with the runs, progress as server-sent events, the summary, the HTML
report and the CSV downloadable, bad requests refused in one line before they are queued, and the report's
figures drawn in a real browser."""

import csv
import io
import json
import re

import numpy as np
import pytest
from PIL import Image

from services.svg_draw import COLOURS
from services.sweep.figures import FAILED, LABELS, sweep_figures
from services.sweep.template import render_html
from tests.sweep.tallies import synthetic_tally

pytestmark = [pytest.mark.service, pytest.mark.timeout(180)]

SMALL = {"sweep": "paper-looper-k-e", "samples": 6, "controllers": ["hinf", "ismc-h2hinf"]}


def _events(client, url):
    events, name = [], None
    with client.stream("GET", url) as stream:
        assert stream.headers["content-type"].startswith("text/event-stream")
        for line in stream.iter_lines():
            if line.startswith("event: "):
                name = line.removeprefix("event: ")
            elif line.startswith("data: "):
                events.append((name, json.loads(line.removeprefix("data: "))))
    return events


def test_a_sweep_runs_through_the_queue_and_its_report_downloads(client):
    response = client.post("/sweeps", json=SMALL)
    assert response.status_code == 202, response.text
    sweep_id = response.json()["id"]
    assert response.headers["location"] == f"/sweeps/{sweep_id}"
    events = _events(client, f"/sweeps/{sweep_id}/events")
    assert events[-1][0] == "done" and events[-1][1]["progress"] == 1.0, events[-1]
    progress = [data["progress"] for _, data in events]
    assert progress == sorted(progress)
    sweep = client.get(f"/sweeps/{sweep_id}").json()
    summary = sweep["summary"]
    assert sweep["status"] == "done" and sweep["sweep"] == "paper-looper-k-e"
    assert summary["samples"] == 6 and list(summary["controllers"]) == ["hinf", "ismc-h2hinf"]
    assert set(summary["controllers"]["hinf"]["loopers"]["4"]["sigma_rms_mpa"]) >= {"median", "p95", "max"}
    report = client.get(sweep["report_url"])
    assert report.status_code == 200 and report.headers["content-type"].startswith("text/html")
    assert "millsim sweep paper-looper-k-e" in report.text and report.text.count('<figure class="sweep"') == 2
    members = client.get(sweep["members_url"])
    rows = list(csv.DictReader(io.StringIO(members.text)))
    assert len(rows) == 12 and {r["controller"] for r in rows} == {"hinf", "ismc-h2hinf"}
    assert [s["id"] for s in client.get("/sweeps").json()].count(sweep_id) == 1
    assert all(r["id"] != sweep_id for r in client.get("/runs").json())  # a sweep is not a run
    assert client.get(f"/runs/{sweep_id}").status_code == 404
    assert client.delete(f"/sweeps/{sweep_id}").status_code == 204
    assert client.get(f"/sweeps/{sweep_id}").status_code == 404


def test_an_inline_sweep_on_a_shipped_scenario_and_its_cancellation(client):
    inline = {
        "name": "inline",
        "scenario": "paper-fig5",
        "vary": ["loopers.inertia_kg_m2=±15%"],
        "samples": 2000,
        "controllers": ["hinf"],
    }
    sweep_id = client.post("/sweeps", json={"sweep": inline}).json()["id"]
    cancelled = client.delete(f"/sweeps/{sweep_id}")
    assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
    assert client.get(f"/sweeps/{sweep_id}/report").status_code == 404


@pytest.mark.parametrize(
    ("body", "detail"),
    [
        ({"sweep": "no-such"}, "sweep: 'no-such' is not a sweep in sweeps/ ("),
        ({**SMALL, "samples": 0}, "samples: Input should be greater than or equal to 1"),
        ({**SMALL, "samples": 10**7}, "samples: Input should be less than or equal to 100000"),
        ({**SMALL, "controllers": ["hinf", "fuzzy"]}, "controllers.1: Input should be 'pid', "),
        (
            {**SMALL, "vary": ["stands.foo_mpa=±20%"]},
            "vary.0: stands.foo_mpa: foo_mpa is not a numeric field of the stand",
        ),
        (
            {**SMALL, "vary": ["stands.exit_thickness_mm=±40%"]},
            "vary: stands.exit_thickness_mm.factor=0.6 makes the schedule invalid: stand F1: exit_thickness_mm=12",
        ),
        ({**SMALL, "samples": 90000}, "above the limit of 1e+06 s per sweep"),
        ({**SMALL, "extra": 1}, "extra: unknown field"),
        (
            {"sweep": {"name": "x", "scenario": "../../etc/passwd", "vary": ["strip.width_mm=±5%"], "samples": 2}},
            "scenario: '../../etc/passwd' is not a shipped scenario",
        ),
    ],
)
def test_bad_sweeps_are_refused_in_one_line(client, body, detail):
    response = client.post("/sweeps", json=body)
    assert response.status_code == 422, response.text
    assert detail in response.json()["detail"] and "\n" not in response.json()["detail"]


FIGURE_MARKS = """figure => Array.from(figure.querySelectorAll('path[data-series], rect.box')).map(mark => {
    const box = mark.getBBox();
    return {series: mark.getAttribute('data-series') || 'box', width: box.width, height: box.height};
})"""


def _marks(page, figure: str) -> list[dict]:
    return page.eval_on_selector(f"figure#{figure}", FIGURE_MARKS)


def _pixels_of(page, figure: str, colour: str, opacity: float = 1.0) -> int:
    """How many pixels of the figure's picture have ``colour`` at ``opacity`` over white (give or take)."""
    picture = Image.open(io.BytesIO(page.locator(f"figure#{figure}").screenshot())).convert("RGB")
    want = np.array([int(colour[k : k + 2], 16) for k in (1, 3, 5)]) * opacity + 255 * (1 - opacity)
    return int((np.abs(np.asarray(picture, dtype=float) - want).max(axis=2) < 24).sum())


def test_the_report_draws_its_figures_in_a_browser(client, browser_page, live_server):
    """The served report in headless Chromium: each figure is an image by its name, as wide as drawn or the
    page, each controller's points painted in its colour; a report with failures (made-up KPIs) shows them as
    red crosses."""
    sweep_id = client.post("/sweeps", json=SMALL).json()["id"]
    assert _events(client, f"/sweeps/{sweep_id}/events")[-1][0] == "done"
    errors: list[str] = []
    with browser_page(live_server) as bp:
        page = bp.page
        page.on("console", lambda message: message.type == "error" and errors.append(message.text))
        page.goto(f"/sweeps/{sweep_id}/report")
        for label in (LABELS["distributions"], LABELS["kpi_vs_parameters"]):
            image = page.get_by_role("img", name=re.compile("^" + re.escape(label)))
            assert image.count() == 1 and image.is_visible()
            assert 300 < image.bounding_box()["width"] <= page.viewport_size["width"]
        assert page.get_by_role("img", name=re.compile("^" + LABELS["failure_region"])).count() == 0
        scatter = _marks(page, "kpi-vs-parameters")
        assert len(scatter) == 4 * 2 * 2  # KPIs x varied parameters (K and E) x controllers
        assert all(m["width"] > 100 for m in scatter), scatter  # the members spread over each parameter's range
        for k, _ in enumerate(SMALL["controllers"]):
            assert _pixels_of(page, "kpi-vs-parameters", COLOURS[k], opacity=0.6) > 50, SMALL["controllers"][k]
        assert len([m for m in _marks(page, "distributions") if m["series"] == "box"]) == 4 * 2
        page.set_content(_report_with_failures())
        region = page.get_by_role("img", name=re.compile("^" + LABELS["failure_region"]))
        assert region.is_visible() and "hinf: 7 of 40 failed" in region.get_attribute("aria-label")
        crosses = [m for m in _marks(page, "failure-region") if m["series"] == "failed"]
        assert len(crosses) == 1 and crosses[0]["width"] > 6 and crosses[0]["height"] > 6
        assert _pixels_of(page, "failure-region", FAILED) > 7 * 6
        assert bp.remote_requests() == [] and errors == []
    assert client.delete(f"/sweeps/{sweep_id}").status_code == 204


def _report_with_failures() -> str:
    tally = synthetic_tally()
    timing = ("wall_s", "member_seconds_per_wall_second", "engine_s", "disturbances_s", "reduction_s", "design_s")
    summary = tally.summary() | {"executor": "made-up KPIs", "timing_s": dict.fromkeys(timing, 1.0)}
    return render_html(summary, sweep_figures(tally))
