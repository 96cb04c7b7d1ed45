"""The live console in a real headless Chromium against a real server: it loads with no request leaving
127.0.0.1, its traces move, a setpoint moved in the page reaches the looper's Zenoh telemetry, a bad
schedule is refused with its field and reason, a run posted from the page finishes and its archive
downloads, and ``/docs`` and ``/redoc`` render offline."""

import os
import shutil
from pathlib import Path

import pytest
import yaml

from services.archive.reader import archive_info
from services.bus import keys
from services.shipped import SCHEDULES_DIR

pytestmark = [pytest.mark.service, pytest.mark.timeout(240)]

SCREENSHOT_ENV = "MILLSIM_SCREENSHOT"  # a file name: the traces test saves the console's picture there


def canvas_picture(page, selector: str) -> str:
    return page.eval_on_selector(selector, "canvas => canvas.toDataURL()")


def test_console_loads_from_this_server_only_and_its_traces_move(console):
    page = console.page
    assert page.locator("#loopers .looper").count() == 6
    assert page.locator("#stands .stand").count() == 7
    t0 = float(page.get_attribute("#sim-time", "data-t"))
    frames0 = int(page.get_attribute("#frames", "data-count"))
    picture0 = canvas_picture(page, "#looper-4 canvas.theta")
    page.wait_for_timeout(1500)
    t1 = float(page.get_attribute("#sim-time", "data-t"))
    frames1 = int(page.get_attribute("#frames", "data-count"))
    assert t1 > t0 + 1.0
    assert frames1 - frames0 >= 20 * 1.5 * 0.8, "fewer than 20 frames a second"
    assert canvas_picture(page, "#looper-4 canvas.theta") != picture0
    assert page.text_content("#status") == "rolling"
    assert page.text_content("#socket") == "telemetry: live"
    assert console.remote_requests() == []
    if os.environ.get(SCREENSHOT_ENV):
        save_screenshot(page, os.environ[SCREENSHOT_ENV])


def save_screenshot(page, path: str) -> None:
    """The picture in the README: steps on two loopers' setpoints, moved in the page, and their answers."""
    state = page.request.get("/mill/state").json()
    refs = {lp["looper"]: lp for lp in state["loopers"]}
    page.wait_for_timeout(4000)
    for selector, value in (
        ("#looper-4 [name=theta_deg]", refs[4]["theta_ref_deg"] + 1.0),
        ("#looper-2 [name=sigma_mpa]", refs[2]["sigma_ref_mpa"] + 1.0),
    ):
        page.fill(selector, f"{value:g}")
        page.click(selector.split(" ")[0] + " form.setpoint button")
    page.wait_for_timeout(9000)
    page.screenshot(path=path, full_page=True)
    page.request.put("/mill/loopers/4/setpoint", data={"theta_deg": refs[4]["theta_ref_deg"]})
    page.request.put("/mill/loopers/2/setpoint", data={"sigma_mpa": refs[2]["sigma_ref_mpa"]})


def test_a_setpoint_moved_in_the_page_reaches_the_loopers_zenoh_telemetry(console, telemetry, live_server, client):
    page = console.page
    key = keys.looper_telemetry(4, live_server.mill)
    looper = next(lp for lp in client.get("/mill/state").json()["loopers"] if lp["looper"] == 4)
    target = round(looper["theta_ref_deg"] + 0.5, 2)
    assert target <= looper["theta_max_deg"]
    try:
        page.fill("#looper-4 [name=theta_deg]", str(target))
        page.click("#looper-4 form.setpoint button")
        page.wait_for_function(
            "() => document.querySelector('#looper-4 .result').textContent.startsWith('θ_r = ')", timeout=10_000
        )
        seen = None
        for _ in range(100):
            seen = telemetry.first(key, lambda p: p["theta_ref_deg"] == pytest.approx(target, abs=1e-9))
            if seen:
                break
            page.wait_for_timeout(50)
        assert seen is not None, f"no telemetry of looper 4 with theta_ref_deg={target}"
        assert page.text_content("#looper-4 .result").startswith(f"θ_r = {target:g} deg")
    finally:
        client.put("/mill/loopers/4/setpoint", json={"theta_deg": looper["theta_ref_deg"]})


