"""Batch runs through the REST API: the pool, KPIs, MCAP archives read back with the mcap reader,
progress events, cancellation, the bounded queue, and runs that survive a restart."""

import asyncio
import io
import json

import httpx
import pytest
import yaml
from mcap.reader import make_reader

from millsim.physics.trim import trim_mill
from millsim.schedule import load_schedule, to_params
from millsim.units import MM
from services.archive.reader import archive_info, iter_messages
from services.bus import keys
from services.runs.queue import RunQueue
from services.runs.requests import prepare_run
from services.schedule_store import ScheduleStore
from services.shipped import SCHEDULES_DIR

pytestmark = [pytest.mark.service, pytest.mark.timeout(180)]

RATE_HZ = 50.0


def short_scenario(name, duration_s=1.0, looper=None, seeds=None):
    """A 1 s run of the whole mill (or one looper's segment) with a tension disturbance from 0.2 s."""
    doc = {
        "name": name,
        "schedule": "paper-table2.yaml",
        "duration_s": duration_s,
        "controllers": ["ismc-hinf"],
        "disturbances": [
            {
                "channel": "w_xi_cm_s",
                "loopers": [looper or 3],
                "start_s": 0.2,
                "signal": {"kind": "constant", "value": -0.4},
            }
        ],
    }
    if looper is not None:
        doc["looper"] = looper
    if seeds is not None:
        doc["seeds"] = seeds
        doc["disturbances"].append(
            {
                "channel": "e_t_knm",
                "loopers": [looper or 3],
                "start_s": 0.2,
                "signal": {"kind": "noise", "low": -0.5, "high": 0.5},
            }
        )
    return doc


def wait_finished(wait_for, client, run_id, timeout_s=120):
    return wait_for(
        lambda: (lambda r: r if r["status"] in ("done", "failed", "cancelled") else None)(
            client.get(f"/runs/{run_id}").json()
        ),
        timeout_s=timeout_s,
        what=f"run {run_id} to finish",
        poll_s=0.2,
    )


def read_archive(client, run_id):
    """Message counts per topic, metadata and attachments of a run's archive, read with the mcap reader."""
    response = client.get(f"/runs/{run_id}/archive")
    assert response.status_code == 200 and response.headers["content-type"] == "application/x-mcap"
    reader = make_reader(io.BytesIO(response.content))
    counts = {}
    for _schema, channel, _message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
    metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    attachments = {a.name: a.data for a in reader.iter_attachments()}
    return counts, metadata, attachments


async def post_all(url, bodies):
    async with httpx.AsyncClient(base_url=url, timeout=60) as client:
        return await asyncio.gather(*(client.post("/runs", json=body) for body in bodies))


def test_twenty_runs_posted_at_once_all_finish_with_readable_archives(live_server, client, wait_for):
    variants = [{"looper": 4} if i % 4 == 0 else {"seeds": [1, 2]} if i % 4 == 1 else {} for i in range(20)]
    bodies = [
        {"scenario": short_scenario(f"burst-{i}", **v), "archive_rate_hz": RATE_HZ} for i, v in enumerate(variants)
    ]
    responses = asyncio.run(post_all(live_server.url, bodies))
    assert [r.status_code for r in responses] == [202] * 20, [r.text for r in responses if r.status_code != 202]
    assert all(r.json()["status"] in ("queued", "running") for r in responses)
    runs = [wait_finished(wait_for, client, r.json()["id"]) for r in responses]
    assert [r["status"] for r in runs] == ["done"] * 20, [r["message"] for r in runs]
    for run, v in zip(runs, variants):
        counts, metadata, attachments = read_archive(client, run["id"])
        seeds = v.get("seeds", [0])
        loopers = [4] if v.get("looper") else list(range(1, 7))
        stands = [4, 5] if v.get("looper") else list(range(1, 8))
        expected = {}
        for seed in seeds:
            mill = f"{live_server.mill}.ismc-hinf.seed{seed}"
            expected.update({keys.looper_telemetry(n, mill): int(1.0 * RATE_HZ) for n in loopers})
            expected.update({keys.stand_telemetry(n, mill): int(1.0 * RATE_HZ) for n in stands})
            expected[keys.events(mill)] = 1  # schedule_loaded
        assert counts == expected
        assert run["channels"] == expected
        assert metadata["millsim"]["scenario"] == run["scenario"] and metadata["millsim"]["schedule"] == "paper-table2"
        assert json.loads(metadata["millsim"]["seed"]) == (seeds if v.get("seeds") else 0)
        gains = metadata["millsim.controllers.ismc-hinf"]
        assert set(gains) == {f"looper{n}" for n in loopers}
        assert all(json.loads(g)["gamma"] > 0 and len(json.loads(g)["K"]) == 2 for g in gains.values())
        assert "numpy" in json.loads(metadata["millsim"]["versions"])
        assert yaml.safe_load(attachments["schedule.yaml"])["name"] == "paper-table2"
        result = run["kpis"]["results"]["ismc-hinf"]
        assert result["status"] == "ok" and result["seeds"] == seeds
        disturbed = str(v.get("looper") or 3)
        assert result["loopers"][disturbed]["sigma_rms_mpa"] > 0


