"""ARCOS client session, sans-IO (h11 style): bytes and the caller's clock in, events and bytes out.

The caller feeds received bytes with `receive_data(data, now)`, calls `poll(now)` regularly
(every 10-20 ms), sends what `data_to_send()` returns and handles `next_event()`. Runtime rule:
write `data_to_send()` before acting on events, so a `SetBaud` applies after the bytes before it.
Timings and retries follow ARIA's connect algorithm (arcos-protocol.md 2.3-2.7).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

from .commands import encode_command
from .framing import PacketReader

# Command numbers (arcos-protocol.md 3); SYNC0/1/2 share 0/1/2 with PULSE/OPEN/CLOSE.
PULSE, OPEN, CLOSE = 0, 1, 2
SYNC0, SYNC1, SYNC2 = 0, 1, 2
ENABLE, SETA, SETV, MOVE, ROTATE, SETRV, VEL, HEAD = 4, 5, 6, 8, 9, 10, 11, 12
CONFIG, ENCODER, RVEL, SETRA, STOP, VEL2 = 18, 19, 21, 23, 29, 32
IOREQUEST, HOSTBAUD, ESTOP, SIM_STAT = 40, 50, 55, 237
SIM_LOCKSTEP, SIM_STEP = 241, 242
# Server packet types.
T_CONFIG, T_ENCODER, T_SIMSTAT, T_LOCKSTEP_ACK = 0x20, 0x90, 0x62, 0xF1
T_RESET = (0xFE, 0xFF)

WMS2 = b"WMS2\r"  # ARIA writes this radio-modem string before SYNC0 on serial links (spec 1.5)
BAUD_INDEX = {9600: 0, 19200: 1, 38400: 2, 57600: 3, 115200: 4}
SWEEP_BAUDS = (9600, 38400, 115200, 19200, 57600)  # ARIA's CLOSE sweep on the 2nd miss (spec 2.3)
MAX_SYNC_ATTEMPTS = 50


def is_sip(ptype: int) -> bool:
    """Any 0x3x type is a standard SIP for timing and stale-session purposes (spec 4.1, 9)."""
    return 0x30 <= ptype <= 0x3F


@dataclass(frozen=True)
class SessionTiming:
    """ARIA's connect/keep-alive timings (spec 2.8); tests may shrink the pauses."""

    start_drain_s: float = 0.2  # serial: drain after WMS2 before SYNC0
    sync_reply_timeout_s: float = 1.0
    sync_step_pause_s: float = 0.07  # ARIA sleeps 0.8 cycle between connect steps
    stale_drain_s: float = 0.2  # after CLOSE to a still-open server
    open_delay_s: float = 0.1  # one cycle between the SYNC2 reply and OPEN
    config_retry_s: float = 0.2
    config_wait_s: float = 1.0
    baud_settle_s: float = 0.01
    baud_step_s: float = 0.1
    baud_check_s: float = 0.9
    lockstep_wait_s: float = 1.0
    refresh_s: float = 0.5  # PULSE when idle; held velocities re-sent at least this often
    close_gap_s: float = 0.1  # ENABLE 0 ... CLOSE 1
    sip_timeout_s: float = 0.5  # no SIP for this long = link lost
    # Lockstep: no SIP this long after SIM_STEP = it was lost on the way; ask for one more cycle
    # (what real time does by itself: the next SIP comes one cycle later). 0 = never.
    lockstep_restep_s: float = 0.1


@dataclass(frozen=True)
class SessionOptions:
    serial: bool = False
    baud: int = 9600  # current local baud (serial)
    switch_to_baud: int = 0  # params.client.switch_to_baud; 0 = never switch
    request_io: bool = False
    request_encoder: bool = True
    sim_stat: bool = False
    lockstep: bool = False
    enable_motors: bool = True


# ---- events ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Identified:
    """SYNC2 reply: the runtime checks the subclass now (unknown -> call close())."""

    name: str
    robot_class: str
    subclass: str


@dataclass(frozen=True)
class Connected:
    name: str
    robot_class: str
    subclass: str
    config: Any | None  # patrolbot.protocol.packets.ConfigPacket or None when the robot sent none
    lockstep: bool
    baud: int | None


