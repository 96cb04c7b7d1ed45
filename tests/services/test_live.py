"""The live mill behind a real server: telemetry over real Zenoh, setpoints by REST and by Zenoh put,
controller switches and coil changes, and the coil archives read back with the mcap reader."""

import concurrent.futures as cf
import itertools
import json
import os
import random
import time

import pytest
import yaml
import zenoh
from mcap.reader import make_reader

from services.archive.reader import archive_info, iter_messages
from services.bus import keys
from services.bus.zenoh_bus import ZenohBus, build_config
from services.live.coils import CoilPlan, design_coil
from services.live.config import LiveConfig
from services.live.mill import LiveMill
from services.live.pacing import LagStats
from services.live.segments import prune_archives
from services.schedule_store import ScheduleStore
from services.settings import LIVE_CONTROLLER
from services.shipped import SCHEDULES_DIR

pytestmark = [pytest.mark.service, pytest.mark.timeout(120)]

LOOPER_FIELDS = {
    "t",
    "theta_deg",
    "omega_deg_s",
    "sigma_mpa",
    "torque_knm",
    "speed_m_s",
    "theta_ref_deg",
    "sigma_ref_mpa",
    "u0",
    "u1",
    "s",
    "controller",
    "seq",
}
STAND_FIELDS = {"t", "speed_m_s", "speed_ref_m_s", "exit_thickness_mm", "forward_slip", "seq"}


def looper_state(client, n):
    return next(lp for lp in client.get("/mill/state").json()["loopers"] if lp["looper"] == n)


def events_of(collector, mill, kind):
    return [payload for _, payload in collector.of(keys.events(mill)) if payload["kind"] == kind]


def next_coil_rolling(client, before, wait_for, timeout_s):
    """The mill's state once a coil after ``before``'s is rolling."""
    return wait_for(
        lambda: (lambda s: s if s["coil"] > before["coil"] and s["status"] == "rolling" else None)(
            client.get("/mill/state").json()
        ),
        timeout_s=timeout_s,
        what="the next coil",
        poll_s=0.1,
    )


def publisher_for(wait_for, session, key):
    publisher = session.declare_publisher(key)
    wait_for(lambda: publisher.matching_status.matching, what="the mill's setpoint subscriber")
    return publisher


def test_subscriber_sees_six_loopers_and_seven_stands_at_the_configured_rate(live_server, telemetry):
    rate_hz = live_server.settings.telemetry_rate_hz
    telemetry.clear()
    time.sleep(2.0)
    mill = live_server.mill
    for n in range(1, 7):
        samples = [p for _, p in telemetry.of(keys.looper_telemetry(n, mill))]
        assert 0.85 * 2.0 * rate_hz <= len(samples) <= 1.15 * 2.0 * rate_hz, (n, len(samples))
        assert set(samples[-1]) == LOOPER_FIELDS
        seqs = [p["seq"] for p in samples]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), f"looper {n}: gaps in seq"
        times = [p["t"] for p in samples]
        assert max(b - a for a, b in itertools.pairwise(times)) == pytest.approx(1.0 / rate_hz)
        assert samples[-1]["controller"] in (LIVE_CONTROLLER, "hinf")
    for n in range(1, 8):
        samples = [p for _, p in telemetry.of(keys.stand_telemetry(n, mill))]
        assert len(samples) >= 0.85 * 2.0 * rate_hz
        assert set(samples[-1]) == STAND_FIELDS and 0.0 < samples[-1]["forward_slip"] < 0.2


def setpoint_delays_s(wait_for, telemetry, key, field, targets, send):
    """Seconds from sending each target until telemetry on ``key`` carries it in ``field``.

    The tests take the best of three changes: a neighbour's CPU burst on a shared 2-core runner is not
    the mill's latency; every change must still arrive within a second.
    """
    delays = []
    for target in targets:
        sent = time.monotonic()
        send(target)
        carries = lambda payload, target=target: payload[field] == pytest.approx(target)
        arrived, _ = wait_for(
            lambda sent=sent, carries=carries: telemetry.first(key, carries, after=sent),
            timeout_s=2,
            what=f"{field}={target} in telemetry",
        )
        delays.append(arrived - sent)
    return delays


