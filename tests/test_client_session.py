"""ClientSession (sans-IO) against scripted server bytes on a virtual clock: handshake, retries,
stale-session recovery, CONFIG retries, keep-alive, held commands, close, serial baud switch."""

from __future__ import annotations

import pytest
from aria_capture import require_capture

from patrolbot.protocol import client as cs
from patrolbot.protocol.commands import Cmd, decode_command, encode_command, sim_step_body, vel2_value
from patrolbot.protocol.errors import LocalProtocolError
from patrolbot.protocol.framing import PacketReader, encode_packet
from patrolbot.protocol.packets import (
    ConfigPacket,
    EncoderPacket,
    LockstepAck,
    StandardSip,
    StepAck,
    SyncReply,
)

SIP = encode_packet(StandardSip(x=0, y=0, th=0, battery=130).encode())
SIP_MOVING = encode_packet(StandardSip(x=5, left_vel=100, right_vel=100, moving=True).encode())
SYNC2_REPLY = encode_packet(SyncReply(2, "PatrolBot", "Pioneer", "patrolbot-sh").encode())
FAST = cs.SessionTiming()


class Harness:
    """Drives a session on a virtual clock, decoding what it sends."""

    def __init__(self, session: cs.ClientSession, t0: float = 100.0):
        self.s = session
        self.now = t0
        self.sent: list[tuple[float, int, int | None]] = []  # (t, cmd, value)
        self.raw = bytearray()
        self.events: list = []
        self._reader = PacketReader()

    def pump(self) -> None:
        data = self.s.data_to_send()
        if data:
            self.raw += data
            for body in self._reader.feed(data):
                c = decode_command(body)
                self.sent.append((self.now, c.cmd, c.value))
        while (ev := self.s.next_event()) is not None:
            self.events.append(ev)

    def advance(self, dt: float, step: float = 0.01) -> None:
        end = self.now + dt
        while self.now < end - 1e-9:
            self.now = min(end, self.now + step)
            self.s.poll(self.now)
            self.pump()

    def feed(self, data: bytes) -> None:
        self.s.receive_data(data, self.now)
        self.pump()

    def cmds(self, since: float = -1.0) -> list[int]:
        return [c for t, c, _ in self.sent if t >= since]

    def last_cmd(self) -> int:
        return self.sent[-1][1]

    def answer_syncs(self, config: bytes | None = None, max_s: float = 3.0) -> None:
        """Echo SYNC0/1, answer SYNC2, optionally CONFIG, until connected."""
        answered = 0
        end = self.now + max_s
        while self.now < end and not self.s.connected:
            self.advance(0.01)
            while answered < len(self.sent):
                _, cmd, value = self.sent[answered]
                answered += 1
                st = self.s.state
                if st == "sync" and cmd in (0, 1) and value is None:
                    self.feed(encode_packet(bytes((cmd,))))
                elif st == "sync" and cmd == 2 and value is None:
                    self.feed(SYNC2_REPLY)
                elif cmd == Cmd.CONFIG and config is not None:
                    self.feed(config)


def config_packet(**kw) -> bytes:
    base = dict(robot_class="Pioneer", subclass="patrolbot-sh", serial="EMU0001", rot_vel_top=500,
                trans_vel_top=2200, name="PatrolBot", sip_cycle=100, rot_vel_max=300, trans_vel_max=1500,
                ticks_mm=134, auto_baud=2)
    base.update(kw)
    return encode_packet(ConfigPacket(**base).encode())