@dataclass(frozen=True)
class PacketReceived:
    """Any server packet after OPEN (SIP, ENCODER, SIMSTAT, IO, ...), body = type byte + data."""

    ptype: int
    body: bytes
    now: float


@dataclass(frozen=True)
class HandshakeFailed:
    reason: str


@dataclass(frozen=True)
class SetBaud:
    """Serial: change the local baud now (the bytes queued before this event are already sent)."""

    baud: int


@dataclass(frozen=True)
class SendAtBauds:
    """Serial: write `data` once at each baud, then return to `restore` (ARIA's CLOSE sweep)."""

    data: bytes
    bauds: tuple[int, ...]
    restore: int


@dataclass(frozen=True)
class LinkLost:
    reason: str


@dataclass(frozen=True)
class Closed:
    reason: str


Event = Identified | Connected | PacketReceived | HandshakeFailed | SetBaud | SendAtBauds | LinkLost | Closed


def parse_sync2(body: bytes) -> tuple[str, str, str]:
    """SYNC2 reply data: three NUL-terminated strings name, class, subclass (missing -> '')."""
    parts = body[1:].split(b"\x00")
    strs = [p.decode("latin-1") for p in parts[:3]]
    while len(strs) < 3:
        strs.append("")
    return strs[0], strs[1], strs[2]


