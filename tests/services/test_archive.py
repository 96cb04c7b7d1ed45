"""MCAP archives written by ArchiveWriter and read back, finished, cut short and killed."""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import SeekingReader

from services.archive.export import csv_name, export_csv
from services.archive.reader import archive_info, is_complete, iter_messages
from services.archive.writer import ArchiveError, ArchiveWriter
from services.bus import keys

pytestmark = pytest.mark.timeout(60)

REPO = Path(__file__).resolve().parents[2]
LOOPER = {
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
    "s": [0.0, -0.5],
    "controller": "hinf",
    "seq": 0,
}
STAND = {"t": 0.0, "speed_m_s": 5.0, "speed_ref_m_s": 5.0, "exit_thickness_mm": 3.2, "forward_slip": 0.04, "seq": 0}
SCHEDULE = b"stands: 7\nstrip_width_m: 1.25\n"
MS = 1_000_000


def write_run(path, n_steps=200, **writer_options):
    """Two loopers and one stand at 1 kHz of simulated time, plus two events."""
    with ArchiveWriter(
        path,
        metadata={"schedule": "demo", "controller": "hinf"},
        attachments={"schedule.yaml": SCHEDULE},
        **writer_options,
    ) as archive:
        archive.write(keys.events(), "event", 0, {"t": 0.0, "kind": "schedule_loaded", "detail": "demo"})
        for step in range(n_steps):
            t = step * 1e-3
            for n in (1, 2):
                archive.write(
                    keys.looper_telemetry(n),
                    "looper_telemetry",
                    step * MS,
                    {**LOOPER, "t": t, "seq": step, "u0": [step, -step]},
                )
            archive.write(keys.stand_telemetry(1), "stand_telemetry", step * MS, {**STAND, "t": t, "seq": step})
        archive.add_metadata("kpi", {"sigma_rms_mpa": "0.12"})
        archive.write(
            keys.events(),
            "event",
            (n_steps - 1) * MS,
            {"t": (n_steps - 1) * 1e-3, "kind": "fault", "detail": "end", "looper": 2},
        )
    return archive


def test_round_trip_counts_metadata_and_attachment(tmp_path):
    path = tmp_path / "run.mcap"
    archive = write_run(path)
    assert archive.stats() == {"written": 602, "dropped": 0, "queue_depth": 0}
    info = archive_info(path)
    assert info.complete and is_complete(path)
    assert info.channels == {
        keys.events(): 2,
        keys.looper_telemetry(1): 200,
        keys.looper_telemetry(2): 200,
        keys.stand_telemetry(1): 200,
    }
    assert info.message_count == 602
    assert (info.start_ns, info.end_ns) == (0, 199 * MS)
    assert info.duration_s == pytest.approx(0.199)
    assert info.metadata["millsim"] == {"schedule": "demo", "controller": "hinf"}
    assert info.metadata["kpi"] == {"sigma_rms_mpa": "0.12"}
    assert info.metadata["millsim.archive"] == {"written": "602", "dropped": "0"}
    assert info.attachments == ["schedule.yaml"]


def test_file_has_one_jsonschema_per_kind_and_one_json_channel_per_topic(tmp_path):
    path = tmp_path / "run.mcap"
    write_run(path, n_steps=5)
    with open(path, "rb") as stream:
        reader = SeekingReader(stream)
        summary = reader.get_summary()
        attachment = next(iter(reader.iter_attachments()))
    schemas = {s.name: s for s in summary.schemas.values()}
    assert sorted(schemas) == ["millsim.Event", "millsim.LooperTelemetry", "millsim.StandTelemetry"]
    assert {s.encoding for s in schemas.values()} == {"jsonschema"}
    looper_props = json.loads(schemas["millsim.LooperTelemetry"].data)["properties"]
    assert set(looper_props) == set(LOOPER)
    assert sorted(c.topic for c in summary.channels.values()) == sorted(
        [keys.events(), keys.looper_telemetry(1), keys.looper_telemetry(2), keys.stand_telemetry(1)]
    )
    assert {c.message_encoding for c in summary.channels.values()} == {"json"}
    assert (attachment.name, attachment.media_type, attachment.data) == ("schedule.yaml", "application/yaml", SCHEDULE)