def test_tcp_handshake_matches_aria_order_and_timing():
    h = Harness(cs.ClientSession(cs.SessionOptions(request_encoder=False)))
    h.s.start(h.now)
    t0 = h.now
    h.answer_syncs(config=config_packet())
    assert h.s.connected
    cmds = [c for _, c, _ in h.sent]
    # SYNC0, SYNC1, SYNC2, OPEN 1, CONFIG 1, ENABLE 1 (like the capture's sessions C/D)
    assert cmds[:6] == [0, 1, 2, Cmd.OPEN, Cmd.CONFIG, Cmd.ENABLE]
    assert h.sent[3][2] == 1 and h.sent[4][2] == 1 and h.sent[5][2] == 1
    assert h.sent[0][2] is None and h.sent[2][2] is None  # SYNCs go out bare
    # ARIA paces the steps ~70 ms apart and waits one cycle before OPEN.
    assert 0.05 <= h.sent[1][0] - h.sent[0][0] <= 0.1
    assert 0.08 <= h.sent[3][0] - h.sent[2][0] <= 0.13
    connected = [e for e in h.events if isinstance(e, cs.Connected)]
    assert connected and connected[0].subclass == "patrolbot-sh" and connected[0].config.ticks_mm == 134
    assert [e for e in h.events if isinstance(e, cs.Identified)][0].name == "PatrolBot"
    assert h.now - t0 < 0.6


def test_handshake_against_aria_capture_session_b_replies():
    """Feed the server side of capture session B exactly as recorded; check the session connects."""
    cap = require_capture()
    conn = cap["B"][0]
    replies = [ln.raw for ln in conn if ln.direction == "S>C"]
    h = Harness(cs.ClientSession(cs.SessionOptions(request_encoder=False, enable_motors=False)))
    h.s.start(h.now)
    queue = [r for r in replies if not cs.is_sip(r[3])]
    sips = [r for r in replies if cs.is_sip(r[3])]
    assert sips
    for _ in range(300):
        h.advance(0.01)
        if not queue:
            break
        st = h.s.state
        if (st == "sync" and h.last_cmd() in (0, 1, 2)) or st == "config":
            h.feed(queue.pop(0))
    assert h.s.connected, h.s.state
    for i in range(10):  # the recorded SIPs, every 100 ms, keep the link up
        h.advance(0.1)
        h.feed(sips[i % len(sips)])
    assert h.s.connected
    got = [e for e in h.events if isinstance(e, cs.PacketReceived) and cs.is_sip(e.ptype)]
    assert len(got) == 10 and StandardSip.decode(got[0].body).battery == 130
    assert h.s.identity == ("PatrolBot", "Pioneer", "patrolbot-sh")
    assert h.s.config is not None and h.s.config.serial == "SCRATCH0001"
    client_cmds = [decode_command(ln.raw[3:-2]).cmd for ln in conn if ln.direction == "C>S"]
    ours = [c for _, c, _ in h.sent]
    # ARIA: SYNC0 SYNC1 SYNC2 OPEN IOREQUEST CONFIG ...; ours skips IOREQUEST (no IO use)
    assert ours[:5] == [c for c in client_cmds[:6] if c != Cmd.IOREQUEST][:5]


def test_silent_peer_gives_up_like_aria_with_open_to_dislodge():
    h = Harness(cs.ClientSession(cs.SessionOptions()))
    h.s.start(h.now)
    t0 = h.now
    h.advance(8.0, step=0.02)
    failed = [e for e in h.events if isinstance(e, cs.HandshakeFailed)]
    assert failed and "no robot responding" in failed[0].reason
    assert h.s.state == "failed"
    syncs = [t - t0 for t, c, v in h.sent if c == 0]
    opens = [t - t0 for t, c, v in h.sent if c == Cmd.OPEN and v == 1]
    assert len(syncs) == 6  # ARIA: 0.07, 1.14, 2.21, 3.28, 4.29, 5.36 s
    assert all(1.0 <= b - a <= 1.15 for a, b in zip(syncs, syncs[1:]))
    assert len(opens) == 2 and abs(opens[0] - syncs[4]) < 0.02
    assert not [e for e in h.events if isinstance(e, cs.SendAtBauds)]  # TCP: no baud sweep


