"""ServerSession, the sans-IO server state machine: no sockets, the clock passed in."""

from __future__ import annotations

import random
import subprocess
import sys
from pathlib import Path

import pytest

from patrolbot.protocol import server as ps
from patrolbot.protocol.commands import Cmd, encode_command
from patrolbot.protocol.errors import LocalProtocolError
from patrolbot.protocol.framing import PacketReader

SYNC0 = bytes.fromhex("fafb03000000")
SYNC1 = bytes.fromhex("fafb03010001")
SYNC2 = bytes.fromhex("fafb03020002")
OPEN_1 = bytes.fromhex("fafb06013b0100023b")
CLOSE_1 = bytes.fromhex("fafb06023b0100033b")
# Spec section 8 vector 24: the SYNC2 reply for PatrolBot / Pioneer / patrolbot-sh.
SYNC2_REPLY = bytes.fromhex(
    "fafb2202506174726f6c426f740050696f6e65657200706174726f6c626f742d7368003 51b".replace(" ", "")
)


def events(s: ps.ServerSession) -> list:
    out = []
    while (ev := s.next_event()) is not None:
        out.append(ev)
    return out


def opened(watchdog_s: float = 2.0, now: float = 0.0) -> ps.ServerSession:
    s = ps.ServerSession(watchdog_s=watchdog_s)
    s.receive_data(SYNC0 + SYNC1 + SYNC2 + OPEN_1, now)
    s.data_to_send()
    events(s)
    assert s.is_open
    return s


def test_handshake_replies_byte_exact():
    s = ps.ServerSession()
    s.receive_data(SYNC0, 0.0)
    assert s.data_to_send() == SYNC0
    s.receive_data(SYNC1, 0.1)
    assert s.data_to_send() == SYNC1
    s.receive_data(SYNC2, 0.2)
    assert s.data_to_send() == SYNC2_REPLY
    assert events(s) == [ps.SyncStep(0), ps.SyncStep(1), ps.SyncStep(2)]
    assert s.synced and not s.is_open
    s.receive_data(OPEN_1, 0.3)
    assert events(s) == [ps.Opened()]
    assert s.is_open and s.data_to_send() == b""


def test_open_without_argument_and_byte_by_byte_feeding():
    s = ps.ServerSession()
    for b in SYNC0 + SYNC1 + SYNC2 + SYNC1:  # p2os sends OPEN as a bare command 1
        s.receive_data(bytes([b]), 0.0)
    assert [type(e) for e in events(s)] == [ps.SyncStep, ps.SyncStep, ps.SyncStep, ps.Opened]


def test_serial_garbage_before_sync_is_skipped():
    s = ps.ServerSession()
    s.receive_data(b"WMS2\r" + SYNC0, 0.0)  # ARIA's radio-modem string on serial links
    assert s.data_to_send() == SYNC0
    assert s.dropped_bytes == 5


def test_sequence_error_restarts_at_sync0():
    s = ps.ServerSession()
    s.receive_data(SYNC0 + SYNC2, 0.0)
    assert s.data_to_send() == SYNC0  # no reply to the out-of-order SYNC2
    assert events(s) == [ps.SyncStep(0), ps.SyncError(expected=1, got=2)]
    s.receive_data(SYNC1, 0.1)  # SYNC1 is now out of order too: the handshake restarted
    assert s.data_to_send() == b""
    s.receive_data(SYNC0 + SYNC1 + SYNC2, 0.2)
    assert s.data_to_send() == SYNC0 + SYNC1 + SYNC2_REPLY


def test_open_before_handshake_does_not_open():
    s = ps.ServerSession()
    s.receive_data(OPEN_1 + encode_command(Cmd.VEL, 300), 0.0)  # ARIA's "dislodge" OPEN
    assert not s.is_open
    evs = events(s)
    assert isinstance(evs[0], ps.SyncError) and isinstance(evs[1], ps.Ignored)


def test_open_state_reads_0_1_2_as_pulse_open_close():
    s = opened()
    s.receive_data(SYNC0, 1.0)  # PULSE
    s.receive_data(OPEN_1, 1.1)  # re-OPEN: nothing
    assert s.data_to_send() == b""  # no SYNC echoes once open
    evs = events(s)
    assert isinstance(evs[0], ps.CommandReceived) and evs[0].packet.cmd == 0
    assert isinstance(evs[1], ps.Ignored)
    s.receive_data(encode_command(Cmd.VEL, -300), 1.2)
    (ev,) = events(s)
    assert ev.packet.cmd == Cmd.VEL and ev.packet.value == -300
    s.receive_data(CLOSE_1 + encode_command(Cmd.VEL, 100), 1.3)
    assert events(s) == [ps.Closed()]  # nothing after CLOSE
    assert s.state is ps.State.CLOSED


