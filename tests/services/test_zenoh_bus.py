"""ZenohBus against real Zenoh sessions on 127.0.0.1: explicit endpoints, scouting off."""

import json
import socket
import threading
import time

import pytest
import zenoh

from services.bus import keys
from services.bus.zenoh_bus import BusError, ZenohBus, build_config

pytestmark = [pytest.mark.service, pytest.mark.timeout(30)]

LOOPER_SAMPLE = {
    "t": 0.0,
    "theta_deg": 20.1,
    "omega_deg_s": 0.01,
    "sigma_mpa": 5.2,
    "torque_knm": 1.3,
    "speed_m_s": 5.1,
    "theta_ref_deg": 20.0,
    "sigma_ref_mpa": 5.0,
    "u0": [0.1, 0.2],
    "u1": [0.3, 0.4],
    "s": [0.0, 0.0],
    "controller": "hinf",
    "seq": 0,
}


def free_endpoint() -> str:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


def wait_for(predicate, timeout_s=5.0, what="condition"):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.01)


class Collector:
    """Subscriber callback that keeps decoded samples per key."""

    def __init__(self):
        self.lock = threading.Lock()
        self.samples: dict[str, list[dict]] = {}

    def __call__(self, sample):
        with self.lock:
            self.samples.setdefault(str(sample.key_expr), []).append(json.loads(sample.payload.to_bytes()))

    def count(self, key=None):
        with self.lock:
            return sum(len(v) for k, v in self.samples.items() if key is None or k == key)

    def seqs(self, key):
        with self.lock:
            return [s["seq"] for s in self.samples.get(key, [])]

    def clear(self):
        with self.lock:
            self.samples.clear()


@pytest.fixture
def endpoint():
    return free_endpoint()


@pytest.fixture
def bus(endpoint):
    bus = ZenohBus.open(listen=[endpoint])
    yield bus
    bus.close()


@pytest.fixture
def remote(endpoint):
    """A second session, connected to the bus's listen endpoint only."""
    session = zenoh.open(build_config("peer", listen=[], connect=[endpoint]))
    yield session
    session.close()


def subscribe_and_sync(bus, remote, topics):
    """Subscribe `remote` to the mill and publish probes until each topic has reached it."""
    collector = Collector()
    subscriber = remote.declare_subscriber(keys.everything(), collector)

    def all_arrived():
        for key in topics:
            if collector.count(key) == 0:
                bus.publish(key, {"seq": -1})
        return all(collector.count(key) for key in topics)

    wait_for(all_arrived, what="the subscription to reach the bus")
    wait_for(lambda: bus.stats()["queue_depth"] == 0, what="probes to leave")
    time.sleep(0.1)  # let in-flight probes land before counting
    collector.clear()
    return collector, subscriber


def config_value(conf, key):
    # Config.get_json returns the JSON text of the value, not the value.
    return json.loads(conf.get_json(key))


def test_config_sets_explicit_endpoints_and_turns_scouting_off():
    conf = build_config("peer", listen=["tcp/127.0.0.1:1"], connect=["tcp/127.0.0.1:2"])
    assert config_value(conf, "mode") == "peer"
    assert config_value(conf, "listen/endpoints") == ["tcp/127.0.0.1:1"]
    assert config_value(conf, "connect/endpoints") == ["tcp/127.0.0.1:2"]
    assert config_value(conf, "scouting/multicast/enabled") is False
    assert config_value(conf, "scouting/gossip/enabled") is False


def test_client_mode_needs_a_router_to_connect_to():
    with pytest.raises(ValueError, match="connect endpoints"):
        build_config("client")
    assert config_value(build_config("client", connect=["tcp/127.0.0.1:3"]), "listen/endpoints") == []


def test_config_file_is_the_base_and_arguments_override_it(tmp_path):
    path = tmp_path / "zenoh.json5"
    path.write_text(
        '{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:9"] }, scouting: { multicast: { enabled: true } } }'
    )
    conf = build_config(config_file=path)
    assert config_value(conf, "listen/endpoints") == ["tcp/127.0.0.1:9"]
    assert config_value(conf, "scouting/multicast/enabled") is False


def test_open_on_a_taken_port_raises_bus_error(bus, endpoint):
    with pytest.raises(BusError, match="Address already in use") as err:
        ZenohBus.open(listen=[endpoint])
    assert "\n" not in str(err.value) and ".rs:" not in str(err.value)


def test_telemetry_arrives_in_order_with_seq(bus, remote):
    key = keys.looper_telemetry(4)
    collector, _sub = subscribe_and_sync(bus, remote, [key])
    for seq in range(500):
        assert bus.publish(key, {**LOOPER_SAMPLE, "t": seq * 1e-3, "seq": seq})
    wait_for(lambda: collector.count(key) == 500, what="500 samples")
    assert collector.seqs(key) == list(range(500))
    with collector.lock:
        last = collector.samples[key][-1]
    assert last == {**LOOPER_SAMPLE, "t": 0.499, "seq": 499}
    assert bus.stats()["dropped"] == 0


def test_one_second_of_six_keys_at_1khz_fits_the_default_queue(bus, remote):
    topics = [keys.looper_telemetry(n) for n in range(1, 5)] + [keys.stand_telemetry(n) for n in (1, 2)]
    collector, _sub = subscribe_and_sync(bus, remote, topics)
    before = bus.stats()
    for seq in range(1000):  # as fast as we can: a worst-case burst of one second of telemetry
        for key in topics:
            bus.publish(key, {**LOOPER_SAMPLE, "seq": seq})
    wait_for(lambda: collector.count() == 6000, timeout_s=20, what="6000 samples")
    after = bus.stats()
    assert after["dropped"] == before["dropped"]
    assert after["published"] - before["published"] == 6000
    assert all(collector.seqs(key) == list(range(1000)) for key in topics)


