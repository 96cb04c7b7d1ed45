"""Issue 12's reproductions against a running server, each a regression test: a REST refusal is a 4xx with one
line naming the field in under 100 ms, a Zenoh refusal an ``input_refused`` event naming the field, and the
mill's lag max over the next second stays under 20 ms (or within the machine's own, see ``LagWindow``). Then
hypothesis throws arbitrary bodies and payloads at both doors: nothing but a clear refusal or an acceptance,
and the mill still rolls."""

import copy
import json
import time

import httpx
import pytest
import yaml
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.bus import keys
from services.bus.zenoh_bus import build_config
from services.shipped import SCHEDULES_DIR
from tests.services.conftest import Collector, assert_mill_keeps_pace
from tests.test_input_contract import alias_bomb, json_values, mutated

pytestmark = [pytest.mark.service, pytest.mark.timeout(300)]

TABLE2 = yaml.safe_load((SCHEDULES_DIR / "paper-table2.yaml").read_text())
SHORT_RUN = {"name": "h", "schedule": "paper-table2.yaml", "looper": 4, "duration_s": 1.0, "controllers": ["hinf"]}
JSON = {"content-type": "application/json"}
YAML = {"content-type": "application/yaml"}


def schedule(**changes) -> dict:
    document = copy.deepcopy(TABLE2)
    document["name"] = "hostile"
    for path, value in changes.items():
        *parents, last = path.split("__")
        target = document
        for key in parents:
            target = target[int(key)] if key.isdigit() else target[key]
        target[int(last) if last.isdigit() else last] = value
    return document


def body(document) -> bytes:
    return json.dumps(document).encode()


REST_CASES = {
    "5000-digit number": ("POST", "/schedules", b'{"name": ' + b"9" * 5000 + b"}", JSON, 422, "body: name: a number"),
    "deep JSON": ("POST", "/schedules", b"[" * 100_000 + b"]" * 100_000, JSON, 422, "body: nested deeper than 32"),
    "deep YAML": ("POST", "/schedules", b"[" * 100_000 + b"]" * 100_000, YAML, 422, "body: nested deeper than 32"),
    "deep JSON run": ("POST", "/runs", b'{"scenario": ' + b"[" * 100_000 + b"]" * 100_000 + b"}", JSON, 422, "body:"),
    "deep JSON sweep": ("POST", "/sweeps", b'{"sweep": ' + b"[" * 100_000 + b"]" * 100_000 + b"}", JSON, 422, "body:"),
    "malformed sweep": ("POST", "/sweeps", b'{"sweep": "paper-looper-k-e",}', JSON, 422, "body: not valid JSON"),
    "tiny archive rate": (
        "POST",
        "/runs",
        body({"scenario": SHORT_RUN, "archive_rate_hz": 5e-324}),
        JSON,
        422,
        "archive_rate_hz: Input should be greater than or equal to 0.01",
    ),
    "archive rate 1e-310": (
        "POST",
        "/runs",
        body({"scenario": SHORT_RUN, "archive_rate_hz": 1e-310}),
        JSON,
        422,
        "archive_rate_hz: Input should be greater than or equal to 0.01",
    ),
    "alias bomb": ("POST", "/schedules", alias_bomb().encode(), YAML, 422, "body: line 2: YAML aliases (*a0)"),
    "crawling strip": (
        "POST",
        "/schedules",
        body(schedule(exit_speed_m_s=1e-300)),
        JSON,
        422,
        "exit_speed_m_s: Input should be greater than or equal to 0.1",
    ),
    "wide strip": ("POST", "/schedules", body(schedule(strip__width_mm=1e300)), JSON, 422, "strip.width_mm: Input"),
    "heavy looper": (
        "POST",
        "/schedules",
        body(schedule(looper_defaults__inertia_kg_m2=1e300)),
        JSON,
        422,
        "looper 1 inertia_kg_m2: Input should be less than or equal to 100000",
    ),
    "true as a speed": (
        "POST",
        "/schedules",
        body(schedule(exit_speed_m_s=True)),
        JSON,
        422,
        "exit_speed_m_s: Input should be a valid number",
    ),
    "1000 stands": (
        "PUT",
        "/mill/schedule",
        body({"schedule": schedule(stands=[{"name": f"S{i}", "exit_thickness_mm": 3.8} for i in range(1000)])}),
        JSON,
        422,
        "stands: List should have at most 12 items",
    ),
    "negative seed": (
        "POST",
        "/runs",
        body({"scenario": SHORT_RUN, "seeds": [-1]}),
        JSON,
        422,
        "seeds.0: Input should be greater than or equal to 0",
    ),
    "setpoint as text": (
        "PUT",
        "/mill/loopers/4/setpoint",
        b'{"theta_deg": "21.0"}',
        JSON,
        422,
        "theta_deg: Input should be a valid number",
    ),
    "setpoint true": (
        "PUT",
        "/mill/loopers/4/setpoint",
        b'{"theta_deg": true}',
        JSON,
        422,
        "theta_deg: Input should be a valid number",
    ),
    "malformed setpoint": (
        "PUT",
        "/mill/loopers/4/setpoint",
        b'{"theta_deg": 21.0,}',
        JSON,
        422,
        "body: not valid JSON: Expecting property name enclosed in double quotes at line 1 column 20",
    ),
    "duplicate YAML key": ("POST", "/schedules", b"name: a\nname: b\n", YAML, 422, "body: name: duplicate key"),
    "id that is a name": (
        "PUT",
        "/mill/schedule",
        b'{"schedule_id": "paper-table2"}',
        JSON,
        422,
        "schedule_id: String should match pattern",
    ),
}