def test_named_scenario_with_overridden_controllers(client, wait_for):
    response = client.post("/runs", json={"scenario": "matched-bias", "controllers": ["hinf"], "archive_rate_hz": 10})
    assert response.status_code == 202, response.text
    run = wait_finished(wait_for, client, response.json()["id"])
    assert run["status"] == "done" and set(run["kpis"]["results"]) == {"hinf"}
    assert run["channels"][keys.looper_telemetry(4, "hsm.hinf.seed0")] == 100  # 10 s at 10 Hz
    assert run["kpis"]["results"]["hinf"]["loopers"]["4"]["sigma_rms_mpa"] > 0


def test_coil_change_run_continues_on_the_next_schedule(client, wait_for, tmp_path):
    scenario = {
        **short_scenario("coils", duration_s=1.0),
        "schedule": "thin.yaml",
        "record_every": 10,
        "events": [{"kind": "coil-change", "time_s": 0.5, "schedule": "medium.yaml"}],
    }
    response = client.post("/runs", json={"scenario": scenario, "archive_rate_hz": 10})
    assert response.status_code == 202, response.text
    run = wait_finished(wait_for, client, response.json()["id"])
    assert run["status"] == "done", run.get("error")
    mill = "hsm.ismc-hinf.seed0"
    assert run["channels"][keys.looper_telemetry(3, mill)] == 10  # 1 s at 10 Hz, both coils
    path = tmp_path / "coils.mcap"
    path.write_bytes(client.get(f"/runs/{run['id']}/archive").content)
    f7 = {m.payload["t"]: m.payload for m in iter_messages(path, keys.stand_telemetry(7, mill))}
    coils = {name: to_params(load_schedule(SCHEDULES_DIR / f"{name}.yaml")) for name in ("thin", "medium")}
    # each coil's samples carry its own gauge, and a forward slip near its own trim (the strip is at its
    # references; the tension disturbance acts at looper 3, far from F7)
    for t, name in ((0.4, "thin"), (0.6, "medium")):
        p = coils[name]
        assert f7[t]["exit_thickness_mm"] == pytest.approx(p.stands.exit_thickness_m[6] / MM)
        assert f7[t]["forward_slip"] == pytest.approx(trim_mill(p).forward_slip[6], abs=1e-4), (t, name)
    info = archive_info(path)
    gains = {
        name: {n: json.loads(g)["K"] for n, g in info.metadata[record].items()}
        for name, record in (
            ("thin", "millsim.controllers.ismc-hinf"),
            ("medium", "millsim.controllers.ismc-hinf.medium.yaml"),
        )
    }
    assert set(gains["thin"]) == set(gains["medium"]) == {f"looper{n}" for n in range(1, 7)}
    assert gains["thin"] != gains["medium"]  # each coil's controllers are designed at its own trim


def test_coil_change_to_an_unknown_schedule_is_422(client):
    scenario = {**short_scenario("coils"), "events": [{"kind": "coil-change", "time_s": 0.5, "schedule": "nope.yaml"}]}
    response = client.post("/runs", json={"scenario": scenario})
    assert response.status_code == 422 and "schedule: no schedule is named 'nope.yaml'" in response.text, response.text


@pytest.mark.parametrize(
    "body, detail",
    [
        ({"scenario": "no-such"}, "scenario: 'no-such' is not a scenario in scenarios/ ("),
        ({"scenario": {**short_scenario("x"), "duration_s": -1}}, "duration_s: Input should be greater than 0"),
        ({"scenario": {**short_scenario("x"), "duration_s": True}}, "duration_s: Input should be a valid number"),
        ({"scenario": short_scenario("x"), "seeds": [-1]}, "seeds.0: Input should be greater than or equal to 0"),
        (
            {"scenario": short_scenario("x"), "archive_rate_hz": 5e-324},
            "archive_rate_hz: Input should be greater than or equal to 0.01",
        ),
        ({"scenario": short_scenario("x"), "archive_rate_hz": 1e-310}, "archive_rate_hz: Input should be greater"),
        (
            {"scenario": short_scenario("x"), "archive_rate_hz": "100"},
            "archive_rate_hz: Input should be a valid number",
        ),
        (
            {"scenario": short_scenario("x"), "controllers": ["fuzzy"]},
            "controllers.0: Input should be 'pid', 'pid-swapped',",
        ),
        (
            {"scenario": short_scenario("x"), "archive_rate_hz": 300},
            "archive_rate_hz=300 must be 1000 Hz (the scenario's recording rate) divided by a whole number",
        ),
        (
            {"scenario": short_scenario("x"), "schedule": "../../etc/passwd"},
            "schedule: String should match pattern",
        ),
        ({"scenario": {**short_scenario("x"), "duration_s": 5000}}, "above the limit of 3600 s per run"),
        (
            {
                "scenario": {
                    **short_scenario("x"),
                    "events": [{"kind": "setpoint", "time_s": 0.5, "looper": 3, "theta_deg": 80}],
                }
            },
            "events.0 (setpoint): looper 3: theta_deg=80 is outside its angle range (5, 45) deg",
        ),
    ],
)
def test_bad_runs_are_422_naming_the_field(client, body, detail):
    response = client.post("/runs", json=body)
    assert response.status_code == 422
    assert detail in response.json()["detail"]
    assert "\n" not in response.json()["detail"]


