"""`patrolbot cmd ROBOT_ID ...` against a real `patrolbot serve` process on the emulator: each
command's reply printed, its effect seen on the emulator's side of the link."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from helpers_emu import CommandRecorder, free_port, start_emulator, tcp_url, wait_until
from helpers_zenoh import endpoint

from patrolbot.protocol.commands import Cmd

# real time, subprocesses or full runs: not in the fast subset (pytest -m "not slow")
pytestmark = pytest.mark.slow

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


@pytest.fixture(scope="module")
def served():
    rec = CommandRecorder()
    server = start_emulator(link_factory=lambda emu: rec)
    ep = endpoint(free_port())
    proc = subprocess.Popen([sys.executable, "-m", "patrolbot", "serve", tcp_url(server),
                             "--zenoh-listen", ep], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=ENV)
    try:
        assert proc.stdout.readline().startswith("patrolbot serve: ready: emu0001")
        yield ep, server, rec
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=15)
        server.stop()


def cmd(ep: str, *argv: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "patrolbot", "cmd", "emu0001", *argv, "--zenoh-mode",
                           "client", "--zenoh-connect", ep], capture_output=True, text=True, timeout=timeout,
                          env=ENV)


def test_enable_vel_stream_stop_estop(served):
    ep, server, rec = served
    t0 = time.monotonic()
    p = cmd(ep, "enable")
    assert p.returncode == 0 and p.stdout == 'cmd/enable {"enable": true}: ok\n', (p.stdout, p.stderr)
    assert rec.wait_for(Cmd.ENABLE, 1)
    x0 = server.robot(0).truth()[0]
    p = cmd(ep, "vel", "200", "0", "--duration", "1.5")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0] == 'cmd/vel {"v": 0.2, "w": 0.0}: ok' and lines[-1] == "cmd/stop: ok", lines
    assert server.robot(0).truth()[0] - x0 > 0.1, "the stream moved the robot"
    assert any(s.value == 200 for s in rec.commands(Cmd.VEL, since=t0))  # 0.2 m/s = 200 mm/s on the wire
    assert wait_until(lambda: abs(server.robot(0).firmware.truth_velocity[0]) < 1e-3, 5.0), "stopped after"
    p = cmd(ep, "estop", "--json")
    assert p.returncode == 0 and json.loads(p.stdout) == {"command": "estop", "ok": True, "reason": None,
                                                           "kind": None}
    assert rec.wait_for(Cmd.ESTOP, None)


def test_refusals_and_mistakes(served):
    ep, server, rec = served
    assert cmd(ep, "enable").returncode == 0
    p = cmd(ep, "vel", "3000")
    assert p.returncode == 1 and p.stdout.startswith('cmd/vel {"v": 3.0, "w": 0.0}: refused (rejected): ')
    assert "beyond the limit 1.5 m/s" in p.stdout
    t0 = time.monotonic()
    p = cmd(ep, "vel", "0.2")  # m/s typed where mm/s go: refused before anything is sent
    assert p.returncode == 2 and "for 0.2 m/s give V_MM_S 200" in p.stderr and p.stdout == ""
    time.sleep(0.3)
    assert rec.motion(since=t0) == []  # (the driver keeps re-sending the held VEL 0: not motion)
    p = cmd(ep, "run", "nothere")
    assert p.returncode == 1 and "unknown trajectory 'nothere'" in p.stdout, p.stdout
    p = cmd(ep, "run", "../etc/passwd")
    assert p.returncode == 1 and "not a bundled name" in p.stdout
    p = subprocess.run([sys.executable, "-m", "patrolbot", "cmd", "emu0009", "stop", "--timeout", "1",
                        "--zenoh-mode", "client", "--zenoh-connect", ep], capture_output=True, text=True,
                       env=ENV, timeout=30)
    assert p.returncode == 69 and "no `patrolbot serve` for emu0009" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_run_then_cancel(served):
    ep, server, rec = served
    assert cmd(ep, "enable").returncode == 0
    t0 = time.monotonic()
    p = cmd(ep, "run", "circle", "--controller", "kanayama", "--initial-error", "0.1,0,0", "--settle", "1")
    assert p.returncode == 0, p.stderr
    assert p.stdout == ('cmd/run {"trajectory": "circle", "controller": "kanayama", "initial_error": '
                        '[0.1, 0.0, 0.0], "settle_s": 1.0}: ok\n')
    assert wait_until(lambda: rec.motion(since=t0), 10.0), "the run drives the robot"
    p = cmd(ep, "vel", "100")
    assert p.returncode == 1 and "a trajectory run is active" in p.stdout
    assert cmd(ep, "cancel").stdout == "cmd/cancel: ok\n"
    assert wait_until(lambda: abs(server.robot(0).firmware.truth_velocity[0]) < 1e-3, 5.0)


def test_ctrl_c_during_a_stream_sends_stop(served):
    ep, server, rec = served
    assert cmd(ep, "enable").returncode == 0
    proc = subprocess.Popen([sys.executable, "-m", "patrolbot", "cmd", "emu0001", "vel", "150", "--duration",
                             "30", "--zenoh-mode", "client", "--zenoh-connect", ep], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV, start_new_session=True)
    try:
        assert wait_until(lambda: server.robot(0).firmware.truth_velocity[0] > 0.1, 15.0)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert out.splitlines()[-1] == "cmd/stop: ok"
    assert wait_until(lambda: abs(server.robot(0).firmware.truth_velocity[0]) < 1e-3, 5.0)