def test_reset_after_close_returns_to_wait():
    s = opened()
    s.receive_data(CLOSE_1, 1.0)
    events(s)
    s.reset()
    assert s.state is ps.State.WAIT
    s.receive_data(SYNC0 + SYNC1 + SYNC2 + OPEN_1, 2.0)
    assert s.data_to_send() == SYNC0 + SYNC1 + SYNC2_REPLY
    assert [type(e) for e in events(s)][-1] is ps.Opened


def test_watchdog_expires_once_and_resumes_on_any_packet():
    s = opened(watchdog_s=2.0, now=10.0)
    assert not s.check_watchdog(11.99)
    assert s.check_watchdog(12.0)
    assert not s.check_watchdog(15.0)  # once only
    assert events(s) == [ps.WatchdogExpired(2.0)]
    s.receive_data(SYNC0, 15.5)  # a PULSE counts
    evs = events(s)
    assert isinstance(evs[0], ps.WatchdogResumed) and isinstance(evs[1], ps.CommandReceived)
    assert not s.check_watchdog(17.4)
    assert s.check_watchdog(17.5)


def test_watchdog_fed_by_every_packet_and_idle_in_wait():
    s = opened(watchdog_s=1.0, now=0.0)
    for k in range(1, 20):
        s.receive_data(encode_command(Cmd.VEL, 300), k * 0.9)
        assert not s.check_watchdog(k * 0.9 + 0.89)
    w = ps.ServerSession(watchdog_s=1.0)
    w.receive_data(SYNC0, 0.0)
    assert not w.check_watchdog(100.0)  # only an open server has a watchdog


def test_watchdog_disabled():
    s = opened(watchdog_s=None)
    assert not s.check_watchdog(1e9)


def test_corrupt_packets_are_counted_and_skipped():
    s = ps.ServerSession()
    bad = bytearray(SYNC0)
    bad[-1] ^= 0x01
    s.receive_data(bytes(bad) + SYNC0, 0.0)
    assert s.data_to_send() == SYNC0
    assert s.checksum_errors == 1


def test_stalled_partial_packet_is_discarded_after_timeout():
    s = ps.ServerSession()
    # A garbage header announcing 255 bytes would swallow the SYNC0 that follows.
    s.receive_data(b"\xfa\xfb\xff\x01\x02" + SYNC0, 0.0)
    assert s.data_to_send() == b"" and s.pending_bytes == 11
    dropped = s.discard_partial(0.2)
    assert s.data_to_send() == SYNC0  # the complete packet inside the stall is delivered
    assert dropped == 5 and s.pending_bytes == 0
    assert s.bytes_in == 11 and s.dropped_bytes == 5


def test_random_garbage_then_good_handshake():
    rng = random.Random(7)
    s = ps.ServerSession()
    junk = bytes(rng.getrandbits(8) for _ in range(200_000))
    s.receive_data(junk, 0.0)
    s.discard_partial(0.1)
    events(s)
    s.data_to_send()
    s.reset()
    s.receive_data(SYNC0 + SYNC1 + SYNC2, 1.0)
    assert s.data_to_send().endswith(SYNC2_REPLY)
    # invariant: every byte fed is in a packet, dropped or pending
    assert s.bytes_in == len(junk) + 18
    assert s.dropped_bytes + s.pending_bytes <= s.bytes_in


def test_send_frames_and_refuses_reset_types():
    s = ps.ServerSession()
    pkt = s.send(b"\x32" + bytes(19))
    body = PacketReader().feed(pkt)
    assert body == [b"\x32" + bytes(19)]
    for t in (0xFE, 0xFF):
        with pytest.raises(LocalProtocolError, match="reserved"):
            s.send(bytes([t, 1, 2]))
    assert not s.data_to_send()  # nothing was queued either


def test_reset_type_check_is_not_an_assert():
    """`python -O` strips asserts; the reserved-type rule must hold there too."""
    code = ("from patrolbot.protocol.server import ServerSession\n"
            "from patrolbot.protocol.errors import LocalProtocolError\n"
            "try:\n    ServerSession().send(b'\\xff')\nexcept LocalProtocolError:\n    print('refused')\n")
    out = subprocess.run([sys.executable, "-O", "-c", code], capture_output=True, text=True, timeout=60,
                         cwd=Path(__file__).resolve().parents[1])
    assert out.returncode == 0 and out.stdout.strip() == "refused", out.stderr


def test_custom_identity_in_sync2_reply():
    s = ps.ServerSession("Robo", "Pioneer", "p3dx-sh")
    s.receive_data(SYNC0 + SYNC1 + SYNC2, 0.0)
    body = PacketReader().feed(s.data_to_send())[-1]
    assert body == b"\x02Robo\x00Pioneer\x00p3dx-sh\x00"