def test_full_queue_drops_and_counts(endpoint, monkeypatch):
    bus = ZenohBus.open(listen=[endpoint], queue_size=8)
    try:
        entered, release = threading.Event(), threading.Event()
        send = bus._send_batch

        def stalled_send(batch):  # the network is stuck: the sender holds its batch
            entered.set()
            release.wait(10)
            send(batch)

        monkeypatch.setattr(bus, "_send_batch", stalled_send)
        key = keys.looper_telemetry(1)
        assert bus.publish(key, {"seq": 0})
        assert entered.wait(5)
        accepted = [bus.publish(key, {"seq": i}) for i in range(1, 21)]
        assert accepted == [True] * 8 + [False] * 12
        assert bus.stats() == {"published": 0, "dropped": 12, "failed": 0, "queue_depth": 8}
        release.set()
        wait_for(lambda: bus.stats()["published"] == 9, what="the backlog to leave")
    finally:
        release.set()
        bus.close()


def test_publish_refuses_wildcards_and_non_finite_values(bus):
    with pytest.raises(BusError, match="wildcard"):
        bus.publish("millsim/hsm/looper/*/telemetry", {"seq": 0})
    with pytest.raises(ValueError, match="'sigma_mpa'"):
        bus.publish(keys.looper_telemetry(1), {"sigma_mpa": float("nan")})
    with pytest.raises(ValueError, match="event kind"):
        bus.publish_event(0.0, "explosion", "no such kind")


def test_events_carry_kind_and_detail(bus, remote):
    collector, _sub = subscribe_and_sync(bus, remote, [keys.events()])
    bus.publish_event(1.25, "controller_switched", "hinf -> ismc", looper=3)
    wait_for(lambda: collector.count(keys.events()) == 1, what="the event")
    with collector.lock:
        assert collector.samples[keys.events()] == [
            {"t": 1.25, "kind": "controller_switched", "detail": "hinf -> ismc", "looper": 3}
        ]


def put_when_matched(remote, key, payloads):
    publisher = remote.declare_publisher(key)
    # matching_status is an object, not a bool: read .matching.
    wait_for(lambda: publisher.matching_status.matching, what="the bus's setpoint subscriber")
    for payload in payloads:
        publisher.put(payload)
    return publisher


def test_setpoints_reach_the_callback_and_bad_ones_carry_an_error(bus, remote):
    received = []
    bus.on_setpoint(lambda looper, payload, error: received.append((looper, payload, error)))
    put_when_matched(
        remote, keys.looper_setpoint(3), [b'{"theta_deg": 21.0, "sigma_mpa": 6.5}', b"{oops", b'{"theta": 1}']
    )
    wait_for(lambda: len(received) == 3, what="three setpoints")
    assert received[0] == (3, {"theta_deg": 21.0, "sigma_mpa": 6.5}, None)
    assert received[1][:2] == (3, None) and received[1][2].startswith("payload: not valid JSON")
    assert received[2] == (3, None, "theta: unknown field")


def test_setpoints_of_another_mill_are_not_seen(bus, remote):
    received = []
    bus.on_setpoint(lambda *args: received.append(args))
    other = remote.declare_publisher(keys.looper_setpoint(1, mill="m2"))
    other.put(b'{"theta_deg": 1.0}')
    put_when_matched(remote, keys.looper_setpoint(2), [b'{"theta_deg": 2.0}'])
    wait_for(lambda: len(received) == 1, what="the hsm setpoint")
    time.sleep(0.1)
    assert received == [(2, {"theta_deg": 2.0}, None)]


def get_replies(remote, key, timeout_s=5.0):
    """Query until the queryable is known to the remote session; returns the replies."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        replies = list(remote.get(key, timeout=1.0))
        if replies:
            return replies
        time.sleep(0.05)
    raise AssertionError(f"no reply on {key} within {timeout_s} s")


def test_state_queryable_answers_with_the_snapshot(bus, remote):
    bus.serve_state(lambda: {"mode": "rolling", "t": 12.5, "loopers": [1, 2]})
    replies = get_replies(remote, keys.state())
    assert len(replies) == 1 and replies[0].ok is not None
    assert str(replies[0].ok.key_expr) == keys.state()
    assert json.loads(replies[0].ok.payload.to_bytes()) == {"mode": "rolling", "t": 12.5, "loopers": [1, 2]}


def test_state_queryable_reports_a_failing_snapshot_as_an_error(bus, remote):
    def broken():
        raise RuntimeError("mill not started")

    bus.serve_state(broken)
    replies = get_replies(remote, keys.state())
    assert replies[0].ok is None
    assert json.loads(replies[0].err.payload.to_bytes()) == {"error": "RuntimeError: mill not started"}


def test_liveliness_token_is_visible_until_close(endpoint, remote):
    bus = ZenohBus.open(listen=[endpoint])
    try:

        def alive_keys():
            return [str(r.ok.key_expr) for r in remote.liveliness().get(keys.alive(), timeout=1.0) if r.ok]

        wait_for(lambda: alive_keys() == [keys.alive()], what="the liveliness token")
    finally:
        bus.close()
    wait_for(lambda: alive_keys() == [], what="the token to vanish")


def test_close_is_idempotent_and_later_publishes_count_as_drops(endpoint):
    with ZenohBus.open(listen=[endpoint]) as bus:
        bus.publish(keys.events(), {"t": 0.0, "kind": "fault", "detail": "x"})
    bus.close()
    assert bus.publish(keys.events(), {"t": 0.0}) is False
    assert bus.stats() == {"published": 1, "dropped": 1, "failed": 0, "queue_depth": 0}