def test_progress_streams_as_server_sent_events(live_server, client):
    run_id = client.post(
        "/runs", json={"scenario": short_scenario("sse", duration_s=4.0), "archive_rate_hz": 10}
    ).json()["id"]
    events = []
    with client.stream("GET", f"/runs/{run_id}/events") as stream:
        assert stream.headers["content-type"].startswith("text/event-stream")
        name = None
        for line in stream.iter_lines():
            if line.startswith("event: "):
                name = line.removeprefix("event: ")
            elif line.startswith("data: "):
                events.append((name, json.loads(line.removeprefix("data: "))))
    assert events[-1][0] == "done" and events[-1][1]["progress"] == 1.0
    progress = [data["progress"] for _, data in events]
    assert progress == sorted(progress)
    assert {name for name, _ in events} <= {"queued", "running", "done"}
    assert client.get(f"/runs/{run_id}/events").status_code == 200  # a finished run streams its last state


def test_delete_cancels_a_run_then_forgets_it(client):
    run_id = client.post(
        "/runs", json={"scenario": short_scenario("long", duration_s=600.0), "archive_rate_hz": 1}
    ).json()["id"]
    cancelled = client.delete(f"/runs/{run_id}")
    assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
    assert client.get(f"/runs/{run_id}").json()["status"] == "cancelled"
    assert client.get(f"/runs/{run_id}/archive").status_code == 404
    assert client.delete(f"/runs/{run_id}").status_code == 204
    assert client.get(f"/runs/{run_id}").status_code == 404
    assert client.delete(f"/runs/{run_id}").status_code == 404


def test_full_queue_answers_503_with_retry_after_and_loses_no_accepted_run(guarded_server, wait_for):
    body = {"scenario": short_scenario("queue", duration_s=20.0), "archive_rate_hz": 10}
    with guarded_server.client(headers={"authorization": "Bearer s3cret"}) as client:
        responses = [client.post("/runs", json=body) for _ in range(6)]
        codes = [r.status_code for r in responses]
        assert 503 in codes and codes[:2] == [202, 202]
        refused = responses[codes.index(503)]
        assert int(refused.headers["retry-after"]) >= 1
        assert refused.json()["detail"].startswith("runs: the queue holds 2 runs, its limit")
        accepted = [r.json()["id"] for r in responses if r.status_code == 202]
        runs = [wait_finished(wait_for, client, run_id) for run_id in accepted]
        assert [r["status"] for r in runs] == ["done"] * len(accepted)


def test_runs_accepted_before_a_stop_finish_after_a_restart(tmp_path, wait_for):
    store = ScheduleStore(None)
    prepared = prepare_run(short_scenario("restart", duration_s=30.0), None, store.resolve_for_run, archive_rate_hz=10)
    first = RunQueue(tmp_path, "hsm", workers=1, max_queued=4)
    first.start()
    ids = [first.submit(prepared).id for _ in range(2)]
    first.close()  # a stop before either finished: both stay on disk, unfinished
    on_disk = [json.loads((tmp_path / f"{run_id}.json").read_text())["status"] for run_id in ids]
    assert all(status in ("queued", "running") for status in on_disk)
    second = RunQueue(tmp_path, "hsm", workers=1, max_queued=4)
    second.start()
    try:
        finished = wait_for(
            lambda: (lambda rs: rs if all(r.status == "done" for r in rs) else None)(
                [second.get(run_id) for run_id in ids]
            ),
            timeout_s=120,
            what="the resumed runs",
            poll_s=0.2,
        )
        assert all((tmp_path / f"{r.id}.mcap").is_file() for r in finished)
        assert all(r.channels[keys.looper_telemetry(3, "hsm.ismc-hinf.seed0")] == 300 for r in finished)
    finally:
        second.close()