def test_a_failed_handshake_says_what_the_bytes_showed():
    # silence: not one byte (the robot layer words it as "in use by another client" over TCP)
    h = Harness(cs.ClientSession(cs.SessionOptions()))
    h.s.start(h.now)
    h.advance(8.0, step=0.02)
    silent = next(e for e in h.events if isinstance(e, cs.HandshakeFailed))
    assert silent.bytes_received == 0 and "not a single byte back" in silent.reason
    # noise that is not ARCOS: bytes came, so it is not silence
    h = Harness(cs.ClientSession(cs.SessionOptions()))
    h.s.start(h.now)
    for _ in range(400):
        h.feed(b"HTTP/1.1 400 Bad Request\r\n")
        h.advance(0.02)
    noisy = next(e for e in h.events if isinstance(e, cs.HandshakeFailed))
    assert noisy.bytes_received > 0 and "not a single byte" not in noisy.reason


def test_a_robot_streaming_another_sessions_sips_is_in_use_by_another_client():
    """Every CLOSE is answered by more SIPs: someone else keeps the server session open."""
    h = Harness(cs.ClientSession(cs.SessionOptions()))
    h.s.start(h.now)
    t0 = h.now
    while h.s.state != "failed" and h.now - t0 < 120:
        h.feed(SIP)
        h.advance(0.1, step=0.02)
    failed = next(e for e in h.events if isinstance(e, cs.HandshakeFailed))
    assert failed.stale_closes >= 2 and "in use by another client" in failed.reason


def test_failure_time_is_bounded():
    h = Harness(cs.ClientSession(cs.SessionOptions()))
    h.s.start(h.now)
    t0 = h.now
    while h.s.state != "failed" and h.now - t0 < 20:
        h.advance(0.05, step=0.05)
    assert 6.0 <= h.now - t0 <= 7.0


def test_wrong_sync_reply_restarts_at_sync0():
    h = Harness(cs.ClientSession(cs.SessionOptions()))
    h.s.start(h.now)
    h.advance(0.02)
    h.feed(encode_packet(b"\x00"))  # SYNC0 echo
    h.advance(0.1)
    assert h.last_cmd() == 1
    h.feed(encode_packet(b"\x02"))  # wrong: type 2 to SYNC1
    h.advance(0.1)
    assert h.last_cmd() == 0 and h.s.sync_step == 0


@pytest.mark.parametrize("sip", [SIP, SIP_MOVING], ids=["0x32", "0x33"])
def test_stale_open_server_gets_close_then_handshake(sip):
    """Spec 2.7: a SIP (0x32 or 0x33) during sync -> CLOSE, drain >= 200 ms, restart at SYNC0."""
    h = Harness(cs.ClientSession(cs.SessionOptions(request_encoder=False)))
    h.s.start(h.now)
    h.advance(0.02)
    assert h.last_cmd() == 0
    h.feed(sip)
    t_close = h.now
    assert h.sent[-1][1:] == (Cmd.CLOSE, 1)
    h.advance(0.1)
    h.feed(sip)  # still streaming: another CLOSE
    assert h.sent[-1][1:] == (Cmd.CLOSE, 1)
    h.advance(0.25)
    sync0_after = [t for t, c, v in h.sent if c == 0 and t > t_close]
    assert sync0_after and sync0_after[0] - t_close >= 0.2
    h.answer_syncs(config=config_packet())
    assert h.s.connected and h.s.stale_closes == 2


def test_config_rerequested_every_200ms_then_gives_up_after_1s():
    h = Harness(cs.ClientSession(cs.SessionOptions(request_encoder=False, enable_motors=False)))
    h.s.start(h.now)
    h.answer_syncs(config=None, max_s=3.0)
    assert h.s.connected and h.s.config is None
    t_open = [t for t, c, v in h.sent if c == Cmd.OPEN and v == 1][0]  # not SYNC1 (same number)
    configs = [t for t, c, v in h.sent if c == Cmd.CONFIG]
    assert 5 <= len(configs) <= 6
    assert all(0.19 <= b - a <= 0.23 for a, b in zip(configs, configs[1:]))
    connected_at = h.now
    assert 1.0 <= connected_at - t_open <= 1.1