def test_a_bad_schedule_uploaded_in_the_page_shows_the_field_and_the_reason(console, client):
    document = yaml.safe_load((SCHEDULES_DIR / "medium.yaml").read_text())
    document["stands"][2]["exit_thickness_mm"] = 30.0  # thicker than its entry
    body = yaml.safe_dump(document).encode()
    detail = client.post("/schedules", content=body, headers={"Content-Type": "application/yaml"}).json()["detail"]
    assert "exit_thickness_mm" in detail and "F3" in detail
    page = console.page
    page.set_input_files("#schedule-file", files=[{"name": "bad.yaml", "mimeType": "application/yaml", "buffer": body}])
    page.wait_for_function("() => document.getElementById('schedule-result').textContent !== ''", timeout=10_000)
    assert page.text_content("#schedule-result") == f"refused: {detail}"
    assert "error" in page.get_attribute("#schedule-result", "class")


def test_a_run_posted_from_the_page_finishes_and_its_archive_downloads(console, tmp_path):
    page = console.page
    page.select_option("#scenario-select", "matched-bias")
    page.fill("#run-controllers", "hinf")
    page.click("#run-post")
    page.wait_for_selector("#run-status[data-status=done]", timeout=180_000)
    assert page.is_visible("#run-links")
    with page.expect_download() as download:
        page.click("#run-mcap")
    saved = tmp_path / "run.mcap"
    shutil.copy(download.value.path(), saved)
    info = archive_info(saved)
    assert info.complete and info.message_count > 0
    assert any(topic.endswith("/looper/4/telemetry") for topic in info.channels)
    run_json = page.request.get(page.get_attribute("#run-json", "href")).json()
    assert run_json["status"] == "done" and run_json["channels"] == info.channels
    assert console.remote_requests() == []


@pytest.mark.parametrize(("path", "rendered"), [("/docs", ".swagger-ui .opblock"), ("/redoc", "[role=search] input")])
def test_the_api_docs_render_with_no_request_leaving_this_machine(browser_page, live_server, path, rendered):
    with browser_page(live_server) as bp:
        bp.page.goto(path)
        bp.page.wait_for_selector(rendered, timeout=30_000)
        assert "/mill/state" in bp.page.content()
        assert bp.remote_requests() == []
        assert all(url.startswith("https://cdn.redoc.ly/") for url in bp.blocked), bp.blocked  # ReDoc's logo


def test_the_token_is_entered_once_and_mutations_without_it_are_refused(browser_page, guarded_server):
    with browser_page(guarded_server) as bp:
        page = bp.page
        page.goto("/")
        page.wait_for_function("() => Number(document.getElementById('frames').dataset.count) > 2", timeout=30_000)
        assert page.text_content("#token-state") == "this server needs a token"
        page.fill("#looper-2 [name=sigma_mpa]", "8.5")
        page.click("#looper-2 form.setpoint button")
        page.wait_for_function("() => document.querySelector('#looper-2 .result').textContent !== ''")
        assert page.text_content("#looper-2 .result").startswith("refused: authorization: a Bearer token is required")
        page.fill("#token", guarded_server.settings.token())
        page.click("#token-form button")
        assert page.text_content("#token-state") == "token set"
        page.reload()  # entered once: the tab keeps it
        page.wait_for_function("() => Number(document.getElementById('frames').dataset.count) > 2", timeout=30_000)
        page.fill("#looper-2 [name=sigma_mpa]", "8.5")
        page.click("#looper-2 form.setpoint button")
        page.wait_for_function("() => document.querySelector('#looper-2 .result').textContent.startsWith('θ_r')")
        assert "σ_r = 8.5 MPa" in page.text_content("#looper-2 .result")
        assert bp.remote_requests() == []


def test_the_console_assets_are_package_data():
    from importlib import resources

    static = Path(str(resources.files("services.console") / "static"))
    assert {p.name for p in static.iterdir()} >= {"index.html", "console.js", "plot.js", "console.css"}