def test_rest_setpoint_shows_in_telemetry_within_100_ms(live_server, client, telemetry, wait_for):
    mill = live_server.mill
    targets = [21.5, 22.5, 21.0]

    def send(target):
        response = client.put("/mill/loopers/2/setpoint", json={"theta_deg": target})
        assert response.status_code == 200, response.text
        assert response.json()["theta_ref_deg"] == pytest.approx(target)

    delays = setpoint_delays_s(wait_for, telemetry, keys.looper_telemetry(2, mill), "theta_ref_deg", targets, send)
    assert min(delays) < 0.100 and max(delays) < 1.0, delays
    assert looper_state(client, 2)["theta_ref_deg"] == pytest.approx(targets[-1])
    changed = wait_for(
        lambda: [e for e in events_of(telemetry, mill, "setpoint_changed") if e["looper"] == 2], what="setpoint_changed"
    )
    assert changed[-1]["source"] == "rest" and changed[-1]["theta_ref_deg"] == pytest.approx(targets[-1])


def test_zenoh_setpoint_put_shows_in_telemetry_within_100_ms(live_server, client, zenoh_session, telemetry, wait_for):
    mill = live_server.mill
    publisher = publisher_for(wait_for, zenoh_session, keys.looper_setpoint(5, mill))
    targets = [7.5, 8.5, 8.25]
    delays = setpoint_delays_s(
        wait_for,
        telemetry,
        keys.looper_telemetry(5, mill),
        "sigma_ref_mpa",
        targets,
        lambda target: publisher.put(json.dumps({"sigma_mpa": target})),
    )
    assert min(delays) < 0.100 and max(delays) < 1.0, delays
    assert looper_state(client, 5)["sigma_ref_mpa"] == pytest.approx(targets[-1])
    changed = wait_for(
        lambda: [e for e in events_of(telemetry, mill, "setpoint_changed") if e["looper"] == 5],
        what="setpoint_changed of looper 5",
    )
    assert changed[-1]["source"] == "zenoh" and changed[-1]["sigma_ref_mpa"] == pytest.approx(targets[-1])


def test_invalid_setpoints_are_refused_with_the_reason_and_change_nothing(
    live_server, client, zenoh_session, telemetry, wait_for
):
    mill = live_server.mill
    before = looper_state(client, 3)
    response = client.put("/mill/loopers/3/setpoint", json={"theta_deg": 60.0})
    assert response.status_code == 422
    assert response.json()["detail"] == "looper 3: theta_deg=60 is outside its angle range (5, 45) deg"
    too_tight = client.put("/mill/loopers/3/setpoint", json={"sigma_mpa": 90.0})
    assert too_tight.json()["detail"].startswith("looper 3: sigma_mpa=90 is outside (0, ")
    assert client.put("/mill/loopers/3/setpoint", json={"sigma_mpa": -1}).json()["detail"] == (
        "sigma_mpa: Input should be greater than 0"
    )
    assert client.put("/mill/loopers/3/setpoint", json={"theta": 20}).json()["detail"] == "theta: unknown field"
    unknown = client.put("/mill/loopers/9/setpoint", json={"theta_deg": 20})
    assert unknown.status_code == 404
    assert unknown.json()["detail"] == "looper: 9 is not a looper of this mill (1..6)"

    publisher = publisher_for(wait_for, zenoh_session, keys.looper_setpoint(3, mill))
    publisher.put(json.dumps({"theta_deg": 60.0}))
    publisher.put(b"{not json")
    publisher.put(json.dumps({"theta_deg": 20.0, "speed": 3}))
    refused = wait_for(
        lambda: (lambda e: e if len(e) >= 5 else None)(
            [e for e in events_of(telemetry, mill, "input_refused") if e.get("looper") == 3]
        ),
        what="five refusals",
    )
    details = [e["detail"] for e in refused]
    assert "looper 3: theta_deg=60 is outside its angle range (5, 45) deg" in details
    assert (
        "looper 3: payload: not valid JSON: Expecting property name enclosed in double quotes at line 1 column 2"
        in (details)
    )
    assert "looper 3: speed: unknown field" in details
    assert {e["source"] for e in refused} == {"rest", "zenoh"}

    time.sleep(0.1)
    after = looper_state(client, 3)
    assert (after["theta_ref_deg"], after["sigma_ref_mpa"]) == (before["theta_ref_deg"], before["sigma_ref_mpa"])
    latest = telemetry.of(keys.looper_telemetry(3, mill))[-1][1]
    assert latest["theta_ref_deg"] == pytest.approx(before["theta_ref_deg"])
    t0 = client.get("/mill/state").json()["t_s"]
    time.sleep(0.2)
    assert client.get("/mill/state").json()["t_s"] > t0  # still rolling


