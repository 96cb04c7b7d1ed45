"""The live mill degrades, it does not loop: a schedule that keeps faulting is given up after three faults
within ten seconds (for the last good one, or a hold), and a coil change that synthesizes too long is
cancelled, by its timeout or by request, with its design process killed."""

import concurrent.futures as cf
import copy
import json
import random
import time
from dataclasses import replace

import psutil
import pytest
import yaml
import zenoh

from millsim.errors import MillsimError
from services.bus import keys
from services.bus.zenoh_bus import ZenohBus, build_config
from services.live.coils import CoilPlan, MillBusy, design_coil
from services.live.config import LiveConfig
from services.live.mill import LiveMill
from services.procs import pool_processes
from services.schedule_store import ScheduleStore
from services.shipped import SCHEDULES_DIR
from tests.services.conftest import Collector

pytestmark = [pytest.mark.service, pytest.mark.timeout(180)]

TABLE2 = yaml.safe_load((SCHEDULES_DIR / "paper-table2.yaml").read_text())


@pytest.fixture(scope="module")
def designs():
    """The paper schedule's coil, and a copy named ``diverging`` whose gains push every looper away (x -5):
    its plant diverges about 0.1 s after each start."""
    stored = ScheduleStore(None).add_file(SCHEDULES_DIR / "paper-table2.yaml")
    good = design_coil(CoilPlan(stored.schedule, stored.id, stored.document, "hinf"))
    plan = replace(
        good.plan, schedule=good.plan.schedule.model_copy(update={"name": "diverging"}), schedule_id="d" * 16
    )
    bad = replace(good, plan=plan, controllers=tuple(replace(c, K=-5.0 * c.K) for c in good.controllers))
    return good, bad


@pytest.fixture
def mill_on_bus(zenoh_endpoint, tmp_path):
    """A live mill on a real Zenoh bus with its archives under ``tmp_path``, and a subscriber on its events."""
    bus = ZenohBus.open("faults", listen=[zenoh_endpoint])
    designer = cf.ThreadPoolExecutor(1)
    mill = LiveMill(LiveConfig(mill="faults", record_every=10, archive_dir=tmp_path), bus, designer)
    session = zenoh.open(build_config("peer", listen=[], connect=[zenoh_endpoint]))
    events = Collector()
    subscriber = session.declare_subscriber(keys.events("faults"), events)
    mill.start()
    try:
        yield mill, events
    finally:
        mill.close()
        subscriber.undeclare()
        session.close()
        bus.close()
        designer.shutdown()


def faults_of(events):
    return [e for _, e in events.of(keys.events("faults")) if e["kind"] == "fault"]


def test_a_schedule_that_keeps_faulting_is_given_up_for_the_last_good_one(mill_on_bus, designs, tmp_path, wait_for):
    mill, events = mill_on_bus
    good, bad = designs
    mill.install_coil(good)
    wait_for(lambda: mill.state()["rolling"], what="the good coil to roll")
    mill.install_coil(bad)
    state = wait_for(lambda: (lambda s: s if s["status"] == "faulted" else None)(mill.state()), timeout_s=10)
    assert state["fault"]["name"] == "diverging" and state["fault"]["faults"] == 3
    assert state["fault"]["action"] == "returned to paper-table2"
    assert state["rolling"] and state["schedule"]["name"] == "paper-table2"
    assert "stopped retrying it, returned to paper-table2" in state["last_error"]
    time.sleep(1.5)  # no retry follows: the loop ran 35 coils a second before
    after = mill.state()
    assert after["faults"] == 3 and after["coil"] == state["coil"] and after["t_s"] > state["t_s"]
    details = [e["detail"] for e in wait_for(lambda: (lambda f: f if len(f) == 3 else None)(faults_of(events)))]
    assert sum("restarted from the trim" in d for d in details) == 2 and "stopped retrying" in details[-1]
    # the good coil, the diverging one and its two restarts, the good one again: five archives, not hundreds
    # (the telemetry thread opens a coil's archive at its first block: on a loaded runner, a moment later)
    archives = lambda: list((tmp_path / "live").glob("*.mcap"))
    wait_for(lambda: len(archives()) >= 5, what="the fifth coil's archive")
    time.sleep(0.5)
    assert len(archives()) == 5