def test_keepalive_pulse_and_held_velocity_resend():
    h = Harness(cs.ClientSession(cs.SessionOptions(request_encoder=False)))
    h.s.start(h.now)
    h.answer_syncs(config=config_packet())
    t0 = h.now

    def sip_feed(dt: float) -> None:  # a SIP every 100 ms keeps the link up
        end = h.now + dt
        while h.now < end - 1e-9:
            h.advance(0.1)
            h.feed(SIP)

    sip_feed(1.6)
    pulses = [t for t, c, v in h.sent if c == 0 and t > t0]
    assert len(pulses) == 3 and all(0.49 <= b - a <= 0.52 for a, b in zip(pulses, pulses[1:]))
    t1 = h.now
    h.s.hold(Cmd.VEL, 300, h.now)
    h.pump()
    assert h.sent[-1][1:] == (Cmd.VEL, 300)
    h.s.hold(Cmd.VEL, 300, h.now)  # unchanged: not re-sent at once
    h.pump()
    assert len([1 for t, c, v in h.sent if c == Cmd.VEL and t >= t1]) == 1
    sip_feed(1.55)
    vels = [t for t, c, v in h.sent if c == Cmd.VEL and t >= t1]
    assert len(vels) == 4 and all(0.49 <= b - a <= 0.52 for a, b in zip(vels, vels[1:]))
    assert not [t for t, c, v in h.sent if c == 0 and t > t1]  # re-sent commands count as traffic
    h.s.hold(Cmd.VEL, 0, h.now)  # changed value: at once
    h.pump()
    assert h.sent[-1][1:] == (Cmd.VEL, 0)
    h.s.hold(Cmd.VEL2, vel2_value(200, 400), h.now)  # VEL2 cancels the VEL hold
    h.pump()
    assert set(h.s.held()) == {Cmd.VEL2}


def test_link_lost_after_no_sip_for_timeout():
    t = cs.SessionTiming(sip_timeout_s=0.5)
    h = Harness(cs.ClientSession(cs.SessionOptions(request_encoder=False), t))
    h.s.start(h.now)
    h.answer_syncs(config=config_packet())
    h.feed(SIP)
    h.advance(0.45)
    assert h.s.connected
    h.advance(0.1)
    lost = [e for e in h.events if isinstance(e, cs.LinkLost)]
    assert lost and h.s.state == "lost"


def test_clean_close_sequence():
    h = Harness(cs.ClientSession(cs.SessionOptions(request_encoder=False)))
    h.s.start(h.now)
    h.answer_syncs(config=config_packet())
    h.s.hold(Cmd.VEL, 250, h.now)
    h.pump()
    t0, n0 = h.now, len(h.sent)
    h.s.close(h.now)
    h.pump()
    h.advance(0.2)
    tail = [(c, v) for t, c, v in h.sent[n0:]]
    assert tail == [(Cmd.VEL, 0), (Cmd.RVEL, 0), (Cmd.ENABLE, 0), (Cmd.CLOSE, 1)]
    t_close = [t for t, c, v in h.sent if c == Cmd.CLOSE][-1]
    assert 0.09 <= t_close - t0 <= 0.12
    assert any(isinstance(e, cs.Closed) for e in h.events) and h.s.closed
    assert h.raw.endswith(encode_command(Cmd.CLOSE, 1))