def test_state_is_queryable_over_zenoh_and_the_mill_is_alive(live_server, zenoh_session, wait_for):
    mill = live_server.mill
    replies = wait_for(lambda: list(zenoh_session.get(keys.state(mill), timeout=2.0)), what="a state reply")
    state = json.loads(replies[0].ok.payload.to_bytes())
    assert state["mill"] == mill and state["rolling"] is True and len(state["loopers"]) == 6
    assert state["telemetry"]["dropped"] == 0 and state["telemetry"]["drop_fraction"] == 0.0
    alive = [str(r.ok.key_expr) for r in zenoh_session.liveliness().get(keys.alive(mill), timeout=2.0) if r.ok]
    assert alive == [keys.alive(mill)]


def test_controller_switch_is_synthesized_off_the_loop_then_applied(live_server, client, telemetry, wait_for):
    mill = live_server.mill
    assert (
        client.put("/mill/loopers/6/controller", json={"controller": "fuzzy"})
        .json()["detail"]
        .startswith("controller: Input should be 'pid'")
    )
    response = client.put("/mill/loopers/6/controller", json={"controller": "hinf"})
    assert response.status_code == 202 and response.json()["status"] == "synthesizing"
    switched = wait_for(
        lambda: [e for e in events_of(telemetry, mill, "controller_switched") if e["looper"] == 6],
        timeout_s=60,
        what="controller_switched",
        poll_s=0.05,
    )
    assert switched[-1]["controller"] == "hinf" and switched[-1]["previous"] == LIVE_CONTROLLER
    assert switched[-1]["gamma"] > 0
    t_switch = switched[-1]["t"]
    time.sleep(0.3)
    after = [p for _, p in telemetry.of(keys.looper_telemetry(6, mill)) if p["t"] >= t_switch]
    assert after and all(p["controller"] == "hinf" for p in after)
    # the new controller holds the looper on its reference (Simulation.switch_controller is bumpless)
    assert max(abs(p["theta_deg"] - p["theta_ref_deg"]) for p in after) < 0.05
    assert looper_state(client, 6)["controller"] == "hinf"


