"""kill -9 of a real `patrolbot run --log` subprocess: the MCAP is recoverable, at most 5 s lost.

The run tracks fig5 in real time against an emulator in this process (so the robot outlives the
killed client: its watchdog or the socket's EOF stops it). After SIGKILL the `.active` file is
recovered with `patrolbot log recover`; the newest recovered state must be at most 5 s older
than the kill. (A synthetic writer killed mid-chunk: tests/test_mcap_crash.py.)
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from patrolbot.cli import main
from patrolbot.params import load_robot_params
from patrolbot.telemetry.mcap_log import iter_log
from sim_server.scenario import load_scenario
from sim_server.server import EmulatorServer

# real time, subprocesses or full runs: not in the fast subset (pytest -m "not slow")
pytestmark = pytest.mark.slow

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
LOST_BAR_S = 5.0


def test_kill_9_of_run_log_is_recoverable_and_loses_at_most_5s(tmp_path, capsys):
    server = EmulatorServer(load_robot_params("patrolbot"), load_scenario("nominal"), port=0).start()
    log = tmp_path / "run.mcap"
    active = log.with_name(log.name + ".active")
    proc = subprocess.Popen(
        [sys.executable, "-m", "patrolbot", "run", f"tcp://{server.endpoints[0]['tcp']}",
         "--trajectory", "fig5", "--no-zenoh", "--log", str(log), "--yes"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV)
    try:
        emu = server.robot(0)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (active.exists() and emu.firmware.motors_enabled):
            time.sleep(0.02)
        assert active.exists() and emu.firmware.motors_enabled
        time.sleep(7.0)  # tracking for ~7 s: the robot is moving
        assert abs(emu.firmware.plant.v) > 0.05
        kill_ns = time.time_ns()
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=10)
        assert proc.returncode == -signal.SIGKILL
        assert active.exists() and not log.exists()

        # the robot does not drive on: the client's socket died with it
        end = time.monotonic() + 3.5
        while time.monotonic() < end and abs(emu.firmware.plant.v) > 1e-3:
            time.sleep(0.02)
        assert abs(emu.firmware.plant.v) < 1e-3 and not emu.firmware.motors_enabled
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        server.stop()

    code = main(["log", "recover", str(active)])
    out = capsys.readouterr().out
    assert code in (0, 3), out  # 3: the tail after the last complete chunk was lost (expected)
    assert log.exists()
    states = [m for m in iter_log(log) if m.topic.endswith("state/odom")]
    assert len(states) >= 30, len(states)
    newest = max(m.log_time_ns for m in states)
    lost_s = (kill_ns - newest) / 1e9
    print(f"kill -9: {len(states)} odom states recovered, newest {lost_s:.2f} s before the kill")
    assert 0 <= lost_s <= LOST_BAR_S, lost_s
    # the states kept are the run's, gap-free at ~10 Hz up to the newest one
    ts = sorted(json.loads(m.data)["timestamp"]["sec"] + json.loads(m.data)["timestamp"]["nsec"] * 1e-9
                for m in states)
    gaps = [b - a for a, b in zip(ts, ts[1:])]
    assert max(gaps) < 0.35, max(gaps)
