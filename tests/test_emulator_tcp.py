"""The emulator over real TCP sockets on 127.0.0.1, driven by the codec-only minimal client,
and the `patrolbot sim` CLI as a subprocess."""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from helpers_cli import ready_lines
from helpers_emu import free_port
from minimal_client import MinimalClient, odometry_mm, speed_mm_s

from patrolbot.params import load_robot_params
from patrolbot.protocol.commands import Cmd
from patrolbot.protocol.packets import ConfigPacket, StandardSip
from sim_server.scenario import load_scenario
from sim_server.server import EmulatorServer

TH_UNIT_DEG = 360.0 / 4096


def make_server(robots: int = 1, overrides: list[str] | None = None, **kw) -> EmulatorServer:
    params = load_robot_params("patrolbot", overrides)
    return EmulatorServer(params, load_scenario("nominal"), port=0, robots=robots, **kw).start()


@pytest.fixture()
def server():
    srv = make_server()
    yield srv
    srv.stop()


@pytest.mark.slow
def test_handshake_identity_config_and_sip_stream(server):
    (ep,) = server.endpoints
    assert ep["robot"] == "emu0001" and ep["tcp"].startswith("127.0.0.1:")
    with MinimalClient.endpoint(ep) as c:
        ident = c.connect(enable=False)
        assert (ident.name, ident.robot_class, ident.subclass) == ("PatrolBot", "Pioneer", "patrolbot-sh")
        cfg = c.config()
        assert isinstance(cfg, ConfigPacket) and cfg.serial == "EMU0001"
        assert cfg.trans_vel_max > 0 and cfg.trans_vel_top > 0 and cfg.rot_vel_max > 0
        c.drain(0.05)
        t0 = time.monotonic()
        sips = [p for p in c.collect(1.05) if isinstance(p, StandardSip)]
        # one SIP every 100 ms (allow scheduling jitter on a loaded machine)
        assert 8 <= len(sips) <= 12, len(sips)
        assert time.monotonic() - t0 < 2.0
        assert all(not s.motors_enabled for s in sips)  # motors come up disabled after OPEN
        # UCTIME carries the emulator clock: ~100 000 us apart
        dts = [(b.uctime - a.uctime) & 0xFFFFFFFF for a, b in zip(sips, sips[1:])]
        assert all(abs(d - 100_000) < 1000 for d in dts), dts


@pytest.mark.slow
def test_vel_300_for_3_s_gives_about_900_mm(server):
    with MinimalClient.endpoint(server.endpoints[0]) as c:
        c.connect()
        x0, y0 = odometry_mm(c.sip())
        seen = c.hold(3.0, Cmd.VEL, 300)
        sips = [p for p in seen if isinstance(p, StandardSip)]
        assert sips[-1].motors_enabled
        assert abs(speed_mm_s(sips[-1]) - 300) < 15
        x1, y1 = odometry_mm(sips[-1])
        # 3 s at 300 mm/s is 900 mm; the 300 mm/s^2 ramp costs about 150 mm of that.
        assert 650 <= x1 - x0 <= 950, x1 - x0
        assert abs(y1 - y0) < 20
        c.send(Cmd.VEL, 0)
        c.disconnect()


@pytest.mark.slow
def test_vel2_200_400_turns_left(server):
    with MinimalClient.endpoint(server.endpoints[0]) as c:
        c.connect()
        th0 = c.sip().th
        sips = []
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            c.vel2(200, 400)
            sips += [p for p in c.collect(0.5) if isinstance(p, StandardSip)]
        last = sips[-1]
        assert last.right_vel > last.left_vel > 0
        dth = ((last.th - th0 + 2048) % 4096 - 2048) * TH_UNIT_DEG
        assert dth > 5.0, dth  # counter-clockwise = left
        assert last.rot_vel > 0
        x, y = odometry_mm(last)
        assert y > 0  # the path curves to the left


@pytest.mark.slow
def test_close_then_reconnect_and_pose_persists(server):
    with MinimalClient.endpoint(server.endpoints[0]) as c:
        c.connect()
        c.hold(0.8, Cmd.VEL, 400)
        c.send(Cmd.VEL, 0)
        c.drain(0.9)
        x_before, _ = odometry_mm(c.latest_sip())
        c.disconnect()
        # CLOSE ends the session: the emulator closes its side even if the client does not
        deadline = time.monotonic() + 2.0
        with pytest.raises(EOFError):
            while time.monotonic() < deadline:
                c.pump(0.1)
    with MinimalClient.endpoint(server.endpoints[0]) as c2:
        c2.connect(enable=False)
        sip = c2.sip()
        assert not sip.motors_enabled
        x_after, _ = odometry_mm(sip)
        assert x_after == pytest.approx(x_before, abs=5)  # the robot's odometry persists
        assert x_after > 100
    assert server.robot(0).stats.sessions == 2