def test_coil_change_synthesizes_then_switches_and_archives_each_coil(live_server, client, telemetry, wait_for):
    mill = live_server.mill
    document = yaml.safe_load((SCHEDULES_DIR / "paper-table2.yaml").read_text())
    document["name"] = "paper-table2-9mpa"
    # a tension no earlier run used, so the synthesis is not a cache hit and "synthesizing" lasts
    sigma_mpa = round(9.0 + random.uniform(0.0, 1e-3), 7)
    document["looper_defaults"]["sigma_ref_mpa"] = sigma_mpa
    before = client.get("/mill/state").json()
    response = client.put("/mill/schedule", json={"schedule": document, "controller": "hinf"})
    assert response.status_code == 202, response.text
    assert response.json()["status"] == "synthesizing" and response.json()["name"] == "paper-table2-9mpa"
    during = client.get("/mill/state").json()
    assert during["status"] == "synthesizing" and during["pending"]["schedule"]["name"] == "paper-table2-9mpa"
    assert during["rolling"] and during["coil"] == before["coil"]  # the old coil rolls on meanwhile
    assert client.put("/mill/schedule", json={"schedule_name": "paper-table2"}).status_code == 409
    state = next_coil_rolling(client, before, wait_for, timeout_s=90)
    assert state["schedule"]["name"] == "paper-table2-9mpa"
    # MPa -> Pa -> MPa is exact for most values, not all: the same tension to the last digits
    assert all(lp["sigma_ref_mpa"] == pytest.approx(sigma_mpa, rel=1e-12) for lp in state["loopers"])
    assert all(lp["controller"] == "hinf" for lp in state["loopers"])
    hit = wait_for(
        lambda: telemetry.first(
            keys.looper_telemetry(1, mill), lambda p: p["sigma_ref_mpa"] == pytest.approx(sigma_mpa)
        ),
        what="the new tension in telemetry",
    )
    assert hit[1]["controller"] == "hinf"
    loaded = [e for e in events_of(telemetry, mill, "schedule_loaded") if e["coil"] == state["coil"]]
    assert loaded and loaded[0]["schedule_id"] == state["schedule"]["id"]

    # the previous coil's archive is finished and complete; the new one is being written
    live_dir = live_server.settings.archive_dir / "live"
    finished = wait_for(
        lambda: [p for p in sorted(live_dir.glob("*.mcap")) if archive_info(p).complete],
        timeout_s=10,
        what="a finished coil archive",
    )
    info = archive_info(finished[0])
    assert info.metadata["millsim"]["kind"] == "live-coil" and info.attachments == ["schedule.yaml"]
    gains = json.loads(info.metadata["millsim"]["controllers"])
    assert set(gains) == {str(n) for n in range(1, 7)} and all(g["gamma"] > 0 for g in gains.values())
    looper_counts = [info.channels[keys.looper_telemetry(n, mill)] for n in range(1, 7)]
    rate = live_server.settings.live_archive_rate_hz
    assert max(looper_counts) - min(looper_counts) <= 1
    assert looper_counts[0] == pytest.approx(info.duration_s * rate, abs=2)
    with open(finished[0], "rb") as stream:
        reader = make_reader(stream)
        times = [m.log_time for _, ch, m in reader.iter_messages(topics=[keys.looper_telemetry(4, mill)])]
    assert times == sorted(times) and times[1] - times[0] == round(1e9 / rate)
    first = next(iter_messages(finished[0], [keys.looper_telemetry(4, mill)]))
    assert first.log_time_ns == round(first.payload["t"] * 1e9)


def test_a_stalled_subscriber_never_stalls_the_mill(zenoh_endpoint, wait_for):
    """A subscriber that takes 20 ms per sample of a 1 kHz stream: samples drop and are counted, time keeps pace."""
    stored = ScheduleStore(None).add_file(SCHEDULES_DIR / "paper-table2.yaml")
    design = design_coil(CoilPlan(stored.schedule, stored.id, stored.document, "ismc-hinf"))
    bus = ZenohBus.open("stalled", listen=[zenoh_endpoint], queue_size=100)
    designer = cf.ThreadPoolExecutor(1)
    mill = LiveMill(LiveConfig(mill="stalled", record_every=1), bus, designer)
    session = zenoh.open(build_config("peer", listen=[], connect=[zenoh_endpoint]))
    subscriber = session.declare_subscriber(keys.everything("stalled"), lambda sample: time.sleep(0.02))
    try:
        mill.start()
        mill.install_coil(design)
        wait_for(lambda: mill.state()["rolling"], what="the mill to roll")
        start_wall, start = time.monotonic(), mill.state()
        wait_for(lambda: mill.state()["telemetry"]["dropped"] > 0, timeout_s=10, what="the first drops")
        time.sleep(1.0)
        wall_s, end = time.monotonic() - start_wall, mill.state()
        assert end["t_s"] - start["t_s"] >= 0.9 * wall_s  # simulated time kept pace with the wall clock
        assert end["overruns"] == 0 and end["coil"] == start["coil"]
        assert end["telemetry"]["dropped"] > 0 and 0.0 < end["telemetry"]["drop_fraction"] < 1.0
        assert end["telemetry"]["queue_depth"] <= 100
    finally:
        mill.close()
        subscriber.undeclare()
        session.close()
        bus.close()
        designer.shutdown()