def test_serial_wms2_and_baud_switch_events():
    opts = cs.SessionOptions(serial=True, baud=9600, switch_to_baud=38400, request_encoder=False)
    h = Harness(cs.ClientSession(opts))
    h.s.start(h.now)
    h.pump()
    assert bytes(h.raw).startswith(b"WMS2\r")
    h.advance(0.15)
    assert not h.sent  # draining 200 ms before SYNC0
    h.answer_syncs(config=config_packet(auto_baud=2), max_s=0.6)
    assert h.s.state in (cs.ClientState.BAUD_SET, cs.ClientState.BAUD_PULSE, cs.ClientState.BAUD_CHECK)
    assert [(c, v) for _, c, v in h.sent if c == Cmd.HOSTBAUD] == [(Cmd.HOSTBAUD, 2)]
    h.advance(0.05)
    assert [e.baud for e in h.events if isinstance(e, cs.SetBaud)] == [38400]
    h.feed(SIP)  # anything received at the new baud = success
    h.advance(0.02)
    assert h.s.connected and h.s.baud == 38400


def test_serial_baud_switch_reverts_without_answer_and_sweeps_close_on_misses():
    opts = cs.SessionOptions(serial=True, baud=9600, switch_to_baud=38400, request_encoder=False)
    h = Harness(cs.ClientSession(opts))
    h.s.start(h.now)
    h.answer_syncs(config=config_packet(auto_baud=2), max_s=0.6)
    h.advance(1.1)
    assert [e.baud for e in h.events if isinstance(e, cs.SetBaud)] == [38400, 9600]
    assert h.s.connected and h.s.baud == 9600
    # a silent serial peer: on the 2nd miss, CLOSE at every baud (ARIA)
    h2 = Harness(cs.ClientSession(cs.SessionOptions(serial=True)))
    h2.s.start(h2.now)
    h2.advance(2.5, step=0.05)
    sweeps = [e for e in h2.events if isinstance(e, cs.SendAtBauds)]
    assert len(sweeps) == 1 and sweeps[0].bauds[0] == 9600 and sweeps[0].restore == 9600
    assert sweeps[0].data == encode_command(Cmd.CLOSE, 1)


def test_lockstep_opt_in_and_step_timeout():
    opts = cs.SessionOptions(request_encoder=True, sim_stat=True, lockstep=True)
    h = Harness(cs.ClientSession(opts))
    h.s.start(h.now)
    h.answer_syncs(config=config_packet(), max_s=0.6)
    assert h.s.state == "lockstep"
    sent = [(c, v) for _, c, v in h.sent]
    first = sent.index((Cmd.SIM_LOCKSTEP, 1))
    assert sent[first - 3:first + 1] == [(Cmd.ENABLE, 1), (Cmd.ENCODER, 2), (Cmd.SIM_STAT, 2),
                                         (Cmd.SIM_LOCKSTEP, 1)]
    assert set(sent[first:]) == {(Cmd.SIM_LOCKSTEP, 1)}  # later: only retries of the request
    h.feed(encode_packet(LockstepAck(True, 0).encode()))
    assert h.s.connected and h.s.lockstep
    h.advance(2.0, step=0.1)  # no SIPs, no step outstanding: not lost
    assert h.s.connected
    h.s.step(h.now)
    h.pump()
    assert h.raw.endswith(encode_packet(sim_step_body(1)))  # SIM_STEP to cycle 1
    h.feed(SIP)
    assert h.s.steps_outstanding == 1  # the cycle is complete only with its StepAck
    h.feed(encode_packet(StepAck(1).encode()))
    assert h.s.steps_outstanding == 0 and h.s.cycle_received == 1
    h.s.step(h.now)
    h.advance(0.6)
    assert h.s.state == "lost"


# ---- every state x every call (h11's rule: a call in the wrong state is a LocalProtocolError) -----

T = cs.ClientState
LOCKSTEP_ACK = encode_packet(LockstepAck(True, 0).encode())
# Each baud phase lasts 50 ms, so the 5 ms ticks below see every one of them.
SLOW_BAUD = cs.SessionTiming(baud_settle_s=0.05)