class ClientSession:
    """The ARCOS client state machine: handshake, keep-alive, held commands, close."""

    def __init__(self, options: SessionOptions | None = None, timing: SessionTiming | None = None):
        self.opt = options or SessionOptions()
        self.t = timing or SessionTiming()
        self.reader = PacketReader()
        self.state = "idle"
        self.baud = self.opt.baud if self.opt.serial else None
        self.identity: tuple[str, str, str] | None = None
        self.config: Any | None = None
        self.lockstep = False
        # Lockstep keep-alive runs on robot time (SIP cycles stepped), not host time, so that the
        # bytes sent, and hence a run, do not depend on how fast the host answers.
        self._vnow = 0.0
        self.attempts = 0
        self.misses = 0
        self.stale_closes = 0
        self.sync_step = 0
        self.steps_outstanding = 0
        self.resteps = 0  # SIM_STEPs re-sent after a lost SIP (lockstep)
        self._restep_at = 0.0
        self.last_sip: float | None = None
        self.commands_sent = 0
        self._out = bytearray()
        self._events: deque[Event] = deque()
        self._deadline = 0.0  # meaning depends on state
        self._aux = 0.0
        self._opened = False
        self._open_time = 0.0
        self._last_send = 0.0
        self._held: dict[int, int] = {}
        self._held_sent: dict[int, float] = {}
        self._baud_phase = ""
        self._baud_old = 0
        self._baud_new = 0
        self._step_sent = 0.0

    # ---- caller interface --------------------------------------------------------------------

    def start(self, now: float) -> None:
        """Begin the handshake (serial: WMS2 + drain first)."""
        if self.state != "idle":
            return
        if self.opt.serial:
            self._out += WMS2
            self._last_send = now
            self._enter("drain", now + self.t.start_drain_s)
        else:
            self._enter("pause", now)  # first SYNC0 on the next poll

    def receive_data(self, data: bytes, now: float) -> None:
        for body in self.reader.feed(data):
            self._on_packet(body, now)

    def next_event(self) -> Event | None:
        return self._events.popleft() if self._events else None

    def data_to_send(self) -> bytes:
        out = bytes(self._out)
        self._out.clear()
        return out

    @property
    def connected(self) -> bool:
        return self.state == "connected"

    @property
    def closed(self) -> bool:
        return self.state in ("closed", "failed")

    def poll(self, now: float) -> None:
        """Run timers: handshake timeouts and retries, keep-alive, link-loss detection, close."""
        st = self.state
        if st == "drain" and now >= self._deadline:
            self._send_sync(now, restart=True)
        elif st == "pause" and now >= self._deadline:
            self._send_sync(now, restart=False)
        elif st == "sync" and now >= self._deadline:
            self._on_miss(now)
        elif st == "stale" and now >= self._deadline:
            self._enter("pause", now + self.t.sync_step_pause_s)
            self.sync_step = 0
        elif st == "pre_open" and now >= self._deadline:
            self._send_open(now)
        elif st == "config":
            if now - self._open_time >= self.t.config_wait_s:
                self._after_config(now)
            elif now - self._aux >= self.t.config_retry_s:
                self._cmd(CONFIG, 1, now)
                self._aux = now
        elif st == "baud":
            self._poll_baud(now)
        elif st == "lockstep":
            if now >= self._deadline:
                # No answer: say "real time" too, so a server whose ack was lost does not stay
                # frozen waiting for SIM_STEPs we will never send.
                self._cmd(SIM_LOCKSTEP, 0, now)
                self._connected(now)
            elif now - self._aux >= self.t.config_retry_s:
                self._cmd(SIM_LOCKSTEP, 1, now)  # the request or its ack may have been lost
                self._aux = now
        elif st == "connected":
            self._poll_connected(now)
        elif st == "closing" and now >= self._deadline:
            self._cmd(CLOSE, 1, now)
            self._finish("closed", now)

    def close(self, now: float, reason: str = "closed by client") -> None:
        """Clean disconnect: VEL 0 + RVEL 0, ENABLE 0, then CLOSE 1 after close_gap_s."""
        if self.state in ("closed", "failed", "closing"):
            return
        self._close_reason = reason
        self._held.clear()
        if self._opened:
            self._cmd(VEL, 0, now)
            self._cmd(RVEL, 0, now)
            self._cmd(ENABLE, 0, now)
            self._enter("closing", now + self.t.close_gap_s)
        elif self.identity is not None:
            # Synced but not open (e.g. unknown subclass): CLOSE like ARIA, harmless in wait mode.
            self._cmd(CLOSE, 1, now)
            self._finish("closed", now)
        else:
            self._finish("closed", now)

    # commands (only while connected; the runtime refuses them otherwise)

    def send(self, cmd: int, arg: int | str | bytes | None, now: float) -> None:
        """A one-shot command."""
        self._cmd(cmd, arg, now)

    def hold(self, cmd: int, value: int, now: float, force: bool = False) -> None:
        """A held velocity (VEL, RVEL or VEL2): sent now if changed, then re-sent every refresh_s."""
        if cmd == VEL2:
            self._release(VEL, RVEL)
        elif cmd in (VEL, RVEL):
            self._release(VEL2)
        if force or self._held.get(cmd) != value:
            self._cmd(cmd, value, now)
            self._held_sent[cmd] = self._keepalive_clock(now)
        self._held[cmd] = value

    def release(self, *cmds: int) -> None:
        """Stop re-sending these held commands (e.g. after a HEAD or MOVE takes over)."""
        self._release(*cmds)

    def held(self) -> dict[int, int]:
        return dict(self._held)

    def step(self, now: float, n: int = 1) -> None:
        """Lockstep: ask for n more SIP cycles (held commands due in robot time go first)."""
        self._keepalive(self._vnow)
        self._cmd(SIM_STEP, n, now)
        self._vnow += n * self._cycle_s()
        if self.steps_outstanding <= 0:
            self._step_sent = now
            self._restep_at = now
        self.steps_outstanding += n

    # ---- internals ---------------------------------------------------------------------------

    def _enter(self, state: str, deadline: float) -> None:
        self.state = state
        self._deadline = deadline

    def _keepalive_clock(self, now: float) -> float:
        return self._vnow if self.lockstep else now

    def _cycle_s(self) -> float:
        cyc = getattr(self.config, "sip_cycle", 0) if self.config is not None else 0
        return cyc / 1000.0 if cyc else 0.1

    def _keepalive(self, t: float) -> None:
        """Re-send held velocities at least every refresh_s; PULSE when nothing else went out."""
        for cmd, value in self._held.items():
            if t - self._held_sent.get(cmd, 0.0) >= self.t.refresh_s:
                self._cmd(cmd, value, t)
                self._held_sent[cmd] = t
        if t - self._last_send >= self.t.refresh_s:
            self._cmd(PULSE, None, t)

    def _cmd(self, cmd: int, arg: int | str | bytes | None, now: float) -> None:
        self._out += encode_command(cmd, arg)
        self._last_send = self._keepalive_clock(now)
        self.commands_sent += 1

    def _release(self, *cmds: int) -> None:
        for c in cmds:
            self._held.pop(c, None)
            self._held_sent.pop(c, None)

    def _finish(self, state: str, now: float) -> None:  # noqa: ARG002
        self.state = state
        if state == "closed":
            self._events.append(Closed(getattr(self, "_close_reason", "closed")))

    def _fail(self, reason: str, now: float) -> None:
        self.state = "failed"
        self._events.append(HandshakeFailed(reason))

    def _send_sync(self, now: float, restart: bool) -> None:
        if restart:
            self.sync_step = 0
        if self.attempts >= MAX_SYNC_ATTEMPTS:
            self._fail(
                f"handshake did not complete after {self.attempts} SYNC attempts "
                f"({self.misses} unanswered, {self.stale_closes} stale-session CLOSEs)", now)
            return
        self.attempts += 1
        if self.sync_step == 0 and self.misses >= 4:
            self._cmd(OPEN, 1, now)  # ARIA: dislodge a server that is synced but not open
        self._cmd(self.sync_step, None, now)  # SYNCn goes out bare
        self._enter("sync", now + self.t.sync_reply_timeout_s)

    def _on_miss(self, now: float) -> None:
        self.misses += 1
        if (self.misses > 5 and self.misses >= self.attempts) or self.misses > 10:
            what = f"at {self.baud} baud " if self.opt.serial else ""
            self._fail(
                f"no robot responding {what}(no SYNC reply after {self.misses} tries; "
                f"wrong baud, wrong port, or not an ARCOS robot)", now)
            return
        if self.opt.serial and self.misses == 2 and self.misses == self.attempts:
            self._events.append(SendAtBauds(encode_command(CLOSE, 1), SWEEP_BAUDS, self.baud or 9600))
        self.sync_step = 0
        self._enter("pause", now + self.t.sync_step_pause_s)

    def _on_packet(self, body: bytes, now: float) -> None:
        ptype = body[0]
        st = self.state
        if st == "sync":
            if ptype == self.sync_step:
                if ptype == SYNC2:
                    self.identity = parse_sync2(body)
                    self._events.append(Identified(*self.identity))
                    self._enter("pre_open", now + self.t.open_delay_s)
                else:
                    self.sync_step += 1
                    self._enter("pause", now + self.t.sync_step_pause_s)
            elif is_sip(ptype):
                # A server still open from an earlier client (spec 2.7): CLOSE, drain, restart.
                self.stale_closes += 1
                self._cmd(CLOSE, 1, now)
                self._enter("stale", now + self.t.stale_drain_s)
            elif ptype in T_RESET:
                self._enter("stale", now + self.t.stale_drain_s)
            else:
                self.sync_step = 0
                self._enter("pause", now + self.t.sync_step_pause_s)
            return
        if st == "stale":
            if is_sip(ptype):
                self.stale_closes += 1
                self._cmd(CLOSE, 1, now)
            return
        if st in ("idle", "drain", "pause", "pre_open", "closed", "failed"):
            return  # not ours to interpret (drain windows, leftovers of an old session)
        if ptype in T_RESET and st not in ("closing",):
            self.state = "lost"
            self._events.append(LinkLost(f"robot reported a microcontroller reset (packet 0x{ptype:02X})"))
            return
        if st == "config" and ptype == T_CONFIG:
            from .packets import ConfigPacket

            try:
                self.config = ConfigPacket.decode(body)
            except Exception:  # a malformed CONFIG is treated like none (ARIA falls back to params)
                self.config = None
            self._after_config(now)
            return
        if st == "baud" and self._baud_phase == "check":
            self._baud_done(now, ok=True)
        if st == "lockstep" and ptype == T_LOCKSTEP_ACK:
            self.lockstep = len(body) > 1 and body[1] == 1
            if self.lockstep:
                self._vnow = 0.0
                self._last_send = 0.0
                self._held_sent = dict.fromkeys(self._held_sent, 0.0)
            self._connected(now)
            return
        if is_sip(ptype):
            self.last_sip = now
            if self.steps_outstanding > 0:
                self.steps_outstanding -= 1
                self._step_sent = now
                self._restep_at = now
        if ptype == T_CONFIG and st != "config":
            return  # a late duplicate reply to a re-sent CONFIG request
        self._events.append(PacketReceived(ptype, body, now))

    def _send_open(self, now: float) -> None:
        self._cmd(OPEN, 1, now)
        self._opened = True
        if self.opt.request_io:
            self._cmd(IOREQUEST, 2, now)
        self._cmd(CONFIG, 1, now)
        self._open_time = self._aux = now
        self.state = "config"

    def _after_config(self, now: float) -> None:
        cfg = self.config
        new = self.opt.switch_to_baud
        auto_baud = getattr(cfg, "auto_baud", 0) if cfg is not None else 0
        if (self.opt.serial and cfg is not None and auto_baud == 2 and new in BAUD_INDEX
                and self.baud is not None and new > self.baud):
            self._baud_old, self._baud_new = self.baud, new
            self._cmd(HOSTBAUD, BAUD_INDEX[new], now)
            self._baud_phase = "set"
            self._enter("baud", now + self.t.baud_settle_s)
            return
        self._finish_setup(now)

    def _poll_baud(self, now: float) -> None:
        if now < self._deadline:
            return
        if self._baud_phase == "set":
            self._events.append(SetBaud(self._baud_new))
            self.baud = self._baud_new
            self._baud_phase = "pulse"
            self._deadline = now + self.t.baud_settle_s
        elif self._baud_phase == "pulse":
            self._cmd(PULSE, None, now)
            self._baud_phase = "check"
            self._aux = now
            self._deadline = now + self.t.baud_step_s
        elif self._baud_phase == "check":
            if now - self._aux >= self.t.baud_check_s:
                self._baud_done(now, ok=False)
            else:
                self._cmd(PULSE, None, now)
                self._deadline = now + self.t.baud_step_s

    def _baud_done(self, now: float, ok: bool) -> None:
        self._baud_phase = ""
        if not ok:
            self._events.append(SetBaud(self._baud_old))
            self.baud = self._baud_old
        self._finish_setup(now)

    def _finish_setup(self, now: float) -> None:
        if self.opt.enable_motors:
            self._cmd(ENABLE, 1, now)
        if self.opt.request_encoder:
            self._cmd(ENCODER, 2, now)
        if self.opt.sim_stat:
            self._cmd(SIM_STAT, 2, now)  # always with the int (spec 3: a bare SIM_STAT means stop)
        if self.opt.lockstep:
            self._cmd(SIM_LOCKSTEP, 1, now)
            self._aux = now
            self._enter("lockstep", now + self.t.lockstep_wait_s)
            return
        self._connected(now)

    def _connected(self, now: float) -> None:
        self.state = "connected"
        self.last_sip = now
        name, cls, sub = self.identity or ("", "", "")
        self._events.append(Connected(name, cls, sub, self.config, self.lockstep, self.baud))

    def _poll_connected(self, now: float) -> None:
        if self.lockstep:
            if self.steps_outstanding > 0 and now - self._step_sent > self.t.sip_timeout_s:
                self.state = "lost"
                self._events.append(LinkLost(f"no SIP within {self.t.sip_timeout_s:g} s of SIM_STEP"))
                return
            if (self.steps_outstanding > 0 and self.t.lockstep_restep_s
                    and now - self._restep_at >= self.t.lockstep_restep_s):
                self._cmd(SIM_STEP, 1, now)
                self._restep_at = now
                self.resteps += 1
            return  # keep-alive happens in step(), on robot time
        if self.last_sip is not None and now - self.last_sip > self.t.sip_timeout_s:
            self.state = "lost"
            self._events.append(LinkLost(f"no SIP for {now - self.last_sip:.2f} s"))
            return
        self._keepalive(now)