def test_iter_messages_filters_topics_and_keeps_order(tmp_path):
    path = tmp_path / "run.mcap"
    write_run(path, n_steps=50)
    messages = list(iter_messages(path, topics=[keys.looper_telemetry(2)]))
    assert [m.payload["seq"] for m in messages] == list(range(50))
    topic, log_time_ns, payload = messages[7]
    assert (topic, log_time_ns, payload["u0"]) == (keys.looper_telemetry(2), 7 * MS, [7, -7])


def test_export_csv_writes_one_flat_table_per_channel(tmp_path):
    path = tmp_path / "run.mcap"
    write_run(path, n_steps=20)
    files = export_csv(path, tmp_path / "csv")
    assert sorted(f.name for f in files) == sorted(csv_name(t) for t in archive_info(path).channels)
    with open(tmp_path / "csv" / "millsim_hsm_looper_1_telemetry.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 20
    assert list(rows[0]) == [
        "log_time_s",
        "t",
        "theta_deg",
        "omega_deg_s",
        "sigma_mpa",
        "torque_knm",
        "speed_m_s",
        "theta_ref_deg",
        "sigma_ref_mpa",
        "u0_0",
        "u0_1",
        "u1_0",
        "u1_1",
        "s_0",
        "s_1",
        "controller",
        "seq",
    ]
    assert (rows[5]["log_time_s"], rows[5]["u0_1"], rows[5]["s_1"]) == ("0.005", "-5", "-0.5")
    with open(tmp_path / "csv" / "millsim_hsm_events.csv", newline="") as handle:
        events = list(csv.DictReader(handle))
    # Events differ in their fields: the union is the header, missing cells are empty.
    assert [(e["kind"], e["looper"]) for e in events] == [("schedule_loaded", ""), ("fault", "2")]


def test_write_refuses_bad_input_naming_it(tmp_path):
    with ArchiveWriter(tmp_path / "run.mcap", metadata={}) as archive:
        with pytest.raises(ValueError, match="message kind 'setpoint'"):
            archive.write("millsim/hsm/x", "setpoint", 0, {})
        archive.write(keys.events(), "event", 0, {"t": 0.0, "kind": "fault", "detail": ""})
        with pytest.raises(ValueError, match="already carries 'event'"):
            archive.write(keys.events(), "looper_telemetry", 1, {})
        with pytest.raises(ValueError, match=r"log_time_ns 0\.5"):
            archive.write(keys.events(), "event", 0.5, {})
        with pytest.raises(ValueError, match="'theta_deg'"):
            archive.write(keys.looper_telemetry(1), "looper_telemetry", 1, {"theta_deg": float("inf")})
        with pytest.raises(ValueError, match="not str -> str"):
            archive.add_metadata("kpi", {"rms": 0.1})
    with pytest.raises(ArchiveError, match="closed"):
        archive.write(keys.events(), "event", 2, {"t": 0.0})
    archive.close()  # idempotent
    assert archive_info(tmp_path / "run.mcap").message_count == 1


def test_unwritable_path_fails_in_the_caller(tmp_path):
    with pytest.raises(FileNotFoundError):
        ArchiveWriter(tmp_path / "no" / "such" / "dir" / "run.mcap")


def test_live_mode_drops_and_counts_when_the_disk_stalls(tmp_path, monkeypatch):
    archive = ArchiveWriter(tmp_path / "run.mcap", queue_size=4, block_when_full=False)
    entered, release = threading.Event(), threading.Event()
    write_item = archive._write_item

    def stalled(registry, item):
        entered.set()
        release.wait(10)
        write_item(registry, item)

    monkeypatch.setattr(archive, "_write_item", stalled)
    try:
        key = keys.looper_telemetry(1)
        assert archive.write(key, "looper_telemetry", 0, {"seq": 0})
        assert entered.wait(5)
        accepted = [archive.write(key, "looper_telemetry", i, {"seq": i}) for i in range(1, 11)]
        assert accepted == [True] * 4 + [False] * 6
        assert archive.stats()["dropped"] == 6
    finally:
        release.set()
        archive.close()
    info = archive_info(tmp_path / "run.mcap")
    assert info.channels == {keys.looper_telemetry(1): 5}
    assert info.metadata["millsim.archive"] == {"written": "5", "dropped": "6"}


def chunk_spans(path):
    with open(path, "rb") as stream:
        summary = SeekingReader(stream).get_summary()
    return sorted(
        (c.chunk_start_offset, c.chunk_start_offset + c.chunk_length, c.message_end_time) for c in summary.chunk_indexes
    )


def test_archive_cut_mid_chunk_keeps_the_complete_chunks(tmp_path):
    path = tmp_path / "run.mcap"
    write_run(path, n_steps=1500, chunk_size=16 * 1024)
    chunks = chunk_spans(path)
    assert len(chunks) >= 4, "the test needs several chunks"
    cut_at = (chunks[2][0] + chunks[2][1]) // 2  # half way through the third chunk
    cut = tmp_path / "cut.mcap"
    with open(path, "rb") as src, open(cut, "wb") as dst:
        dst.write(src.read(cut_at))
    last_complete_ns = chunks[1][2]
    expected = [m for m in iter_messages(path) if m.log_time_ns <= last_complete_ns]

    info = archive_info(cut)
    assert not info.complete and not is_complete(cut)
    assert info.message_count == len(expected) > 0
    assert info.end_ns == last_complete_ns
    assert info.metadata["millsim"] == {"schedule": "demo", "controller": "hinf"}
    assert info.attachments == ["schedule.yaml"]
    assert list(iter_messages(cut)) == expected
    files = export_csv(cut, tmp_path / "csv")
    assert len(files) == len(info.channels)


WRITER_SCRIPT = textwrap.dedent("""
    import sys, time
    from services.archive.writer import ArchiveWriter
    archive = ArchiveWriter(sys.argv[1], metadata={"run": "killed"}, chunk_size=8 * 1024,
                            flush_interval_s=0.05)
    for seq in range(10**9):
        archive.write("millsim/hsm/looper/1/telemetry", "looper_telemetry", seq * 1000000,
                      {"t": seq * 1e-3, "theta_deg": 20.0, "u0": [0.0, 1.0], "seq": seq})
        if seq % 200 == 0:
            time.sleep(0.01)
""")


def test_archive_of_a_killed_run_is_readable_up_to_its_last_chunk(tmp_path):
    path = tmp_path / "killed.mcap"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(path)], cwd=REPO, env=env)
    try:
        deadline = time.monotonic() + 20
        while not (path.exists() and path.stat().st_size > 64 * 1024):
            assert proc.poll() is None, "writer subprocess died on its own"
            assert time.monotonic() < deadline, "writer subprocess wrote too little"
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    snapshot = tmp_path / "snapshot.mcap"
    shutil.copyfile(path, snapshot)
    info = archive_info(snapshot)
    assert not info.complete
    assert info.metadata["millsim"] == {"run": "killed"}
    seqs = [m.payload["seq"] for m in iter_messages(snapshot)]
    assert len(seqs) == info.message_count > 100
    assert seqs == list(range(len(seqs)))  # a clean prefix: nothing out of order, nothing missing


