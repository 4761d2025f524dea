"""Robot strings, TCP and serial transports: errors are one clear line within a bounded time."""

from __future__ import annotations

import os
import pty
import socket
import time

import pytest
from helpers_emu import free_port

from patrolbot.errors import LinkError, UnavailableError, UsageError
from patrolbot.transport import SerialTransport, TcpTransport, parse_robot


@pytest.mark.parametrize("s,scheme,kind,expect", [
    ("/dev/ttyUSB0", "serial", "serial", {"path": "/dev/ttyUSB0", "baud": 9600}),
    ("serial:///dev/ttyUSB0?baud=38400", "serial", "serial", {"path": "/dev/ttyUSB0", "baud": 38400}),
    ("tcp://127.0.0.1:8101", "tcp", "tcp", {"host": "127.0.0.1", "port": 8101}),
    ("tcp://robot.local:8102", "tcp", "tcp", {"host": "robot.local", "port": 8102}),
    ("sim://", "sim", "tcp", {"target": ""}),
    ("sim://case-b", "sim", "tcp", {"target": "case-b"}),
    ("spy:///dev/ttyUSB0", "spy", "serial", {"path": "spy:///dev/ttyUSB0", "url": True}),
    ("rfc2217://10.0.0.5:4001", "rfc2217", "serial", {"path": "rfc2217://10.0.0.5:4001", "url": True}),
])
def test_parse_robot(s, scheme, kind, expect):
    a = parse_robot(s)
    assert (a.scheme, a.kind) == (scheme, kind)
    for k, v in expect.items():
        assert getattr(a, k) == v


def test_baud_override_wins():
    assert parse_robot("serial:///dev/ttyS0?baud=38400", baud=115200).baud == 115200


@pytest.mark.parametrize("bad", ["", "robot", "tcp://host", "tcp://host:notaport", "tcp://:8101",
                                 "ftp://x", "serial://", "serial:///dev/x?baud=fast",
                                 "serial:///dev/x?speed=1"])
def test_bad_robot_strings_are_usage_errors(bad):
    with pytest.raises(UsageError):
        parse_robot(bad)


def test_tcp_refused_is_unavailable_fast():
    t0 = time.monotonic()
    with pytest.raises(UnavailableError, match="refused"):
        TcpTransport("127.0.0.1", free_port(), connect_timeout=2.0)
    assert time.monotonic() - t0 < 2.0


def test_tcp_nodelay_roundtrip_and_eof():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    tr = TcpTransport("127.0.0.1", srv.getsockname()[1])
    conn, _ = srv.accept()
    try:
        assert tr._sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY)
        tr.write(b"\xfa\xfb\x03\x00\x00\x00")
        conn.settimeout(2)
        assert conn.recv(100) == b"\xfa\xfb\x03\x00\x00\x00"
        conn.sendall(b"hello")
        import select
        select.select([tr.fileno()], [], [], 2)
        assert tr.read() == b"hello"
        conn.close()
        select.select([tr.fileno()], [], [], 2)
        with pytest.raises(LinkError, match="closed"):
            tr.read()
    finally:
        tr.close()
        srv.close()


def test_missing_serial_device():
    with pytest.raises(UnavailableError, match="not found"):
        SerialTransport("/dev/ttyNOPE")


def test_busy_serial_device_detected_via_exclusive_open():
    master, slave = pty.openpty()
    path = os.ttyname(slave)
    try:
        first = SerialTransport(path, 9600)
        try:
            with pytest.raises(UnavailableError, match="busy"):
                SerialTransport(path, 9600)
            first.write(b"abc")
            assert os.read(master, 10) == b"abc"
            first.set_baud(38400)
            assert first.baud == 38400
        finally:
            first.close()
    finally:
        os.close(master)
        os.close(slave)


def test_not_a_serial_device_is_a_clear_error(tmp_path):
    f = tmp_path / "plainfile"
    f.write_text("x")
    with pytest.raises(UnavailableError, match="serial device"):
        SerialTransport(str(f))