def test_a_long_coil_is_archived_in_segments_with_no_sample_lost_between_them(zenoh_endpoint, tmp_path, wait_for):
    """A coil may roll for weeks: its archive is cut every archive_segment_s of rolling, each part a complete file."""
    stored = ScheduleStore(None).add_file(SCHEDULES_DIR / "paper-table2.yaml")
    design = design_coil(CoilPlan(stored.schedule, stored.id, stored.document, "ismc-hinf"))
    bus = ZenohBus.open("segments", listen=[zenoh_endpoint])
    designer = cf.ThreadPoolExecutor(1)
    mill = LiveMill(
        LiveConfig(mill="segments", record_every=10, archive_dir=tmp_path, archive_segment_s=0.5), bus, designer
    )
    try:
        mill.start()
        mill.install_coil(design)
        wait_for(
            lambda: (mill.state()["archive"] or {}).get("part", 0) >= 4,
            timeout_s=20,
            what="the fourth segment",
        )
    finally:
        mill.close()
        bus.close()
        designer.shutdown()
    infos = sorted(
        (archive_info(p) for p in (tmp_path / "live").glob("*.mcap")),
        key=lambda info: int(info.metadata["millsim"]["part"]),
    )
    parts = [info.path for info in infos]
    assert [p.name.endswith(f"-part{k:03d}.mcap") for k, p in enumerate(parts[1:], 2)] == [True] * (len(parts) - 1)
    assert all(info.complete for info in infos) and len(parts) >= 4
    times = [m.log_time_ns for p in parts for m in iter_messages(p, [keys.looper_telemetry(4, "segments")])]
    assert times == sorted(times) and set(map(int, (a - b for a, b in zip(times[1:], times[:-1])))) == {10_000_000}
    assert infos[0].path.name.endswith("-coil0001.mcap") and infos[1].metadata["millsim"]["coil"] == "1"


def test_pruning_deletes_the_oldest_archives_and_never_the_open_one(tmp_path):
    files = []
    for k in range(5):
        path = tmp_path / f"coil{k}.mcap"
        path.write_bytes(b"x" * 1000)
        os.utime(path, (1000 + k, 1000 + k))
        files.append(path)
    deleted = prune_archives(tmp_path, keep_bytes=2500, keep=files[0])  # the oldest is the one being written
    assert deleted == files[1:4] and sorted(tmp_path.glob("*.mcap")) == [files[0], files[4]]


def test_a_coil_change_naming_a_looper_the_schedule_lacks_is_refused_before_synthesis(client):
    response = client.put("/mill/schedule", json={"schedule_name": "paper-table2", "loopers": {"9": "hinf"}})
    assert response.status_code == 422
    assert response.json()["detail"] == "loopers: 9 is not a looper of this mill (1..6)"
    assert client.get("/mill/state").json()["pending"]["schedule"] is None


