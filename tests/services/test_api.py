"""The REST API on a real uvicorn server: schedules, refusals in one line, the token, the body limit."""

import copy
import os

import pytest
import yaml

from services.settings import SettingsError, load_settings
from services.shipped import SCHEDULES_DIR

pytestmark = [pytest.mark.service, pytest.mark.timeout(120)]

TABLE2 = yaml.safe_load((SCHEDULES_DIR / "paper-table2.yaml").read_text())


def renamed(name: str) -> dict:
    document = copy.deepcopy(TABLE2)
    document["name"] = name
    return document


def test_post_schedule_stores_it_and_reads_it_back(client):
    response = client.post("/schedules", json=renamed("api-json"))
    assert response.status_code == 201, response.text
    created = response.json()
    assert created["name"] == "api-json" and created["stands"] == 7 and created["loopers"] == 6
    assert response.headers["location"] == f"/schedules/{created['id']}"
    assert created["id"] in [s["id"] for s in client.get("/schedules").json()]
    detail = client.get(f"/schedules/{created['id']}").json()
    assert detail["document"]["stands"][2] == {"name": "F3", "exit_thickness_mm": 9.08}
    again = client.post("/schedules", json=renamed("api-json"))
    assert again.status_code == 201 and again.json()["id"] == created["id"]  # same content, same id


def test_post_schedule_takes_yaml(client):
    body = yaml.safe_dump(renamed("api-yaml")).encode()
    response = client.post("/schedules", content=body, headers={"content-type": "application/yaml"})
    assert response.status_code == 201, response.text
    assert client.get(f"/schedules/{response.json()['id']}").json()["name"] == "api-yaml"


@pytest.mark.parametrize(
    "edit, detail",
    [
        (
            lambda d: d["stands"][2].update(exit_thickness_mm=-1.0),
            "stand F3 exit_thickness_mm: Input should be greater than or equal to 0.5",
        ),
        (lambda d: d["strip"].pop("width_mm"), "strip.width_mm: required field is missing"),
        (
            lambda d: d["stands"][4].update(exit_thickness_mm=7.5),
            "stand F5: exit_thickness_mm=7.5 is not thinner than its entry 7.28 mm",
        ),
        (lambda d: d.update(loopers=[{}] * 5), "loopers: 5 given, a mill of 7 stands needs 6"),
    ],
)
def test_bad_schedule_is_422_naming_the_field(client, edit, detail):
    document = renamed("bad")
    edit(document)
    response = client.post("/schedules", json=document)
    assert response.status_code == 422
    assert response.json() == {"detail": detail}


def test_unparsable_bodies_are_422_in_one_line(client):
    response = client.post("/schedules", content=b'{"name": ', headers={"content-type": "application/json"})
    assert response.status_code == 422 and response.json()["detail"].startswith("body: not valid JSON")
    response = client.post("/schedules", content=b"[1, 2]", headers={"content-type": "application/json"})
    assert response.json()["detail"] == "schedule: expected a mapping at the top level"
    assert client.get("/schedules/0123456789abcdef").status_code == 404


def test_bodies_over_the_limit_are_413(live_server, client):
    limit = live_server.settings.max_body_bytes
    response = client.post("/schedules", content=b" " * (limit + 1), headers={"content-type": "application/json"})
    assert response.status_code == 413 and "limit" in response.json()["detail"]

    def chunks():  # no Content-Length: counted as it streams in
        for _ in range(limit // 65536 + 2):
            yield b" " * 65536

    response = client.post("/schedules", content=chunks(), headers={"content-type": "application/json"})
    assert response.status_code == 413
    assert client.post("/schedules", json=renamed("small-after-large")).status_code == 201


def test_mutating_endpoints_need_the_token_when_it_is_set(guarded_server):
    with guarded_server.client() as anonymous:
        assert anonymous.get("/mill/state").status_code == 200
        assert anonymous.get("/schedules").status_code == 200
        for method, path, body in [
            ("POST", "/schedules", renamed("t")),
            ("PUT", "/mill/loopers/2/setpoint", {"theta_deg": 21.0}),
            ("PUT", "/mill/loopers/2/controller", {"controller": "hinf"}),
            ("PUT", "/mill/schedule", {"schedule_name": "paper-table2"}),
            ("POST", "/runs", {"scenario": "matched-bias"}),
            ("DELETE", "/runs/0123456789abcdef", None),
        ]:
            response = anonymous.request(method, path, json=body)
            assert response.status_code == 401, (method, path)
            assert response.headers["www-authenticate"] == "Bearer"
        wrong = anonymous.post("/schedules", json=renamed("t"), headers={"authorization": "Bearer nope"})
        assert wrong.status_code == 401 and "Bearer token" in wrong.json()["detail"]
    with guarded_server.client(headers={"authorization": "Bearer s3cret"}) as operator:
        assert operator.post("/schedules", json=renamed("with-token")).status_code == 201
        assert operator.put("/mill/loopers/2/setpoint", json={"theta_deg": 21.0}).status_code == 200


def test_openapi_documents_every_route(client):
    spec = client.get("/openapi.json").json()
    assert {
        "/schedules",
        "/schedules/{schedule_id}",
        "/mill/state",
        "/mill/schedule",
        "/mill/loopers/{n}/setpoint",
        "/mill/loopers/{n}/controller",
        "/runs",
        "/runs/{run_id}",
        "/runs/{run_id}/archive",
        "/runs/{run_id}/events",
    } <= set(spec["paths"])
    setpoint = spec["components"]["schemas"]["SetpointUpdate"]["properties"]
    assert set(setpoint) == {"theta_deg", "sigma_mpa"}
    assert client.get("/docs").status_code == 200


def test_settings_refuse_bad_values_in_one_line(monkeypatch):
    for name in [n for n in os.environ if n.startswith("MILLSIM_") and n != "MILLSIM_CACHE_DIR"]:
        monkeypatch.delenv(name)
    with pytest.raises(SettingsError, match=r"^setting telemetry_rate_hz=2000.0: Input should be less than or equal"):
        load_settings(telemetry_rate_hz=2000.0)
    with pytest.raises(SettingsError, match="telemetry_rate_hz=300 is not 1 kHz divided by a whole number"):
        load_settings(telemetry_rate_hz=300.0)
    monkeypatch.setenv("MILLSIM_ZENOH_CONNECT", "tcp/10.0.0.5:7447,tcp/10.0.0.6:7447")
    monkeypatch.setenv("MILLSIM_PORT", "8100")
    settings = load_settings(port=9000)
    assert settings.port == 9000  # a flag beats the environment
    assert settings.zenoh_resolved_mode == "client" and settings.zenoh_resolved_listen == []
    assert settings.zenoh_connect == ["tcp/10.0.0.5:7447", "tcp/10.0.0.6:7447"]
    monkeypatch.delenv("MILLSIM_ZENOH_CONNECT")
    defaults = load_settings()
    assert (defaults.host, defaults.port, defaults.mill) == ("127.0.0.1", 8100, "hsm")
    assert defaults.zenoh_resolved_mode == "peer" and defaults.zenoh_resolved_listen == ["tcp/127.0.0.1:7447"]
    assert defaults.record_every == 10 and defaults.token() is None
