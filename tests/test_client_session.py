"""ClientSession (sans-IO) against scripted server bytes on a virtual clock: handshake, retries,
stale-session recovery, CONFIG retries, keep-alive, held commands, close, serial baud switch."""

from __future__ import annotations

import pytest
from aria_capture import require_capture

from patrolbot.protocol import client as cs
from patrolbot.protocol.commands import decode_command, encode_command, vel2_value
from patrolbot.protocol.framing import PacketReader, encode_packet
from patrolbot.protocol.packets import ConfigPacket, StandardSip, SyncReply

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
                elif cmd == cs.CONFIG and config is not None:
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
    assert cmds[:6] == [0, 1, 2, cs.OPEN, cs.CONFIG, cs.ENABLE]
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
    queue = [r for r in replies if r[3] not in (0x32, 0x33)]
    sips = [r for r in replies if r[3] in (0x32, 0x33)]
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
    assert ours[:5] == [c for c in client_cmds[:6] if c != cs.IOREQUEST][:5]


def test_silent_peer_gives_up_like_aria_with_open_to_dislodge():
    h = Harness(cs.ClientSession(cs.SessionOptions()))
    h.s.start(h.now)
    t0 = h.now
    h.advance(8.0, step=0.02)
    failed = [e for e in h.events if isinstance(e, cs.HandshakeFailed)]
    assert failed and "no robot responding" in failed[0].reason
    assert h.s.state == "failed"
    syncs = [t - t0 for t, c, v in h.sent if c == 0]
    opens = [t - t0 for t, c, v in h.sent if c == cs.OPEN and v == 1]
    assert len(syncs) == 6  # ARIA: 0.07, 1.14, 2.21, 3.28, 4.29, 5.36 s
    assert all(1.0 <= b - a <= 1.15 for a, b in zip(syncs, syncs[1:]))
    assert len(opens) == 2 and abs(opens[0] - syncs[4]) < 0.02
    assert not [e for e in h.events if isinstance(e, cs.SendAtBauds)]  # TCP: no baud sweep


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
    assert h.sent[-1][1:] == (cs.CLOSE, 1)
    h.advance(0.1)
    h.feed(sip)  # still streaming: another CLOSE
    assert h.sent[-1][1:] == (cs.CLOSE, 1)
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
    t_open = [t for t, c, v in h.sent if c == cs.OPEN and v == 1][0]  # not SYNC1 (same number)
    configs = [t for t, c, v in h.sent if c == cs.CONFIG]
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
    h.s.hold(cs.VEL, 300, h.now)
    h.pump()
    assert h.sent[-1][1:] == (cs.VEL, 300)
    h.s.hold(cs.VEL, 300, h.now)  # unchanged: not re-sent at once
    h.pump()
    assert len([1 for t, c, v in h.sent if c == cs.VEL and t >= t1]) == 1
    sip_feed(1.55)
    vels = [t for t, c, v in h.sent if c == cs.VEL and t >= t1]
    assert len(vels) == 4 and all(0.49 <= b - a <= 0.52 for a, b in zip(vels, vels[1:]))
    assert not [t for t, c, v in h.sent if c == 0 and t > t1]  # re-sent commands count as traffic
    h.s.hold(cs.VEL, 0, h.now)  # changed value: at once
    h.pump()
    assert h.sent[-1][1:] == (cs.VEL, 0)
    h.s.hold(cs.VEL2, vel2_value(200, 400), h.now)  # VEL2 cancels the VEL hold
    h.pump()
    assert set(h.s.held()) == {cs.VEL2}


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
    h.s.hold(cs.VEL, 250, h.now)
    h.pump()
    t0, n0 = h.now, len(h.sent)
    h.s.close(h.now)
    h.pump()
    h.advance(0.2)
    tail = [(c, v) for t, c, v in h.sent[n0:]]
    assert tail == [(cs.VEL, 0), (cs.RVEL, 0), (cs.ENABLE, 0), (cs.CLOSE, 1)]
    t_close = [t for t, c, v in h.sent if c == cs.CLOSE][-1]
    assert 0.09 <= t_close - t0 <= 0.12
    assert any(isinstance(e, cs.Closed) for e in h.events) and h.s.closed
    assert h.raw.endswith(encode_command(cs.CLOSE, 1))


def test_serial_wms2_and_baud_switch_events():
    opts = cs.SessionOptions(serial=True, baud=9600, switch_to_baud=38400, request_encoder=False)
    h = Harness(cs.ClientSession(opts))
    h.s.start(h.now)
    h.pump()
    assert bytes(h.raw).startswith(b"WMS2\r")
    h.advance(0.15)
    assert not h.sent  # draining 200 ms before SYNC0
    h.answer_syncs(config=config_packet(auto_baud=2), max_s=0.6)
    assert h.s.state == "baud"
    assert [(c, v) for _, c, v in h.sent if c == cs.HOSTBAUD] == [(cs.HOSTBAUD, 2)]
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
    assert sweeps[0].data == encode_command(cs.CLOSE, 1)


def test_lockstep_opt_in_and_step_timeout():
    opts = cs.SessionOptions(request_encoder=True, sim_stat=True, lockstep=True)
    h = Harness(cs.ClientSession(opts))
    h.s.start(h.now)
    h.answer_syncs(config=config_packet(), max_s=0.6)
    assert h.s.state == "lockstep"
    sent = [(c, v) for _, c, v in h.sent]
    first = sent.index((cs.SIM_LOCKSTEP, 1))
    assert sent[first - 3:first + 1] == [(cs.ENABLE, 1), (cs.ENCODER, 2), (cs.SIM_STAT, 2),
                                         (cs.SIM_LOCKSTEP, 1)]
    assert set(sent[first:]) == {(cs.SIM_LOCKSTEP, 1)}  # later: only retries of the request
    h.feed(encode_packet(bytes((0xF1, 1, 0, 0, 0, 0))))
    assert h.s.connected and h.s.lockstep
    h.advance(2.0, step=0.1)  # no SIPs, no step outstanding: not lost
    assert h.s.connected
    h.s.step(h.now)
    h.pump()
    assert h.sent[-1][1:] == (cs.SIM_STEP, 1)
    h.feed(SIP)
    assert h.s.steps_outstanding == 0
    h.s.step(h.now)
    h.advance(0.6)
    assert h.s.state == "lost"