def test_archive_cli_info_and_export(tmp_path):
    """`millsim archive info` and `export --csv` on a real file, as a person would run them."""
    path = tmp_path / "cli.mcap"
    writer = ArchiveWriter(path, metadata={"seed": "3"}, attachments={"schedule.yaml": b"name: x\n"})
    for k in range(10):
        writer.write(
            "millsim/hsm/looper/4/telemetry",
            "looper_telemetry",
            k * 1_000_000,
            {"t": k * 1e-3, "theta_deg": 20.0, "seq": k},
        )
    writer.close()
    cli = [sys.executable, "-m", "services.cli", "archive", "info", str(path)]
    info = json.loads(subprocess.run([*cli, "--json"], capture_output=True, text=True, check=True).stdout)
    assert info["channels"] == {"millsim/hsm/looper/4/telemetry": 10} and info["complete"]
    assert "schedule.yaml" in info["attachments"]
    summary = subprocess.run(cli, capture_output=True, text=True, check=True).stdout.splitlines()
    assert summary[0].split(maxsplit=1) == ["archive", f"{path} (complete)"]
    assert summary[1].split(maxsplit=1) == [
        "duration",
        "0.009 s of log time, t = 0.000 s on; 10 messages on 1 channels",
    ]
    assert ["seed", "3"] in [line.split() for line in summary] and ["attached", "schedule.yaml"] in [
        line.split() for line in summary
    ]
    assert summary[-1].split() == ["millsim/hsm/looper/4/telemetry", "10"]
    out = subprocess.run(
        [sys.executable, "-m", "services.cli", "archive", "export", str(path), "--csv", str(tmp_path / "csv")],
        capture_output=True,
        text=True,
        check=True,
    )
    csv_file = out.stdout.strip().splitlines()[0]
    from pathlib import Path

    assert len(Path(csv_file).read_text().strip().splitlines()) == 11
