"""The CLI on a terminal, as a person runs it: ``simulate`` and ``synth`` draw progress on stderr only when
stderr is a terminal (a pseudo-terminal here) and leave ``--json`` as it is; ``watch`` shows the live loopers."""

import json
import os
import pty
import subprocess
import sys
import threading

import pytest

from millsim.control.base import CONTROLLERS
from tests.conftest import SCENARIOS, SCHEDULES

pytestmark = pytest.mark.timeout(240)

CLI = [sys.executable, "-m", "services.cli"]


def run_with_terminal_stderr(*args: str) -> tuple[str, str]:
    """(stdout, what reached the terminal on stderr) of the CLI with stderr on a pseudo-terminal."""
    master, slave = pty.openpty()
    env = {**os.environ, "TERM": "xterm-256color", "COLUMNS": "120"}
    process = subprocess.Popen([*CLI, *args], stdout=subprocess.PIPE, stderr=slave, env=env)
    os.close(slave)
    seen = bytearray()

    def drain():
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: the child closed the terminal
                return
            if not chunk:
                return
            seen.extend(chunk)

    reader = threading.Thread(target=drain)
    reader.start()
    stdout, _ = process.communicate(timeout=200)
    reader.join(10)
    os.close(master)
    assert process.returncode == 0, seen.decode(errors="replace")
    return stdout.decode(), seen.decode(errors="replace")


def run_piped(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, check=True, timeout=200)


def test_simulate_shows_progress_on_a_terminal_and_its_json_is_unchanged():
    args = ("simulate", str(SCENARIOS / "matched-bias.yaml"), "--controllers", "hinf", "--json")
    stdout, terminal = run_with_terminal_stderr(*args)
    assert "simulating matched-bias" in terminal and "100%" in terminal
    piped = run_piped(*args)
    assert piped.stderr == ""
    assert json.loads(stdout) == json.loads(piped.stdout)


def test_synth_shows_a_spinner_on_a_terminal_only():
    args = ("synth", str(SCHEDULES / "paper-table2.yaml"), "--looper", "4", "--json")
    stdout, terminal = run_with_terminal_stderr(*args)
    assert "synthesising hinf for looper 4" in terminal
    piped = run_piped(*args)
    assert piped.stderr == "" and json.loads(stdout) == json.loads(piped.stdout)


@pytest.mark.service
def test_watch_shows_the_six_loopers_of_the_live_mill(live_server):
    out = run_piped("watch", "--connect", live_server.zenoh_endpoint, "--mill", live_server.mill, "--seconds", "3")
    lines = out.stdout.splitlines()
    assert any(line.startswith(f"mill {live_server.mill}, t = ") for line in lines), out.stdout
    rows = [line.replace("│", " ").split() for line in lines]
    looper_rows = [r for r in rows if r and r[0] in {"1", "2", "3", "4", "5", "6"} and len(r) == 8]
    assert sorted(r[0] for r in looper_rows) == ["1", "2", "3", "4", "5", "6"]
    assert all(r[1] in CONTROLLERS and float(r[3]) > 0 for r in looper_rows)  # other tests switch some
    assert any(line.startswith("stands m/s: F1 ") for line in lines)
