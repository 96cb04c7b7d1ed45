"""``/health``, ``/ready``, ``/scenarios``, ``/controllers`` and ``/reports/latest`` behind a real server, and
``/ready`` of a mill that has no coil rolling yet."""

import asyncio
import os
import time

import httpx
import pytest

from millsim.control.base import CONTROLLERS
from millsim.scenario import load_scenario
from services.api.app import create_app
from services.bus.zenoh_bus import ZenohBus
from services.live.config import LiveConfig
from services.live.mill import LiveMill
from services.runtime import Runtime
from services.settings import Settings
from services.shipped import SCENARIOS_DIR

pytestmark = [pytest.mark.service, pytest.mark.timeout(120)]


def test_health_says_ok_with_the_version_and_whether_a_token_is_needed(client, guarded_server):
    body = client.get("/health").json()
    assert body["status"] == "ok" and body["token_required"] is False and body["version"]
    with guarded_server.client() as guarded:
        assert guarded.get("/health").json()["token_required"] is True


def test_ready_while_the_mill_rolls(client):
    response = client.get("/ready")
    assert response.status_code == 200
    assert response.json() == {"ready": True, "status": "rolling", "coil": response.json()["coil"], "reason": None}


def test_not_ready_before_the_first_coil_rolls(tmp_path, zenoh_endpoint):
    settings = Settings(port=0, archive_dir=tmp_path, zenoh_listen=[zenoh_endpoint])
    runtime = Runtime(settings)  # not started: the mill below has no coil
    with ZenohBus.open(listen=[zenoh_endpoint]) as bus:
        runtime.mill = LiveMill(LiveConfig(), bus, designer=None)
        runtime.mill.start()
        try:
            response = asyncio.run(get(create_app(settings, runtime), runtime, "/ready"))
        finally:
            runtime.mill.close()
    assert response.status_code == 503
    assert response.json()["ready"] is False and response.json()["status"] == "synthesizing"
    assert response.json()["reason"] == "mill synthesizing: no coil is rolling"


async def get(app, runtime, path: str) -> httpx.Response:
    app.state.runtime = runtime  # what the app's lifespan does with a started runtime
    async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1") as client:
        return await client.get(path)


def test_scenarios_lists_every_shipped_scenario_with_its_loopers_and_controllers(client):
    listed = {s["name"]: s for s in client.get("/scenarios").json()}
    files = sorted(SCENARIOS_DIR.glob("*.yaml"))
    assert sorted(listed) == sorted(p.stem for p in files)
    fig5 = listed["paper-fig5"]
    assert fig5["loopers"] == [4]
    assert fig5["controllers"] == list(load_scenario(SCENARIOS_DIR / "paper-fig5.yaml").controllers)
    assert listed["plantwide-paper"]["loopers"] == [1, 2, 3, 4, 5, 6]
    assert all(s["description"] for s in listed.values())


def test_controllers_are_the_registry(client):
    assert client.get("/controllers").json() == list(CONTROLLERS)


def test_reports_latest_serves_the_newest_regression_report(client, live_server):
    root = live_server.settings.reports_dir
    assert client.get("/reports/latest").status_code == 404
    assert "no regression report" in client.get("/reports/latest").json()["detail"]
    for name, age_s in (("older", 100), ("newer", 0), ("not-a-report", -50)):
        folder = root / name
        folder.mkdir(parents=True)
        (folder / "index.html").write_text(f"<html>{name}</html>")
        if name != "not-a-report":
            (folder / "summary.json").write_text("{}")
        stamp = time.time() - age_s
        os.utime(folder / "index.html", (stamp, stamp))
    response = client.get("/reports/latest")
    assert response.status_code == 200 and response.text == "<html>newer</html>"