def _timed(client: httpx.Client, method: str, path: str, content: bytes, headers: dict) -> tuple[httpx.Response, float]:
    started = time.perf_counter()
    response = client.request(method, path, content=content, headers=headers)
    return response, time.perf_counter() - started


@pytest.mark.parametrize("case", REST_CASES)
def test_every_rest_reproduction_is_one_quick_4xx_line_and_the_mill_keeps_pace(hostile_server, case):
    method, path, content, headers, code, detail = REST_CASES[case]
    with hostile_server.client() as client:
        answers = assert_mill_keeps_pace(hostile_server, lambda: _timed(client, method, path, content, headers))
        while len(answers) < 3:
            answers.append(_timed(client, method, path, content, headers))
    for response, _ in answers:
        assert response.status_code == code, response.text
        line = response.json()["detail"]
        assert line.startswith(detail) and "\n" not in line and len(line) < 300, line
    # the best of three: a neighbour's CPU burst on a shared 2-core runner is not the server's latency
    fastest = min(elapsed for _, elapsed in answers)
    assert fastest < 0.100, f"{case}: {1e3 * fastest:.0f} ms"


def test_schedule_names_are_unique_and_an_id_is_never_a_file_name(hostile_server):
    with hostile_server.client() as client:
        taken = [
            client.post("/schedules", json=schedule(name="paper-table2", exit_speed_m_s=12.0 + k)) for k in range(3)
        ]
        assert {r.status_code for r in taken} == {409}
        assert taken[0].json()["detail"].startswith("name: 'paper-table2' is the name of a shipped schedule")
        first = client.post("/schedules", json=schedule(name="unique-1"))
        again = client.post("/schedules", json=schedule(name="unique-1"))
        other = client.post("/schedules", json=schedule(name="unique-1", exit_speed_m_s=12.5))
        assert (first.status_code, again.status_code, other.status_code) == (201, 201, 409)
        assert again.json()["id"] == first.json()["id"]
        assert other.json()["detail"].startswith("name: a different schedule named 'unique-1' is stored already")
        assert [s["name"] for s in client.get("/schedules").json()].count("unique-1") == 1
        looks_like_id = client.post("/schedules", json=schedule(name="0123456789abcdef"))
        assert looks_like_id.status_code == 422 and "looks like a schedule id" in looks_like_id.json()["detail"]
        unknown = client.put("/mill/schedule", json={"schedule_id": "0123456789abcdef"})
        assert unknown.status_code == 404 and unknown.json()["detail"].startswith("schedule: no stored schedule")


@pytest.fixture(scope="module")
def hostile_bus(hostile_server):
    session = zenoh.open(build_config("peer", listen=[], connect=[hostile_server.zenoh_endpoint]))
    collector = Collector()
    subscriber = session.declare_subscriber(keys.events(hostile_server.mill), collector)
    time.sleep(0.5)  # the subscription reaches the server's session
    yield session, collector
    subscriber.undeclare()
    session.close()


ZENOH_CASES = {
    "infinite angle": ("4", b'{"theta_deg": 1e999}', "looper 4: theta_deg: Input should be a finite number"),
    "400-digit integer": (
        "4",
        b'{"theta_deg": ' + b"9" * 400 + b"}",
        "looper 4: payload: theta_deg: a number of 400 characters (at most 40)",
    ),
    "deep array": ("4", b"[" * 100_000 + b"]" * 100_000, "looper 4: payload: nested deeper than 32 levels"),
    "looper x": ("x", b'{"theta_deg": 21.0}', "looper: 'x' in the key is not a looper number"),
    "looper -1": ("-1", b'{"theta_deg": 21.0}', "looper: '-1' in the key is not a looper number"),
    "looper 12345678": ("12345678", b'{"theta_deg": 21.0}', "looper: '12345678' in the key is not a looper number"),
    "text as a tension": ("4", b'{"sigma_mpa": "8"}', "looper 4: sigma_mpa: Input should be a valid number"),
    "looper 9 of 6": ("9", b'{"theta_deg": 21.0}', "looper: 9 is not a looper of this mill (1..6)"),
}