@pytest.mark.slow
def test_eof_without_close_frees_the_robot(server):
    ep = server.endpoints[0]
    c = MinimalClient.endpoint(ep)
    c.connect()
    c.hold(0.5, Cmd.VEL, 300)
    c.close()  # vanish without CLOSE
    with MinimalClient.endpoint(ep) as c2:
        c2.connect(enable=False)
        c2.drain(0.3)
        assert not c2.latest_sip().motors_enabled


@pytest.mark.slow
def test_watchdog_stops_the_robot_and_resumes():
    srv = make_server()
    try:
        with MinimalClient.endpoint(srv.endpoints[0]) as c:
            c.connect()
            c.hold(1.1, Cmd.VEL, 300)
            assert speed_mm_s(c.latest_sip(0.15)) > 250
            silent = [p for p in c.collect(3.3) if isinstance(p, StandardSip)]  # default 2 s watchdog
            speeds = [speed_mm_s(s) for s in silent]
            # still moving just before 2 s of silence, at rest at the end
            assert max(speeds[:15]) > 250, speeds
            assert abs(speeds[-1]) < 5 and not silent[-1].moving, speeds
            assert srv.robot(0).stats.watchdog_expiries == 1
            # the next packet resumes the last setpoints (firmware behaviour, spec 2.5)
            c.send(Cmd.PULSE)
            c.drain(0.7)
            assert speed_mm_s(c.latest_sip()) > 100
    finally:
        srv.stop()


@pytest.mark.slow
def test_two_robots_are_independent():
    srv = make_server(robots=2)
    try:
        eps = srv.endpoints
        assert [e["robot"] for e in eps] == ["emu0001", "emu0002"]
        assert eps[0]["tcp"] != eps[1]["tcp"]
        with MinimalClient.endpoint(eps[0]) as a, MinimalClient.endpoint(eps[1]) as b:
            a.connect()
            b.connect()
            assert a.config().serial == "EMU0001" and b.config().serial == "EMU0002"
            deadline = time.monotonic() + 1.5
            while time.monotonic() < deadline:
                a.send(Cmd.VEL, 400)
                b.send(Cmd.PULSE)
                a.drain(0.25)
                b.drain(0.25)
            xa, _ = odometry_mm(a.latest_sip())
            xb, _ = odometry_mm(b.latest_sip())
            assert xa > 150 and abs(xb) <= 1
        assert math.hypot(*srv.robot(1).truth()[:2]) < 1e-3
    finally:
        srv.stop()


def test_consecutive_ports_and_busy_port_is_one_line_error():
    port = free_port()
    params = load_robot_params("patrolbot")
    try:
        srv = EmulatorServer(params, port=port, robots=2).start()
    except Exception:
        pytest.skip("consecutive ports not free")
    try:
        assert [e["tcp"] for e in srv.endpoints] == [f"127.0.0.1:{port}", f"127.0.0.1:{port + 1}"]
        from patrolbot.errors import UnavailableError

        with pytest.raises(UnavailableError, match="already in use"):
            EmulatorServer(params, port=port + 1).start()
    finally:
        srv.stop()


# ---- the CLI, as a subprocess --------------------------------------------------------------


def _spawn(*args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "patrolbot", "sim", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_cli_json_ready_lines_and_clean_exit(sig):
    proc = _spawn("--json", "--port", "0", "--robots", "2", "--set", "robot.firmware.watchdog_ms=1000")
    try:
        eps = ready_lines(proc, 2)
        assert [e["robot"] for e in eps] == ["emu0001", "emu0002"]
        with MinimalClient.endpoint(eps[1]) as c:
            c.connect(enable=False)
            assert c.config().watchdog == 1000  # the robot. override reached the firmware
        proc.send_signal(sig)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)


@pytest.mark.slow
def test_cli_bad_scenario_and_busy_port():
    r = subprocess.run([sys.executable, "-m", "patrolbot", "sim", "--scenario", "no-such"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 78
    assert r.stderr.strip().count("\n") == 0 and "no-such" in r.stderr
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "patrolbot", "sim", "--port", str(port)],
                           capture_output=True, text=True, timeout=30)
    assert r.returncode == 69
    assert r.stderr.strip().count("\n") == 0 and "in use" in r.stderr
