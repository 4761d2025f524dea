"""The emulator must survive anything a client does and still serve the next good client."""

from __future__ import annotations

import os
import random
import socket
import threading
import time

import pytest
from minimal_client import MinimalClient

from patrolbot.params import load_robot_params
from patrolbot.protocol.commands import Cmd, encode_command
from patrolbot.protocol.framing import encode_packet
from patrolbot.protocol.packets import StandardSip
from sim_server.listeners import Link
from sim_server.scenario import load_scenario
from sim_server.server import EmulatorServer


def make(**kw) -> EmulatorServer:
    # A 500 ms watchdog also makes an idle client replaceable after 500 ms.
    params = load_robot_params("patrolbot", ["firmware.watchdog_ms=500"])
    return EmulatorServer(params, load_scenario("nominal"), port=0, **kw).start()


@pytest.fixture()
def server():
    srv = make()
    yield srv
    assert srv.running
    for t in srv._threads:
        assert t.errors == 0
    srv.stop()


def addr(srv: EmulatorServer) -> tuple[str, int]:
    host, _, port = srv.endpoints[0]["tcp"].rpartition(":")
    return host, int(port)


def good_client_works(srv: EmulatorServer, timeout: float = 5.0) -> None:
    with MinimalClient.endpoint(srv.endpoints[0]) as c:
        c.connect(timeout=timeout)
        assert isinstance(c.sip(), StandardSip)
        c.disconnect()


def test_1_mb_of_random_bytes_then_a_good_client(server):
    junk = random.Random(11).randbytes(1 << 20)
    with socket.create_connection(addr(server), timeout=5) as s:
        s.sendall(junk)
        s.shutdown(socket.SHUT_WR)
        s.settimeout(5)
        try:
            while s.recv(65536):  # whatever it answers, until it hangs up on our EOF
                pass
        except OSError:
            pass
    good_client_works(server)
    st = server.robot(0).stats
    assert st.bytes_in >= len(junk) and st.dropped_bytes > len(junk) // 2


@pytest.mark.slow
def test_random_bytes_while_the_sender_stays_connected(server):
    s = socket.create_connection(addr(server), timeout=5)
    try:
        s.sendall(random.Random(5).randbytes(256 * 1024))
        # The junk sender is idle now but keeps its socket: it is replaced after the idle time.
        good_client_works(server)
    finally:
        s.close()


@pytest.mark.slow
def test_half_open_socket_does_not_lock_the_robot_out(server):
    silent = socket.create_connection(addr(server), timeout=5)  # never sends, never closes
    try:
        time.sleep(0.1)
        t0 = time.monotonic()
        good_client_works(server)
        assert time.monotonic() - t0 < 4.0
    finally:
        silent.close()


def test_client_vanishing_mid_packet(server):
    pkt = encode_command(Cmd.VEL, 300)
    for cut in (1, 3, 5):
        with MinimalClient.endpoint(server.endpoints[0]) as c:
            c.connect()
            c.write(pkt[:cut])
        # the socket is gone mid-packet; the next client starts clean
    good_client_works(server)


@pytest.mark.slow
def test_garbage_inside_an_open_session_does_not_stall_commands(server):
    with MinimalClient.endpoint(server.endpoints[0]) as c:
        c.connect()
        c.write(b"\xfa\xfb\xff\x00\x01")  # a header promising 255 bytes that never come
        time.sleep(0.15)  # longer than the 100 ms inter-byte timeout
        c.send(Cmd.VEL, 250)
        c.drain(0.3)
        assert c.latest_sip().left_vel > 0  # the VEL got through


@pytest.mark.slow
def test_every_command_number_with_odd_arguments(server):
    rng = random.Random(2)
    with MinimalClient.endpoint(server.endpoints[0]) as c:
        c.connect()
        for cmd in range(3, 256):
            if cmd in (Cmd.SIM_EXIT, Cmd.SIM_LOCKSTEP):
                continue
            for body in (
                bytes([cmd]),
                bytes([cmd, 0x3B]),
                bytes([cmd, 0x1B, 0x00, 0x80]),
                bytes([cmd, 0x3B, 0xFF, 0x7F]),
                bytes([cmd, 0x2B, 0x05, 0x41]),
                bytes([cmd]) + rng.randbytes(rng.randrange(0, 40)),
            ):
                c.write(encode_packet(body))
        c.drain(0.3)
        assert isinstance(c.sip(), StandardSip)
    good_client_works(server)


@pytest.mark.slow
def test_a_client_that_never_reads(server):
    s = socket.create_connection(addr(server), timeout=5)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    try:
        for cmd in (0, 1, 2):
            s.sendall(encode_command(cmd))
        s.sendall(encode_command(Cmd.OPEN, 1))
        for _ in range(200):
            s.sendall(encode_command(Cmd.CONFIG, 1))  # ~30 kB of CONFIG replies, never read
        time.sleep(0.3)
        good_client_works(server)  # replaces the idle non-reader
    finally:
        s.close()


def test_stop_joins_threads_and_closes_descriptors():
    def fds() -> int:
        return len(os.listdir("/proc/self/fd"))

    threads_before = set(threading.enumerate())
    fds_before = fds()
    srv = make(robots=3)
    with MinimalClient.endpoint(srv.endpoints[1]) as c:
        c.connect()
        srv.stop()
    srv.stop()  # twice is harmless
    assert set(threading.enumerate()) == threads_before
    assert fds() == fds_before
    pty = make(pty=True)
    pty.stop()
    assert fds() == fds_before


class RecordingLink(Link):
    """A link-fault hook that records both directions and can swallow every reply."""

    def __init__(self) -> None:
        self.inb = bytearray()
        self.outb = bytearray()
        self.mute = False
        self.resets = 0

    def inbound(self, data: bytes, now: float) -> bytes:
        self.inb += data
        return data

    def outbound(self, data: bytes, now: float) -> bytes:
        self.outb += data
        return b"" if self.mute else data

    def reset(self) -> None:
        self.resets += 1


@pytest.mark.slow
def test_link_hook_sees_every_byte_both_ways():
    links: list[RecordingLink] = []

    def factory(emu):
        links.append(RecordingLink())
        return links[-1]

    srv = make(link_factory=factory)
    try:
        with MinimalClient.endpoint(srv.endpoints[0]) as c:
            c.connect(enable=False)
            c.sip()
        (link,) = links
        assert link.resets == 1
        assert link.inb.startswith(bytes.fromhex("fafb03000000fafb03010001fafb03020002"))
        assert link.outb.startswith(bytes.fromhex("fafb03000000fafb03010001"))
        link.mute = True  # a fault that drops everything we send: the client hears nothing
        with MinimalClient.endpoint(srv.endpoints[0]) as c:
            with pytest.raises(AssertionError):
                c.sync(timeout=1.2)
    finally:
        srv.stop()