def _refusal(collector: Collector, mill: str, detail: str, after: float):
    return collector.first(
        keys.events(mill), lambda e: e["kind"] == "input_refused" and e["detail"] == detail, after=after
    )


@pytest.mark.parametrize("case", ZENOH_CASES)
def test_every_zenoh_reproduction_is_an_input_refused_event_naming_the_field(
    hostile_server, hostile_bus, wait_for, case
):
    session, collector = hostile_bus
    chunk, payload, detail = ZENOH_CASES[case]
    key = f"millsim/{hostile_server.mill}/looper/{chunk}/setpoint"

    def put_and_wait() -> float:
        sent = time.monotonic()
        session.put(key, payload)
        arrived, _ = wait_for(lambda: _refusal(collector, hostile_server.mill, detail, sent), timeout_s=5)
        return arrived - sent

    delays = assert_mill_keeps_pace(hostile_server, put_and_wait)
    while len(delays) < 3:
        delays.append(put_and_wait())
    assert min(delays) < 0.100, delays


# --- properties: arbitrary bodies and payloads get a clear answer, and the mill rolls on ------------------------

DOOR = settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))


def _clear_refusal(response: httpx.Response) -> None:
    assert response.status_code < 500, response.text
    if response.status_code >= 400:
        detail = response.json()["detail"]
        assert isinstance(detail, str) and "\n" not in detail and 0 < len(detail) < 400, detail


def test_the_rest_doors_answer_anything_with_a_clear_refusal_or_an_acceptance(hostile_server):
    names = iter(range(10**6))
    with hostile_server.client() as client:

        @DOOR
        @given(mutated(schedule()), st.booleans())
        def post_schedule(document, as_yaml):
            if isinstance(document, dict) and document.get("name") == "hostile":
                document["name"] = f"fuzzed-{next(names)}"  # a schedule that passes is stored under a name of its own
            content = yaml.safe_dump(document).encode() if as_yaml else json.dumps(document).encode()
            response = client.post("/schedules", content=content, headers=YAML if as_yaml else JSON)
            _clear_refusal(response)
            assert response.status_code in (201, 409, 422)

        @DOOR
        @given(st.integers(-2, 9), st.dictionaries(st.sampled_from(["theta_deg", "sigma_mpa", "x"]), json_values))
        def put_setpoint(looper, document):
            _clear_refusal(client.put(f"/mill/loopers/{looper}/setpoint", content=json.dumps(document), headers=JSON))

        @DOOR
        @given(mutated({"scenario": SHORT_RUN, "seeds": [0], "archive_rate_hz": 10.0}))
        def post_run(document):
            response = client.post("/runs", content=json.dumps(document), headers=JSON)
            _clear_refusal(response)
            assert response.status_code in (202, 422, 503)

        for door in (post_schedule, put_setpoint, post_run):
            door()
        _assert_still_rolling(client)


def test_the_zenoh_door_answers_anything_with_an_event(hostile_server, hostile_bus, wait_for):
    session, collector = hostile_bus
    mill = hostile_server.mill

    @DOOR
    @given(
        st.sampled_from(["1", "4", "6", "0", "7", "x", "01"]),
        st.dictionaries(st.sampled_from(["theta_deg", "sigma_mpa", "x"]), json_values).map(json.dumps).map(str.encode)
        | st.binary(max_size=64),
    )
    def put(chunk, payload):
        sent = time.monotonic()
        before = len(collector.of(keys.events(mill)))
        session.put(f"millsim/{mill}/looper/{chunk}/setpoint", payload)
        answer = wait_for(
            lambda: [
                e
                for _, e in collector.of(keys.events(mill))[before:]
                if e["kind"] in ("input_refused", "setpoint_changed") and e.get("source") == "zenoh"
            ],
            timeout_s=5,
            what=f"an answer to {payload[:40]!r} on looper {chunk}",
        )
        assert "\n" not in answer[0]["detail"] and time.monotonic() - sent < 5

    put()
    with hostile_server.client() as client:
        _assert_still_rolling(client)


def _assert_still_rolling(client: httpx.Client) -> None:
    first = client.get("/mill/state").json()
    time.sleep(0.3)
    then = client.get("/mill/state").json()
    assert (then["rolling"] and then["t_s"] > first["t_s"]) or then["coil"] > first["coil"], (first, then)