def test_the_live_mill_delays_its_commands_by_the_configured_periods(zenoh_endpoint, wait_for):
    """With ``control_delay_periods`` = 1 the speed reference of looper 4's stand moves one period after the
    command that moved it (the telemetry's u0 + u1, at 1 kHz)."""
    import numpy as np

    from tests.services.conftest import Collector

    stored = ScheduleStore(None).add_file(SCHEDULES_DIR / "paper-table2.yaml")
    design = design_coil(CoilPlan(stored.schedule, stored.id, stored.document, "ismc-hinf"))
    bus = ZenohBus.open("delayed", listen=[zenoh_endpoint])
    designer = cf.ThreadPoolExecutor(1)
    mill = LiveMill(LiveConfig(mill="delayed", record_every=1, control_delay_periods=1), bus, designer)
    session = zenoh.open(build_config("peer", listen=[], connect=[zenoh_endpoint]))
    collector = Collector()
    subscriber = session.declare_subscriber(keys.everything("delayed"), collector)
    looper_key, stand_key = keys.looper_telemetry(4, "delayed"), keys.stand_telemetry(4, "delayed")
    try:
        mill.start()
        mill.install_coil(design)
        wait_for(lambda: mill.state()["rolling"], what="the mill to roll")
        assert mill.state()["control_delay_periods"] == 1
        step_t = mill.request_setpoint(4, sigma_mpa=9.0).result(timeout=10).t_s  # moves the commands
        after = lambda key: [p for _, p in collector.of(key) if p["t"] > step_t + 0.01]
        wait_for(lambda: min(len(after(looper_key)), len(after(stand_key))) > 300, timeout_s=20, what="samples")
    finally:
        mill.close()
        subscriber.undeclare()
        session.close()
        bus.close()
        designer.shutdown()
    command = {p["t"]: p["u0"][1] + p["u1"][1] for p in after(looper_key)}  # cm/s
    speed_ref = {p["t"]: p["speed_ref_m_s"] for p in after(stand_key)}
    times = sorted(set(command) & set(speed_ref))[:300]
    assert np.allclose(np.diff(times), 1e-3)  # consecutive periods (a lost sample would break the pairing)
    moved = np.diff([speed_ref[t] for t in times])
    commanded = 0.01 * np.diff([command[t] for t in times])
    np.testing.assert_allclose(moved[1:], commanded[:-1], rtol=0, atol=1e-9)  # one period later
    assert np.max(np.abs(moved - commanded)) > 1e-6  # and not in the same period


class _UnevenBus:
    """The real bus, its publishing held up for 2 ms every 130 messages (about every tenth block of 1 ms), so
    that the telemetry thread still formats a block when the pacing thread advances the next ones."""

    def __init__(self, bus):
        self.bus, self.published = bus, 0

    def publish(self, key, payload):
        self.published += 1
        if self.published % 130 == 0:
            time.sleep(0.002)
        return self.bus.publish(key, payload)

    def publish_event(self, t, kind, detail, **fields):
        return self.bus.publish_event(t, kind, detail, **fields)

    def stats(self):
        return self.bus.stats()


