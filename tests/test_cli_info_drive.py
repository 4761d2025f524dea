"""`patrolbot info` / `patrolbot drive`: JSON contract shapes, human output, error exits, SIGINT."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time

import pytest
from helpers_emu import free_port

from patrolbot.cli import main


@pytest.fixture()
def pty_emulator(make_emulator):
    return make_emulator(pty=True)


@pytest.fixture()
def tcp_emulator(make_emulator):
    return make_emulator()


@pytest.mark.slow
def test_info_json_shape_sim(capsys):
    assert main(["info", "sim://", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["name"] == "PatrolBot" and out["class"] == "Pioneer" and out["subclass"] == "patrolbot-sh"
    assert isinstance(out["config"], dict) and out["config"]["serial"] == "EMU0001"
    assert out["config"]["ticks_mm"] == 134 and out["robot_id"] == "emu0001"
    assert out["battery_v"] > 10 and out["params"]["vel2_divisor"] == 20


@pytest.mark.slow
def test_info_human_over_pty(pty_emulator, capsys):
    path = pty_emulator.endpoints[0]["pty"]
    assert main(["info", path]) == 0
    text = capsys.readouterr().out
    assert "PatrolBot / Pioneer / patrolbot-sh" in text and "battery" in text and "EMU0001" in text


@pytest.mark.slow
def test_drive_json_shape_sim(capsys):
    assert main(["drive", "sim://", "--vel", "400", "--duration", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("start", "final"):
        assert set(out[key]) >= {"x", "y", "theta"}
    assert out["start"] == {"x": 0.0, "y": 0.0, "theta": 0.0}
    # 2 s at up to 0.4 m/s (0.3 m/s^2 ramp), then a ramp down
    assert 0.4 < out["final"]["x"] < 0.9 and out["distance_m"] == pytest.approx(out["final"]["x"], abs=0.01)
    assert out["stopped"] is True and out["accepted"] is True


@pytest.mark.slow
def test_drive_wheels_over_tcp(tcp_emulator, capsys):
    url = "tcp://" + tcp_emulator.endpoints[0]["tcp"]
    assert main(["drive", url, "--wheels", "200,400", "--duration", "0.5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["final"]["theta"] > 0.01  # right wheel faster -> counter-clockwise
    assert out["distance_m"] > 0.02


def test_unreachable_port_exit_69_fast(capsys):
    t0 = time.monotonic()
    assert main(["info", f"tcp://127.0.0.1:{free_port()}"]) == 69
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("patrolbot info: error:") and "refused" in err[0]
    assert time.monotonic() - t0 < 5


def test_missing_serial_device_exit_69(capsys):
    assert main(["drive", "/dev/ttyNOPE", "--vel", "100", "--duration", "1"]) == 69
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["patrolbot drive: error: serial device /dev/ttyNOPE not found"]


@pytest.mark.parametrize("argv", [
    ["drive", "sim://", "--wheels", "1,2,3", "--duration", "1"],
    ["drive", "sim://", "--vel", "100", "--duration", "-1"],
    ["info", "nonsense"],
    ["info", "sim://", "--timeout", "0"],
])
def test_usage_errors_exit_2(argv, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err.count("\n") == 1


@pytest.mark.slow
def test_sigint_during_drive_stops_the_robot(tcp_emulator, caplog):
    """A real `patrolbot drive` process: SIGINT -> VEL 0, ENABLE 0, CLOSE; exit 130; robot at rest."""
    url = "tcp://" + tcp_emulator.endpoints[0]["tcp"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "patrolbot", "--log-level", "INFO", "drive", url,
                             "--vel", "300", "--duration", "30"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    emu = tcp_emulator.robot(0)
    caplog.set_level(logging.INFO, logger="sim_server")
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and emu.truth()[0] < 0.05:
            time.sleep(0.05)
        assert emu.truth()[0] >= 0.05, "the robot never started moving"
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 130
    time.sleep(0.6)  # decel 600 mm/s^2 from 0.3 m/s: at rest within 0.5 s
    x1 = emu.truth()[0]
    time.sleep(0.3)
    assert emu.truth()[0] == pytest.approx(x1, abs=1e-4)
    assert not emu.session.is_open
    gone = [r.getMessage() for r in caplog.records if "client gone" in r.getMessage()]
    assert gone and "CLOSE" in gone[-1]  # a clean CLOSE, not just EOF
    assert "Traceback" not in proc.stderr.read().decode()