def test_with_no_good_schedule_to_return_to_the_mill_holds_until_the_next_coil(mill_on_bus, designs, wait_for):
    mill, _ = mill_on_bus
    good, bad = designs
    mill.install_coil(bad)
    state = wait_for(lambda: (lambda s: s if s["status"] == "faulted" else None)(mill.state()), timeout_s=10)
    assert state["fault"]["action"] == "holding" and not state["rolling"]
    with pytest.raises(MillBusy, match="holding after repeated faults"):
        mill.request_setpoint(4, theta_deg=21.0).result(timeout=5)
    with pytest.raises(MillsimError, match="holding after repeated faults"):
        mill.request_controller(4, "hinf")
    mill.install_coil(good)
    state = wait_for(lambda: (lambda s: s if s["rolling"] else None)(mill.state()), timeout_s=10)
    assert state["status"] == "rolling" and state["fault"] is None and state["schedule"]["name"] == "paper-table2"


def _slow_coil(name: str) -> dict:
    """A schedule no earlier design used (a tension drawn from the OS, whatever seeded ``random``), so its
    synthesis takes seconds: six mixed H2/H-infinity designs and a PID tuning, 4-5 s on this VM."""
    document = copy.deepcopy(TABLE2)
    document["name"] = name
    document["looper_defaults"]["sigma_ref_mpa"] = round(8.0 + random.SystemRandom().uniform(0.0, 1.0), 6)
    return {"schedule": document, "controller": "h2hinf", "loopers": {"4": "pid"}}


def _design_pids(server) -> set[int]:
    return {p.pid for p in pool_processes(server.runtime.designer._executor)}


def test_a_coil_change_is_cancelled_by_request_with_its_design_process(hostile_server, wait_for):
    with hostile_server.client() as client:
        before = client.get("/mill/state").json()
        designers = _design_pids(hostile_server)
        assert client.put("/mill/schedule", json=_slow_coil("slow-a")).status_code == 202
        busy = client.put("/mill/schedule", json=_slow_coil("slow-b"))
        assert busy.status_code == 409 and "DELETE /mill/schedule/pending" in busy.json()["detail"]
        cancelled = client.delete("/mill/schedule/pending")
        assert cancelled.status_code == 200 and cancelled.json()["name"] == "slow-a"
        state = client.get("/mill/state").json()
        assert state["pending"]["schedule"] is None and state["coil"] == before["coil"] and state["rolling"]
        assert state["last_error"] == "schedule slow-a: cancelled by request"
        wait_for(lambda: not any(psutil.pid_exists(pid) for pid in designers), what="the design process to go")
        assert _design_pids(hostile_server) - designers  # a fresh one took its place
        assert client.delete("/mill/schedule/pending").status_code == 404


def test_a_coil_change_that_synthesizes_too_long_is_cancelled_by_its_timeout(hostile_server, wait_for):
    timeout_s = hostile_server.settings.coil_design_timeout_s
    with hostile_server.client() as client:
        coil = client.get("/mill/state").json()["coil"]
        assert client.put("/mill/schedule", json=_slow_coil("slow-c")).status_code == 202
        state = wait_for(
            lambda: (lambda s: s if s["pending"]["schedule"] is None else None)(client.get("/mill/state").json()),
            timeout_s=timeout_s + 10,
            what="the timeout",
        )
        assert state["last_error"] == f"schedule slow-c: its synthesis took longer than {timeout_s:g} s " + (
            "(coil_design_timeout_s)"
        ), json.dumps({k: state[k] for k in ("coil", "schedule", "status", "pending", "last_error")})
        assert state["coil"] == coil and state["rolling"]
        assert json.dumps(state)  # the state stays plain JSON throughout
