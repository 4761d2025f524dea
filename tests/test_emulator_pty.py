"""The emulator on a real pseudo-terminal, opened with pyserial exactly like a serial port."""

from __future__ import annotations

import os
import random
import time

import pytest
import serial
from minimal_client import MinimalClient, odometry_mm, speed_mm_s

from patrolbot.params import load_robot_params
from patrolbot.protocol.commands import Cmd
from patrolbot.protocol.packets import StandardSip
from sim_server.scenario import load_scenario
from sim_server.server import EmulatorServer


@pytest.fixture()
def pty_server():
    params = load_robot_params("patrolbot", ["firmware.watchdog_ms=1000"])
    srv = EmulatorServer(params, load_scenario("nominal"), pty=True).start()
    yield srv
    srv.stop()


def test_pty_endpoint_is_a_serial_port(pty_server):
    (ep,) = pty_server.endpoints
    assert ep["robot"] == "emu0001" and ep["pty"].startswith("/dev/")
    assert os.path.exists(ep["pty"])
    with serial.Serial(ep["pty"], baudrate=38400, timeout=0.5) as port:  # any baud works
        port.reset_input_buffer()
        port.write(b"WMS2\r" + bytes.fromhex("fafb03000000"))  # ARIA's serial preamble + SYNC0
        assert port.read(6) == bytes.fromhex("fafb03000000")


@pytest.mark.slow
def test_pty_drive_close_and_resync_on_the_same_port(pty_server):
    path = pty_server.endpoints[0]["pty"]
    with MinimalClient.serial(path) as c:
        c.connect()
        x0, _ = odometry_mm(c.sip())
        seen = c.hold(2.0, Cmd.VEL, 300)
        last = [p for p in seen if isinstance(p, StandardSip)][-1]
        assert abs(speed_mm_s(last) - 300) < 15
        assert 350 <= odometry_mm(last)[0] - x0 <= 650  # 2 s with the 1 s ramp: ~450 mm
        c.send(Cmd.VEL, 0)
        c.disconnect()
        c.drain(0.3)
        # after CLOSE a serial line goes back to wait mode: no SIPs, and SYNC works again
        assert not [p for p in c.collect(0.4) if isinstance(p, StandardSip)]
        ident = c.sync()
        assert ident.subclass == "patrolbot-sh"
    assert pty_server.robot(0).session.synced


@pytest.mark.slow
def test_pty_new_client_recovers_a_server_left_open(pty_server):
    path = pty_server.endpoints[0]["pty"]
    c = MinimalClient.serial(path)
    c.connect(enable=False)
    c.sip()
    c.close()  # vanished without CLOSE: the firmware keeps streaming SIPs into the line
    time.sleep(0.3)
    with MinimalClient.serial(path) as c2:
        c2.connect(enable=False)  # sees a SIP during SYNC, sends CLOSE, restarts (ARIA rule)
        assert isinstance(c2.sip(), StandardSip)


@pytest.mark.slow
def test_pty_survives_1_mb_of_random_bytes(pty_server):
    path = pty_server.endpoints[0]["pty"]
    junk = random.Random(3).randbytes(1 << 20)
    with serial.Serial(path, timeout=0.1, write_timeout=20) as port:
        for i in range(0, len(junk), 4096):
            port.write(junk[i : i + 4096])
            port.read(port.in_waiting or 0)  # keep our side drained as well
    emu = pty_server.robot(0)
    deadline = time.monotonic() + 10
    while emu.session.bytes_in + emu.stats.bytes_in < len(junk) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert emu.session.bytes_in + emu.stats.bytes_in >= len(junk)  # it all reached the emulator
    with MinimalClient.serial(path) as c:
        c.connect()
        seen = c.hold(1.0, Cmd.VEL, 200)
        assert any(isinstance(p, StandardSip) and p.motors_enabled for p in seen)
    assert pty_server.running


def test_two_robots_get_two_ptys():
    srv = EmulatorServer(load_robot_params("patrolbot"), pty=True, robots=2).start()
    try:
        a, b = srv.endpoints
        assert (a["robot"], b["robot"]) == ("emu0001", "emu0002") and a["pty"] != b["pty"]
        with MinimalClient.serial(a["pty"]) as ca, MinimalClient.serial(b["pty"]) as cb:
            ca.connect(enable=False)
            cb.connect(enable=False)
            assert ca.config().serial == "EMU0001" and cb.config().serial == "EMU0002"
    finally:
        srv.stop()