def _drive(h: Harness, target: cs.ClientState, *, config: bytes | None, ack_lockstep: bool = True,
           stale: bool = False, max_s: float = 5.0) -> Harness:
    """Tick 5 ms at a time, answering like a robot, until the session is in `target`."""
    answered = 0
    end = h.now + max_s
    while h.s.state is not target:
        assert h.now < end, f"never reached {target.name}; stuck in {h.s.state.name}"
        h.advance(0.005, step=0.005)
        while answered < len(h.sent) and h.s.state is not target:
            _, cmd, value = h.sent[answered]
            answered += 1
            st = h.s.state
            if st is T.SYNC and stale:
                h.feed(SIP)  # a server still open from an earlier client
            elif st is T.SYNC and cmd in (0, 1) and value is None:
                h.feed(encode_packet(bytes((cmd,))))
            elif st is T.SYNC and cmd == 2 and value is None:
                h.feed(SYNC2_REPLY)
            elif cmd == Cmd.CONFIG and config is not None:
                h.feed(config)
            elif cmd == Cmd.SIM_LOCKSTEP and value == 1 and ack_lockstep:
                h.feed(LOCKSTEP_ACK)
    return h


def reach(name: str) -> Harness:
    """A session in the state `name` (a ClientState value, or "connected_lockstep")."""
    cfg = config_packet()
    serial_baud = name in ("baud_set", "baud_pulse", "baud_check")
    opts = cs.SessionOptions(serial=name == "drain" or serial_baud, baud=9600,
                             switch_to_baud=38400 if serial_baud else 0, request_encoder=False,
                             lockstep=name in ("lockstep", "connected_lockstep"))
    h = Harness(cs.ClientSession(opts, SLOW_BAUD))
    if name == "idle":
        return h
    h.s.start(h.now)
    h.pump()
    if name in ("drain", "pause"):
        return h
    if name == "failed":
        h.advance(8.0, step=0.05)  # nobody answers
        return h
    if name in ("sync", "stale", "pre_open"):
        return _drive(h, T(name), config=cfg, stale=name == "stale")
    if name == "config":
        return _drive(h, T.CONFIG, config=None)
    if serial_baud:
        return _drive(h, T(name), config=config_packet(auto_baud=2))
    if name == "lockstep":
        return _drive(h, T.LOCKSTEP, config=cfg, ack_lockstep=False)
    _drive(h, T.CONNECTED, config=cfg)
    if name == "lost":
        h.advance(0.6)  # no SIP
    elif name in ("closing", "closed"):
        h.s.close(h.now)
        h.pump()
        if name == "closed":
            h.advance(0.2)
    return h


STATE_NAMES = [s.value for s in T] + ["connected_lockstep"]
CALLS = {
    "start": lambda s, now: s.start(now),
    "send": lambda s, now: s.send(Cmd.SONAR, 0, now),
    "hold": lambda s, now: s.hold(Cmd.VEL, 150, now),
    "release": lambda s, now: s.release(Cmd.VEL),
    "step": lambda s, now: s.step(now, 1),
    "close": lambda s, now: s.close(now),
    "poll": lambda s, now: s.poll(now),
    "receive_data": lambda s, now: s.receive_data(SIP, now),
    "next_event": lambda s, now: s.next_event(),
    "data_to_send": lambda s, now: s.data_to_send(),
    "held": lambda s, now: s.held(),
}
ALLOWED = {
    "start": {"idle"},
    "send": {"connected", "connected_lockstep"},
    "hold": {"connected", "connected_lockstep"},
    "release": {"connected", "connected_lockstep"},
    "step": {"connected_lockstep"},
}


def test_reach_gives_every_state():
    for name in STATE_NAMES:
        h = reach(name)
        assert h.s.state.value == name.replace("connected_lockstep", "connected"), name
        assert h.s.lockstep == (name == "connected_lockstep")


