"""Fuzzing both protocol sides with hypothesis: arbitrary byte streams in arbitrary chunks.

No exception, the state stays one of the documented ones, and the resync counters account for
every byte: bytes_in == bytes of delivered packets + dropped_bytes + pending. The streams mix
real packets (so the state machines really move) with garbage. `scripts/fuzz_long.py` runs the
same checks for as long as you like.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from patrolbot.params import load_robot_params
from patrolbot.protocol import client as cs
from patrolbot.protocol import server as ps
from patrolbot.protocol.commands import encode_command
from patrolbot.protocol.framing import PacketReader, encode_packet
from patrolbot.protocol.packets import LockstepAck, StepAck, SyncReply
from sim_server.emulator import RobotEmulator
from sim_server.firmware import Firmware

PARAMS = load_robot_params("patrolbot")
_FW = Firmware(PARAMS)
SERVER_PACKETS = [
    SyncReply(0).encode(), SyncReply(1).encode(),
    SyncReply(2, "PatrolBot", "Pioneer", "patrolbot-sh").encode(),
    _FW.sip().encode(), _FW.config_packet().encode(), LockstepAck(enabled=True, sim_time_ms=5).encode(),
    StepAck(1).encode(), StepAck(7, repeat=True).encode(),
]

HANDSHAKE = [encode_packet(b) for b in SERVER_PACKETS[:3]] + [encode_packet(SERVER_PACKETS[4]),
                                                           encode_packet(SERVER_PACKETS[5])]
SIPS = [encode_packet(SERVER_PACKETS[3])] * 30
wire_item = st.one_of(
    st.sampled_from(SERVER_PACKETS).map(encode_packet),
    st.binary(min_size=1, max_size=40).map(lambda b: encode_packet(b)),  # valid frame, any body
    st.binary(max_size=60),  # garbage
    st.just(b"\xfa\xfb"), st.just(b"\xfa\xfb\xff"), st.just(b"\xfa"),  # false headers
)
command_item = st.one_of(
    st.tuples(st.integers(0, 255), st.one_of(st.none(), st.integers(-32768, 32767),
                                             st.binary(max_size=20))).map(lambda c: encode_command(*c)),
    st.sampled_from([0, 1, 2]).map(lambda n: encode_command(n)),  # SYNC0..2
    st.just(encode_command(1, 1)), st.just(encode_command(4, 1)),  # OPEN, ENABLE 1
    st.binary(max_size=60), st.just(b"\xfa\xfb"), st.just(b"\xfa\xfb\xff"),
)


OPEN_PREFIX = b"".join(encode_command(n) for n in (0, 1, 2)) + encode_command(1)  # SYNC0-2, OPEN


def _with_damage(good: list[bytes], damage: list[tuple[int, bytes]]) -> bytes:
    """The good stream with damage items inserted at the given indices (a real link, mostly sane)."""
    parts = list(good)
    for i, junk in sorted(damage, reverse=True):
        parts.insert(i % (len(parts) + 1), junk)
    return b"".join(parts)


def _chunks(data: bytes, cuts: list[int]) -> list[bytes]:
    out, i = [], 0
    for c in cuts:
        if i >= len(data):
            break
        out.append(data[i:i + c])
        i += c
    if i < len(data):
        out.append(data[i:])
    return out


def _delivered_bytes(reader_owner, attr: str, hook: str):
    """Wrap the method that receives decoded bodies so the test can count their wire bytes."""
    seen: list[int] = []
    orig = getattr(reader_owner, hook)

    def wrapped(body_or_bodies, *rest):
        bodies = body_or_bodies if isinstance(body_or_bodies, list) else [body_or_bodies]
        seen.extend(len(b) + 5 for b in bodies)
        return orig(body_or_bodies, *rest)

    setattr(reader_owner, hook, wrapped)
    return seen


@pytest.mark.slow
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data(), st.booleans(), st.booleans())
def test_client_session_against_the_emulator_over_a_damaging_link(data, lockstep, serial):
    """ClientSession <-> RobotEmulator (no sockets); hypothesis damages and chunks both directions."""
    sess = cs.ClientSession(cs.SessionOptions(lockstep=lockstep, serial=serial, sim_stat=True))
    seen = _delivered_bytes(sess, "reader", "_on_packet")
    emu = RobotEmulator(PARAMS, allow_lockstep=True, serial_line=serial)
    emu.begin_session(0.0)
    now, fed_client, fed_server = 0.0, 0, 0
    sess.start(now)
    states = set()
    out_check = PacketReader()
    for i in range(data.draw(st.integers(10, 70), label="steps")):
        now += data.draw(st.sampled_from([0.0, 0.02, 0.05, 0.1, 0.1, 0.1, 0.25, 0.6]), label="gap")
        sess.poll(now)
        if sess.connected:
            if sess.lockstep and sess.steps_outstanding <= 0:  # granted (else step() is refused)
                sess.step(now, 1)
            if i % 4 == 0:
                sess.hold(11, data.draw(st.integers(-2000, 2000), label="vel"), now)  # VEL, held
        c2s = sess.data_to_send()
        out_check.feed(c2s)
        for direction in ("c2s", "s2c"):
            raw = c2s if direction == "c2s" else emu.poll(now)
            if data.draw(st.integers(0, 9), label=f"damage {direction}") == 0:
                junk = data.draw(wire_item if direction == "s2c" else command_item, label="junk")
                at = data.draw(st.integers(0, len(raw)), label="at")
                raw = raw[:at] + junk + raw[at:]
            if raw and data.draw(st.integers(0, 19), label=f"flip {direction}") == 0:
                k = data.draw(st.integers(0, len(raw) - 1), label="byte")
                raw = raw[:k] + bytes([raw[k] ^ 0x5A]) + raw[k + 1:]
            cuts = data.draw(st.lists(st.integers(1, 40), max_size=8), label="cuts")
            for chunk in _chunks(raw, cuts):
                if direction == "c2s":
                    emu.feed(chunk, now)
                    fed_server += len(chunk)
                else:
                    sess.receive_data(chunk, now)
                    fed_client += len(chunk)
        while (ev := sess.next_event()) is not None:
            assert isinstance(ev, cs.Event.__args__)  # type: ignore[attr-defined]
        assert isinstance(sess.state, cs.ClientState)
        states.add(sess.state)
        x, y, th = emu.truth()
        assert all(v == v and abs(v) < 1e6 for v in (x, y, th))
    r = sess.reader
    assert r.bytes_in == fed_client == sum(seen) + r.dropped_bytes + r.pending
    es = emu.session
    assert es.bytes_in + emu.stats.bytes_in == fed_server  # this session + any folded earlier one
    # whatever the client sent is well-formed ARCOS (a serial start adds the WMS2 preamble)
    assert out_check.dropped_bytes <= (len(cs.WMS2) if serial else 0) and out_check.pending == 0


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(command_item, max_size=40), st.lists(st.integers(1, 70), max_size=60),
       st.lists(st.floats(0.0, 1.5), min_size=1, max_size=60), st.lists(st.booleans(), max_size=60))
def test_server_session_survives_any_stream(items, cuts, gaps, expire):
    sess = ps.ServerSession("PatrolBot", "Pioneer", "patrolbot-sh", watchdog_s=2.0)
    seen = _delivered_bytes(sess, "_reader", "_dispatch")
    data = OPEN_PREFIX + b"".join(items)
    now = 0.0
    for i, chunk in enumerate(_chunks(data, cuts)):
        now += gaps[i % len(gaps)]
        sess.receive_data(chunk, now)
        if i < len(expire) and expire[i]:
            sess.discard_partial(now)  # the endpoint's inter-byte timeout
        sess.check_watchdog(now)
        while sess.next_event() is not None:
            pass
        out = PacketReader()
        out.feed(sess.data_to_send())
        assert out.dropped_bytes == 0 and out.pending == 0  # replies are always whole packets
        assert sess.state in set(ps.State)
    assert sess.bytes_in == len(data)
    assert sess.bytes_in == sum(seen) + sess.dropped_bytes + sess.pending_bytes
    sess.discard_partial(now + 1)
    assert sess.pending_bytes == 0 and sess.bytes_in == sum(seen) + sess.dropped_bytes


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(command_item, max_size=40), st.lists(st.integers(1, 70), max_size=40),
       st.lists(st.floats(0.0, 0.5), min_size=1, max_size=40))
def test_emulator_with_firmware_survives_any_command_stream(items, cuts, gaps):
    """The server session plus the firmware behind it: any command, any argument, any time."""
    emu = RobotEmulator(PARAMS, allow_lockstep=True)
    emu.begin_session(0.0)
    data = OPEN_PREFIX + b"".join(items)
    now = 0.0
    out = PacketReader()
    for i, chunk in enumerate(_chunks(data, cuts)):
        now += gaps[i % len(gaps)]
        emu.feed(chunk, now)
        out.feed(emu.poll(now))
        x, y, th = emu.truth()
        # finite, and no farther than SIM_SET_POSE can put it (i32 mm: +-2147 km)
        assert all(v == v and abs(v) < 2.2e6 for v in (x, y, th))
    out.feed(emu.poll(now + 1.0))
    assert out.dropped_bytes == 0 and out.pending == 0
    s = emu.session
    assert s.bytes_in == len(data)


def test_watchdog_fires_exactly_at_the_deadline_a_caller_computes():
    """Found by the fuzzer: (last + 2.0) - last can round below 2.0; the emulator then spun forever."""
    last = next(a for a in (i * 0.1 + 1e-3 * i for i in range(1, 100000)) if (a + 2.0) - a < 2.0)
    sess = ps.ServerSession("PatrolBot", "Pioneer", "patrolbot-sh", watchdog_s=2.0)
    for n in (0, 1, 2):
        sess.receive_data(encode_command(n), 0.0)
    sess.receive_data(encode_command(1), last)  # OPEN at `last`
    assert sess.state is ps.State.OPEN and sess.last_packet_at == last
    assert sess.check_watchdog(last + 2.0)
    emu = RobotEmulator(PARAMS)
    emu.begin_session(0.0)
    emu.feed(OPEN_PREFIX, last)
    emu.poll(last + 2.5)  # returns (it used to loop here)
    assert emu.stats.watchdog_expiries == 1
