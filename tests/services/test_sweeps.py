"""Sweeps through the REST API: queued with the runs, progress as server-sent events, the summary, the HTML
report and the CSV downloadable, bad requests refused in one line before they are queued."""

import csv
import io
import json

import pytest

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