@pytest.mark.parametrize("call", list(CALLS))
@pytest.mark.parametrize("name", STATE_NAMES)
def test_every_call_in_every_state(name, call):
    h = reach(name)
    h.pump()  # whatever getting here queued is gone
    before, sent_before = h.s.state, h.s.commands_sent
    if name in ALLOWED.get(call, STATE_NAMES):
        CALLS[call](h.s, h.now)
        if call == "start":
            assert h.s.state is T.PAUSE
        elif call in ("send", "hold", "step"):
            assert h.s.commands_sent > sent_before and h.s.data_to_send()
    else:
        with pytest.raises(LocalProtocolError, match=before.name):
            CALLS[call](h.s, h.now)
        # refused means refused: nothing queued, nothing changed
        assert h.s.state is before and h.s.commands_sent == sent_before and not h.s.data_to_send()


def test_step_limits():
    h = reach("connected_lockstep")
    with pytest.raises(ValueError):
        h.s.step(h.now, 0)
    with pytest.raises(ValueError):
        h.s.step(h.now, 101)
    h.s.step(h.now, 60)
    with pytest.raises(LocalProtocolError, match="outstanding"):
        h.s.step(h.now, 41)  # 101 cycles would be outstanding: the emulator would refuse the target
    h.s.step(h.now, 40)
    assert h.s.steps_outstanding == 100 and h.s.cycle_requested == 100
    assert not isinstance(LocalProtocolError("x"), ValueError)  # a bug, not bad input


# ---- lockstep cycles: each handed out once, whatever is lost or re-sent ------------------------------

def _cycle(n: int, repeat: bool = False) -> bytes:
    """Cycle n as the emulator sends it: SIP (x = n), ENCODER, StepAck (11 bytes framed)."""
    return (encode_packet(StandardSip(x=n).encode())
            + encode_packet(EncoderPacket(n, n).encode()) + encode_packet(StepAck(n, repeat).encode()))


def _sips(h: Harness) -> list[StandardSip]:
    return [StandardSip.decode(e.body) for e in h.events
            if isinstance(e, cs.PacketReceived) and cs.is_sip(e.ptype)]


def test_lockstep_cycle_is_handed_out_on_its_step_ack_and_a_duplicate_is_dropped():
    h = reach("connected_lockstep")
    h.s.step(h.now)
    h.pump()
    h.feed(_cycle(1)[:-11])  # SIP and ENCODER, StepAck not yet there
    assert not _sips(h)
    h.feed(_cycle(1)[-11:])
    assert [s.x for s in _sips(h)] == [1]
    kinds = [e.ptype for e in h.events if isinstance(e, cs.PacketReceived)]
    assert kinds == [0x32, 0x90]  # the StepAck itself is the session's, not the caller's
    h.feed(_cycle(1, repeat=True))  # the answer to a re-step that crossed the first copy
    assert len(_sips(h)) == 1 and h.s.duplicate_cycles == 1 and h.s.cycle_received == 1


def test_lockstep_restep_repeats_the_same_cycle_number():
    h = reach("connected_lockstep")
    h.s.step(h.now)
    h.pump()
    n0 = len(h.raw)
    h.advance(0.25)  # nothing comes back: re-step after 0.1 s, and again after 0.2 s
    assert h.s.resteps == 2 and h.s.connected
    assert bytes(h.raw[n0:]) == encode_packet(sim_step_body(1)) * 2  # cycle 1 again, never cycle 2
    h.feed(_cycle(1, repeat=True))
    assert len(_sips(h)) == 1 and h.s.steps_outstanding == 0


def test_lockstep_cycle_without_its_sip_or_ack_is_dropped_and_asked_for_again():
    h = reach("connected_lockstep")
    h.s.step(h.now)
    h.pump()
    h.feed(encode_packet(EncoderPacket(1, 1).encode()) + encode_packet(StepAck(1).encode()))  # SIP lost
    assert not _sips(h) and h.s.steps_outstanding == 1 and h.s.dropped_cycles == 1
    h.feed(_cycle(1, repeat=True)[:-11])  # this time the StepAck is lost
    h.feed(_cycle(1, repeat=True))  # and the next copy is whole
    assert [s.x for s in _sips(h)] == [1] and h.s.dropped_cycles == 2
    assert h.s.steps_outstanding == 0