def test_records_given_back_to_the_engine_never_corrupt_a_sample(zenoh_endpoint, wait_for):
    """The pacing thread gives each block's records back before advancing, once the telemetry thread has let
    go of them; every sample published (1 kHz, blocks of 1 ms, a setpoint step to make every period differ)
    equals the same run replayed offline, and both reuse and refusal happened."""
    import numpy as np

    from millsim.sim.engine import Simulation
    from millsim.units import DEG, KNM, MPA
    from tests.services.conftest import Collector

    stored = ScheduleStore(None).add_file(SCHEDULES_DIR / "paper-table2.yaml")
    design = design_coil(CoilPlan(stored.schedule, stored.id, stored.document, "ismc-hinf"))
    bus = ZenohBus.open("reused", listen=[zenoh_endpoint], queue_size=100_000)
    designer = cf.ThreadPoolExecutor(1)
    config = LiveConfig(mill="reused", record_every=1, block_periods=1)
    mill = LiveMill(config, _UnevenBus(bus), designer)
    session = zenoh.open(build_config("peer", listen=[], connect=[zenoh_endpoint]))
    collector = Collector()
    key = keys.looper_telemetry(4, "reused")
    subscriber = session.declare_subscriber(key, collector)
    try:
        mill.start()
        mill.install_coil(design)
        wait_for(lambda: mill.state()["rolling"], what="the mill to roll")
        step_t = mill.request_setpoint(4, sigma_mpa=9.0).result(timeout=10).t_s
        wait_for(lambda: len(collector.of(key)) > 2000 + step_t * 1000, timeout_s=30, what="2 s of samples")
    finally:
        mill.close()
        subscriber.undeclare()
        session.close()
        bus.close()
        designer.shutdown()
    assert mill.records_given_back > 0 and mill.records_kept > 0  # both paths were taken
    samples = {round(p["t"] * 1000): p for _, p in collector.of(key)}
    last, k_step = max(samples), round(step_t * 1000)
    replay = Simulation(design.params, list(design.controllers), record_every=1)
    zeros = np.zeros((1, replay.layout.n_disturbances))
    blocks = [replay.advance(zeros) for _ in range(k_step)]
    replay.set_setpoint(4, sigma_pa=9.0 * MPA)
    blocks += [replay.advance(zeros) for _ in range(last + 1 - k_step)]
    lay, j = replay.layout, 3
    ks = sorted(samples)
    assert len(ks) > 1500 and ks[-1] - k_step > 1000
    for field, want in (
        ("theta_deg", lambda b: b.x[0, lay.theta][j] / DEG),
        ("sigma_mpa", lambda b: b.x[0, lay.sigma][j] / MPA),
        ("torque_knm", lambda b: b.x[0, lay.torque][j] / KNM),
        ("u0", lambda b: b.u0[0, j].tolist()),
        ("s", lambda b: b.s[0, j].tolist()),
    ):
        np.testing.assert_allclose(
            [samples[k][field] for k in ks], [want(blocks[k]) for k in ks], rtol=1e-12, atol=1e-15, err_msg=field
        )
    sigma = [samples[k]["sigma_mpa"] for k in ks if k > k_step]
    assert np.min(np.abs(np.diff(sigma[:300]))) > 0.0  # every period differs: a sample from another one would show


def test_a_coil_change_to_a_plant_wide_design_designs_all_loopers_together(live_server, client, wait_for):
    before = client.get("/mill/state").json()
    response = client.put("/mill/schedule", json={"schedule_name": "thin", "controller": "plant-ismc-h2hinf"})
    assert response.status_code == 202, response.text
    state = next_coil_rolling(client, before, wait_for, timeout_s=110)
    assert state["schedule"]["name"] == "thin"
    assert [lp["controller"] for lp in state["loopers"]] == ["plant-ismc-h2hinf"] * 6
    time.sleep(0.5)
    after = client.get("/mill/state").json()
    assert after["t_s"] > state["t_s"] and all(
        abs(lp["theta_deg"] - lp["theta_ref_deg"]) < 0.05 for lp in after["loopers"]
    )


def test_plant_wide_designs_of_two_criteria_are_refused_before_synthesis(client):
    body = {"schedule_name": "paper-table2", "controller": "plant-hinf", "loopers": {"3": "plant-h2hinf"}}
    response = client.put("/mill/schedule", json=body)
    assert response.status_code == 422
    assert "plant-wide designs of different criteria (plant-h2hinf, plant-hinf)" in response.json()["detail"]
    assert client.get("/mill/state").json()["pending"]["schedule"] is None


def test_lag_statistics_cover_the_last_window_their_maximum_too():
    """Issue 12: ``lag_ms.max`` ran from the coil's start, not over the last minute as documented."""
    lag = LagStats(window=100)
    lag.add(2.0)  # one stall long ago
    for _ in range(100):
        lag.add(0.001)
    summary = lag.summary_ms()
    assert summary["max"] == pytest.approx(1.0) and summary["blocks"] == 101
    count = lag.count
    lag.add(0.005)
    assert list(lag.since(count)) == [0.005]
