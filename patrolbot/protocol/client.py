"""ARCOS client session, sans-IO (h11 style): bytes and the caller's clock in, events and bytes out.

The caller feeds received bytes with `receive_data(data, now)`, calls `poll(now)` regularly
(every 10-20 ms), sends what `data_to_send()` returns and handles `next_event()`. Runtime rule:
write `data_to_send()` before acting on events, so a `SetBaud` applies after the bytes before it.
Timings and retries follow ARIA's connect algorithm (arcos-protocol.md 2.3-2.7).

The session is a state machine over `ClientState`. Each state has one packet handler and at most
one timeout (`_timeout_at`) and one re-send timer (`_resend_at`); the two fields mean the same in
every state ("when this state times out", "when this state re-sends its request"):

================  ==============================  ================================  ======================
state             waits for                       timeout ->                         re-sends
================  ==============================  ================================  ======================
IDLE              `start()`                       --                                 --
DRAIN             serial: 200 ms after WMS2       SYNC0 -> SYNC                      --
PAUSE             the pause between SYNC steps    SYNCn -> SYNC                      --
SYNC              the SYNCn reply                 a miss -> PAUSE, or FAILED         --
STALE             200 ms after CLOSE to a server  PAUSE (restart at SYNC0)           --
                  that was still open
PRE_OPEN          one cycle after the SYNC2 reply OPEN 1, CONFIG 1 -> CONFIG          --
CONFIG            the CONFIG packet               setup without it                   CONFIG 1 (200 ms)
BAUD_SET          the HOSTBAUD to leave           SetBaud -> BAUD_PULSE              --
BAUD_PULSE        the new baud to settle          PULSE -> BAUD_CHECK                --
BAUD_CHECK        any packet at the new baud      back to the old baud, setup        PULSE (100 ms)
LOCKSTEP          the LockstepAck                 SIM_LOCKSTEP 0, real time          SIM_LOCKSTEP 1 (200 ms)
CONNECTED         SIPs; commands                  (no SIP: LOST)                     keep-alive / re-step
CLOSING           ENABLE 0 ... CLOSE gap          CLOSE 1 -> CLOSED                  --
LOST, CLOSED,     nothing (terminal)              --                                 --
FAILED
================  ==============================  ================================  ======================

Calls that need a state raise `LocalProtocolError` in any other (h11's rule): `start()` only in
IDLE; `send`, `hold`, `release` and `step` only in CONNECTED (`step` only in lockstep).
`receive_data`, `poll`, `next_event`, `data_to_send`, `held` and `close` work in every state:
bytes can arrive at any time, and the safe-stop path must never raise.

Lockstep (docs/architecture.md): `step(now, n)` asks for the cycles up to an absolute cycle number;
the packets of each cycle are held until its `StepAck` and then handed out together, exactly once.
A cycle that has not arrived after `lockstep_restep_s` is asked for again with the same number,
which the emulator answers by re-sending that cycle, never by running another one.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

from .commands import HOSTBAUD_RATES, MAX_STEP_CYCLES, Cmd, encode_command, sim_step_body
from .errors import LocalProtocolError, ProtocolError
from .framing import PacketReader, encode_packet
from .packets import RESET_TYPES, ConfigPacket, LockstepAck, PacketType, StepAck, is_sip

__all__ = [
    "BAUD_INDEX", "MAX_SYNC_ATTEMPTS", "SWEEP_BAUDS", "WMS2", "ClientSession", "ClientState", "Closed",
    "Connected", "Event", "HandshakeFailed", "Identified", "LinkLost", "PacketReceived", "SendAtBauds",
    "SessionOptions", "SessionTiming", "SetBaud", "is_sip", "parse_sync2",
]

WMS2 = b"WMS2\r"  # ARIA writes this radio-modem string before SYNC0 on serial links (spec 1.5)
BAUD_INDEX = {baud: i for i, baud in enumerate(HOSTBAUD_RATES)}
SWEEP_BAUDS = (9600, 38400, 115200, 19200, 57600)  # ARIA's CLOSE sweep on the 2nd miss (spec 2.3)
MAX_SYNC_ATTEMPTS = 50
NEVER = float("inf")
# The packets a lockstep cycle carries before its StepAck (docs/architecture.md).
_CYCLE_EXTRAS = frozenset({PacketType.ENCODER, PacketType.SIMSTAT, PacketType.SIM_TRUTH})
_MAX_CYCLE_PACKETS = 8  # a cycle is a SIP and at most two companions; more is not a cycle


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
    # Lockstep: the cycle asked for has not arrived this long after SIM_STEP: ask for it again
    # (the same cycle number, so the emulator re-sends it instead of running another). 0 = never.
    lockstep_restep_s: float = 0.1


@dataclass(frozen=True)
class SessionOptions:
    serial: bool = False
    baud: int = 9600  # current local baud (serial)
    switch_to_baud: int = 0  # params.client.switch_to_baud; 0 = never switch
    request_io: bool = False
    request_encoder: bool = True
    sim_stat: bool = False
    sim_truth: bool = False  # ask for the SimTruth extension packet (SIM_TRUTH 1; emulators only)
    lockstep: bool = False
    enable_motors: bool = True


class ClientState(StrEnum):
    """The session's states (see the module docstring for what each waits for)."""

    IDLE = "idle"
    DRAIN = "drain"
    PAUSE = "pause"
    SYNC = "sync"
    STALE = "stale"
    PRE_OPEN = "pre_open"
    CONFIG = "config"
    BAUD_SET = "baud_set"
    BAUD_PULSE = "baud_pulse"
    BAUD_CHECK = "baud_check"
    LOCKSTEP = "lockstep"
    CONNECTED = "connected"
    LOST = "lost"
    CLOSING = "closing"
    CLOSED = "closed"
    FAILED = "failed"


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
    config: ConfigPacket | None  # None when the robot sent no (or no readable) CONFIG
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
    """The handshake gave up. `bytes_received` 0 means the server sent nothing at all (over TCP: a
    connection accepted but not served, e.g. a server busy with another client); `stale_closes`
    counts the CLOSEs sent to a server that kept sending another session's SIPs."""

    reason: str
    bytes_received: int = 0
    stale_closes: int = 0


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


_S = ClientState


class ClientSession:
    """The ARCOS client state machine: handshake, keep-alive, held commands, lockstep, close."""

    def __init__(self, options: SessionOptions | None = None, timing: SessionTiming | None = None):
        self.opt = options or SessionOptions()
        self.t = timing or SessionTiming()
        self.reader = PacketReader()
        self.state = _S.IDLE
        self.baud = self.opt.baud if self.opt.serial else None
        self.identity: tuple[str, str, str] | None = None
        self.config: ConfigPacket | None = None
        self.lockstep = False
        self.attempts = 0  # SYNC packets sent
        self.misses = 0  # SYNC packets left unanswered
        self.stale_closes = 0  # CLOSEs sent to a server that was still open (spec 2.7)
        self.sync_step = 0  # the SYNC number sent next / answered next
        self.last_sip: float | None = None
        self.commands_sent = 0
        self._out = bytearray()
        self._events: deque[Event] = deque()
        self._timeout_at = NEVER  # when the current state times out
        self._resend_at = NEVER  # when the current state re-sends its request
        self._opened = False  # OPEN was sent: closing must stop and disable first
        self._close_reason = "closed"
        self._last_send = 0.0  # keep-alive clock of the last command (robot time in lockstep)
        self._held: dict[int, int] = {}
        self._held_sent: dict[int, float] = {}
        self._baud_from = 0  # the baud switch in progress: from, to
        self._baud_to = 0
        # Lockstep. Keep-alive runs on robot time (SIP cycles stepped), not host time, so that the
        # bytes sent, and hence a run, do not depend on how fast the host answers.
        self._vnow = 0.0
        self.cycle_requested = 0  # the last cycle number sent in a SIM_STEP
        self.cycle_received = 0  # the last cycle whose packets and StepAck arrived
        self.resteps = 0  # SIM_STEPs re-sent because the cycle asked for did not arrive in time
        self.duplicate_cycles = 0  # cycles that came twice (a re-step crossed them): dropped
        self.dropped_cycles = 0  # cycle packets whose SIP or StepAck was lost: dropped, re-stepped
        self._cycle_buf: list[tuple[int, bytes, float]] = []  # this cycle's packets, until its StepAck
        self._step_progress_at = 0.0  # when the last cycle arrived (or a step began)
        self._restep_at = 0.0  # when SIM_STEP was last (re)sent

    # ---- caller interface --------------------------------------------------------------------

    def start(self, now: float) -> None:
        """Begin the handshake (serial: WMS2 + drain first). Only in IDLE."""
        self._require("start()", _S.IDLE)
        if self.opt.serial:
            self._out += WMS2
            self._last_send = now
            self._enter(_S.DRAIN, timeout_at=now + self.t.start_drain_s)
        else:
            self._enter(_S.PAUSE, timeout_at=now)  # first SYNC0 on the next poll

    def receive_data(self, data: bytes, now: float) -> None:
        """Bytes from the robot, in any chunking and in any state."""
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
        return self.state is _S.CONNECTED

    @property
    def closed(self) -> bool:
        return self.state in (_S.CLOSED, _S.FAILED)

    @property
    def steps_outstanding(self) -> int:
        """Lockstep cycles asked for that have not arrived yet."""
        return self.cycle_requested - self.cycle_received

    def next_timer(self) -> float:
        """The earliest time at which `poll()` has work to do (`float("inf")`: none until more bytes
        arrive or the caller acts). An event loop may sleep until then; polling earlier is harmless."""
        if self.state is _S.CONNECTED:
            t = self.t
            if self.lockstep:
                if self.steps_outstanding <= 0:
                    return NEVER
                due = self._step_progress_at + t.sip_timeout_s
                if t.lockstep_restep_s:
                    due = min(due, self._restep_at + t.lockstep_restep_s)
                return due
            due = NEVER if self.last_sip is None else self.last_sip + t.sip_timeout_s
            refresh = t.refresh_s
            for cmd in self._held:
                due = min(due, self._held_sent.get(cmd, 0.0) + refresh)
            return min(due, self._last_send + refresh)
        return min(self._timeout_at, self._resend_at)

    def poll(self, now: float) -> None:
        """Run timers: handshake timeouts and retries, keep-alive, link-loss detection, close."""
        if self.state is _S.CONNECTED:
            self._poll_connected(now)
            return
        if now >= self._timeout_at:
            _ON_TIMEOUT[self.state](self, now)
        elif now >= self._resend_at:
            _ON_RESEND[self.state](self, now)

    def close(self, now: float, reason: str = "closed by client") -> None:
        """Clean disconnect: VEL 0 + RVEL 0, ENABLE 0, then CLOSE 1 after close_gap_s (in lockstep
        at once: the robot's clock does not run between steps, so the gap would be none for it).

        Any state; a no-op once closing, closed or failed."""
        if self.state in (_S.CLOSED, _S.FAILED, _S.CLOSING):
            return
        self._close_reason = reason
        self._held.clear()
        self._cycle_buf.clear()
        if self._opened:
            self._cmd(Cmd.VEL, 0, now)
            self._cmd(Cmd.RVEL, 0, now)
            self._cmd(Cmd.ENABLE, 0, now)
            # In lockstep the robot's clock stands still between steps: a wall-clock gap before
            # CLOSE would be no time at all for the robot, so CLOSE is due at once.
            gap = 0.0 if self.lockstep and self.state is _S.CONNECTED else self.t.close_gap_s
            self._enter(_S.CLOSING, timeout_at=now + gap)
        elif self.identity is not None:
            # Synced but not open (e.g. unknown subclass): CLOSE like ARIA, harmless in wait mode.
            self._cmd(Cmd.CLOSE, 1, now)
            self._finish_closed()
        else:
            self._finish_closed()

    # commands: only while connected

    def send(self, cmd: int, arg: int | str | bytes | None, now: float) -> None:
        """A one-shot command."""
        self._require("send()", _S.CONNECTED)
        self._cmd(cmd, arg, now)

    def hold(self, cmd: int, value: int, now: float, force: bool = False) -> None:
        """A held velocity (VEL, RVEL or VEL2): sent now if changed, then re-sent every refresh_s."""
        self._require("hold()", _S.CONNECTED)
        if cmd == Cmd.VEL2:
            self._release(Cmd.VEL, Cmd.RVEL)
        elif cmd in (Cmd.VEL, Cmd.RVEL):
            self._release(Cmd.VEL2)
        if force or self._held.get(cmd) != value:
            self._cmd(cmd, value, now)
            self._held_sent[cmd] = self._keepalive_clock(now)
        self._held[cmd] = value

    def release(self, *cmds: int) -> None:
        """Stop re-sending these held commands (e.g. after a HEAD or MOVE takes over)."""
        self._require("release()", _S.CONNECTED)
        self._release(*cmds)

    def held(self) -> dict[int, int]:
        return dict(self._held)

    def step(self, now: float, n: int = 1) -> None:
        """Lockstep: ask for n more SIP cycles (held commands due in robot time go first)."""
        self._require("step()", _S.CONNECTED)
        if not self.lockstep:
            raise LocalProtocolError(
                f"step() in state {self.state.name} in real time (lockstep was not granted)")
        if not 1 <= n <= MAX_STEP_CYCLES:
            raise ValueError(f"step(): n must be 1..{MAX_STEP_CYCLES}, got {n}")
        if self.steps_outstanding + n > MAX_STEP_CYCLES:
            raise LocalProtocolError(
                f"step({n}) with {self.steps_outstanding} cycles outstanding: at most "
                f"{MAX_STEP_CYCLES} may be outstanding")
        self._keepalive(self._vnow)
        if self.steps_outstanding <= 0:
            self._step_progress_at = now
            self._restep_at = now
        self.cycle_requested += n
        self._out += encode_packet(sim_step_body(self.cycle_requested))
        self._last_send = self._vnow
        self.commands_sent += 1
        self._vnow += n * self._cycle_s()

    # ---- internals ---------------------------------------------------------------------------

    def _require(self, call: str, *states: ClientState) -> None:
        if self.state not in states:
            allowed = " or ".join(s.name for s in states)
            raise LocalProtocolError(f"{call} in state {self.state.name} (allowed in {allowed} only)")

    def _enter(self, state: ClientState, timeout_at: float = NEVER, resend_at: float = NEVER) -> None:
        self.state = state
        self._timeout_at = timeout_at
        self._resend_at = resend_at

    def _keepalive_clock(self, now: float) -> float:
        return self._vnow if self.lockstep else now

    def _cycle_s(self) -> float:
        cyc = self.config.sip_cycle if self.config is not None else 0
        return cyc / 1000.0 if cyc else 0.1

    def _keepalive(self, t: float) -> None:
        """Re-send held velocities at least every refresh_s; PULSE when nothing else went out."""
        for cmd, value in self._held.items():
            if t - self._held_sent.get(cmd, 0.0) >= self.t.refresh_s:
                self._cmd(cmd, value, t)
                self._held_sent[cmd] = t
        if t - self._last_send >= self.t.refresh_s:
            self._cmd(Cmd.PULSE, None, t)

    def _cmd(self, cmd: int, arg: int | str | bytes | None, now: float) -> None:
        self._out += encode_command(cmd, arg)
        self._last_send = self._keepalive_clock(now)
        self.commands_sent += 1

    def _release(self, *cmds: int) -> None:
        for c in cmds:
            self._held.pop(c, None)
            self._held_sent.pop(c, None)

    def _finish_closed(self) -> None:
        self._enter(_S.CLOSED)
        self._events.append(Closed(self._close_reason))

    def _fail(self, reason: str) -> None:
        self._enter(_S.FAILED)
        self._events.append(HandshakeFailed(reason, self.reader.bytes_in, self.stale_closes))

    def _lose(self, reason: str) -> None:
        self._enter(_S.LOST)
        self._cycle_buf.clear()
        self._events.append(LinkLost(reason))

    # ---- handshake ---------------------------------------------------------------------------

    def _send_sync(self, now: float) -> None:
        if self.attempts >= MAX_SYNC_ATTEMPTS:
            busy = ("; the robot kept sending the SIPs of a session that is not ours: it is in use "
                    "by another client" if self.stale_closes >= 2 else "")
            self._fail(
                f"handshake did not complete after {self.attempts} SYNC attempts "
                f"({self.misses} unanswered, {self.stale_closes} stale-session CLOSEs){busy}")
            return
        self.attempts += 1
        if self.sync_step == 0 and self.misses >= 4:
            self._cmd(Cmd.OPEN, 1, now)  # ARIA: dislodge a server that is synced but not open
        self._cmd(self.sync_step, None, now)  # SYNCn goes out bare
        self._enter(_S.SYNC, timeout_at=now + self.t.sync_reply_timeout_s)

    def _restart_sync(self, now: float) -> None:
        """Back to SYNC0 after the pause between connect steps."""
        self.sync_step = 0
        self._enter(_S.PAUSE, timeout_at=now + self.t.sync_step_pause_s)

    def _timeout_drain(self, now: float) -> None:
        self.sync_step = 0
        self._send_sync(now)

    def _timeout_pause(self, now: float) -> None:
        self._send_sync(now)

    def _timeout_sync(self, now: float) -> None:
        self.misses += 1
        if (self.misses > 5 and self.misses >= self.attempts) or self.misses > 10:
            what = f"at {self.baud} baud " if self.opt.serial else ""
            heard = "" if self.reader.bytes_in else ", not a single byte back"
            self._fail(
                f"no robot responding {what}(no SYNC reply after {self.misses} tries{heard}; "
                f"wrong baud, wrong port, or not an ARCOS robot)")
            return
        if self.opt.serial and self.misses == 2 and self.misses == self.attempts:
            self._events.append(SendAtBauds(encode_command(Cmd.CLOSE, 1), SWEEP_BAUDS, self.baud or 9600))
        self._restart_sync(now)

    def _timeout_stale(self, now: float) -> None:
        self._restart_sync(now)

    def _timeout_pre_open(self, now: float) -> None:
        self._cmd(Cmd.OPEN, 1, now)
        self._opened = True
        if self.opt.request_io:
            self._cmd(Cmd.IOREQUEST, 2, now)
        self._cmd(Cmd.CONFIG, 1, now)
        self._enter(_S.CONFIG, timeout_at=now + self.t.config_wait_s, resend_at=now + self.t.config_retry_s)

    def _timeout_config(self, now: float) -> None:
        self._after_config(now)  # no CONFIG: ARIA carries on with its parameter file

    def _resend_config(self, now: float) -> None:
        self._cmd(Cmd.CONFIG, 1, now)  # the request or its answer may have been lost
        self._resend_at = now + self.t.config_retry_s

    def _after_config(self, now: float) -> None:
        cfg = self.config
        new = self.opt.switch_to_baud
        if (self.opt.serial and cfg is not None and cfg.auto_baud == 2 and new in BAUD_INDEX
                and self.baud is not None and new > self.baud):
            self._baud_from, self._baud_to = self.baud, new
            self._cmd(Cmd.HOSTBAUD, BAUD_INDEX[new], now)
            self._enter(_S.BAUD_SET, timeout_at=now + self.t.baud_settle_s)
            return
        self._finish_setup(now)

    def _timeout_baud_set(self, now: float) -> None:
        self._events.append(SetBaud(self._baud_to))
        self.baud = self._baud_to
        self._enter(_S.BAUD_PULSE, timeout_at=now + self.t.baud_settle_s)

    def _timeout_baud_pulse(self, now: float) -> None:
        self._cmd(Cmd.PULSE, None, now)
        self._enter(_S.BAUD_CHECK, timeout_at=now + self.t.baud_check_s, resend_at=now + self.t.baud_step_s)

    def _timeout_baud_check(self, now: float) -> None:
        self._events.append(SetBaud(self._baud_from))  # nothing came back: the robot kept the old baud
        self.baud = self._baud_from
        self._finish_setup(now)

    def _resend_baud_check(self, now: float) -> None:
        self._cmd(Cmd.PULSE, None, now)
        self._resend_at = now + self.t.baud_step_s

    def _finish_setup(self, now: float) -> None:
        if self.opt.enable_motors:
            self._cmd(Cmd.ENABLE, 1, now)
        if self.opt.request_encoder:
            self._cmd(Cmd.ENCODER, 2, now)
        if self.opt.sim_stat:
            self._cmd(Cmd.SIM_STAT, 2, now)  # always with the int (spec 3: a bare SIM_STAT means stop)
        if self.opt.sim_truth:
            self._cmd(Cmd.SIM_TRUTH, 1, now)
        if self.opt.lockstep:
            self._cmd(Cmd.SIM_LOCKSTEP, 1, now)
            self._enter(_S.LOCKSTEP, timeout_at=now + self.t.lockstep_wait_s,
                        resend_at=now + self.t.config_retry_s)
            return
        self._connected(now)

    def _timeout_lockstep(self, now: float) -> None:
        # No answer: say "real time" too, so a server whose ack was lost does not stay frozen
        # waiting for SIM_STEPs we will never send.
        self._cmd(Cmd.SIM_LOCKSTEP, 0, now)
        self._connected(now)

    def _resend_lockstep(self, now: float) -> None:
        self._cmd(Cmd.SIM_LOCKSTEP, 1, now)  # the request or its ack may have been lost
        self._resend_at = now + self.t.config_retry_s

    def _timeout_closing(self, now: float) -> None:
        self._cmd(Cmd.CLOSE, 1, now)
        self._finish_closed()

    def _connected(self, now: float) -> None:
        self._enter(_S.CONNECTED)
        self.last_sip = now
        name, cls, sub = self.identity or ("", "", "")
        self._events.append(Connected(name, cls, sub, self.config, self.lockstep, self.baud))

    # ---- connected ---------------------------------------------------------------------------

    def _poll_connected(self, now: float) -> None:
        if self.lockstep:
            if self.steps_outstanding > 0 and now - self._step_progress_at > self.t.sip_timeout_s:
                self._lose(f"no SIP within {self.t.sip_timeout_s:g} s of SIM_STEP")
                return
            if (self.steps_outstanding > 0 and self.t.lockstep_restep_s
                    and now - self._restep_at >= self.t.lockstep_restep_s):
                # The same cycle number again: idempotent, the emulator re-sends a cycle it ran.
                self._out += encode_packet(sim_step_body(self.cycle_requested))
                self.commands_sent += 1
                self._restep_at = now
                self.resteps += 1
            return  # keep-alive happens in step(), on robot time
        if self.last_sip is not None and now - self.last_sip > self.t.sip_timeout_s:
            self._lose(f"no SIP for {now - self.last_sip:.2f} s")
            return
        self._keepalive(now)

    # ---- packets -----------------------------------------------------------------------------

    def _on_packet(self, body: bytes, now: float) -> None:
        handler = _ON_PACKET.get(self.state)
        if handler is not None:
            handler(self, body[0], body, now)
        # other states: not ours to interpret (drain windows, leftovers of an old session)

    def _forward(self, ptype: int, body: bytes, now: float) -> None:
        """Hand a packet received after OPEN to the caller."""
        if is_sip(ptype):
            self.last_sip = now
        if ptype == PacketType.CONFIG:
            return  # a late duplicate reply to a re-sent CONFIG request
        self._events.append(PacketReceived(ptype, body, now))

    def _check_reset(self, ptype: int) -> bool:
        if ptype in RESET_TYPES:
            self._lose(f"robot reported a microcontroller reset (packet 0x{ptype:02X})")
            return True
        return False

    def _packet_sync(self, ptype: int, body: bytes, now: float) -> None:
        if ptype == self.sync_step:
            if ptype == PacketType.SYNC2:
                self.identity = parse_sync2(body)
                self._events.append(Identified(*self.identity))
                self._enter(_S.PRE_OPEN, timeout_at=now + self.t.open_delay_s)
            else:
                self.sync_step += 1
                self._enter(_S.PAUSE, timeout_at=now + self.t.sync_step_pause_s)
        elif is_sip(ptype):
            # A server still open from an earlier client (spec 2.7): CLOSE, drain, restart.
            self.stale_closes += 1
            self._cmd(Cmd.CLOSE, 1, now)
            self._enter(_S.STALE, timeout_at=now + self.t.stale_drain_s)
        elif ptype in RESET_TYPES:
            self._enter(_S.STALE, timeout_at=now + self.t.stale_drain_s)
        else:
            self._restart_sync(now)

    def _packet_stale(self, ptype: int, body: bytes, now: float) -> None:
        if is_sip(ptype):
            self.stale_closes += 1
            self._cmd(Cmd.CLOSE, 1, now)

    def _packet_config(self, ptype: int, body: bytes, now: float) -> None:
        if self._check_reset(ptype):
            return
        if ptype != PacketType.CONFIG:
            self._forward(ptype, body, now)
            return
        try:
            self.config = ConfigPacket.decode(body)
        except ProtocolError:  # a malformed CONFIG is treated like none (ARIA falls back to params)
            self.config = None
        self._after_config(now)

    def _packet_setup(self, ptype: int, body: bytes, now: float) -> None:
        """BAUD_SET, BAUD_PULSE: packets are forwarded while the switch runs."""
        if not self._check_reset(ptype):
            self._forward(ptype, body, now)

    def _packet_baud_check(self, ptype: int, body: bytes, now: float) -> None:
        if self._check_reset(ptype):
            return
        self._finish_setup(now)  # anything that decodes at the new baud means it works
        self._forward(ptype, body, now)

    def _packet_lockstep(self, ptype: int, body: bytes, now: float) -> None:
        if self._check_reset(ptype):
            return
        if ptype != PacketType.LOCKSTEP_ACK:
            self._forward(ptype, body, now)
            return
        try:
            ack = LockstepAck.decode(body)
        except ProtocolError:
            return  # unreadable: the request is re-sent, or real time after lockstep_wait_s
        self.lockstep = ack.enabled
        if self.lockstep:
            self._vnow = 0.0
            self._last_send = 0.0
            self._held_sent = dict.fromkeys(self._held_sent, 0.0)
            self.cycle_requested = self.cycle_received = 0
        self._connected(now)

    def _packet_connected(self, ptype: int, body: bytes, now: float) -> None:
        if self._check_reset(ptype):
            return
        if self.lockstep:
            if is_sip(ptype):
                if any(is_sip(p) for p, _, _ in self._cycle_buf):
                    self.dropped_cycles += 1  # the previous cycle's StepAck was lost
                self._cycle_buf = [(ptype, body, now)]
                return
            if ptype in _CYCLE_EXTRAS:
                if len(self._cycle_buf) < _MAX_CYCLE_PACKETS:
                    self._cycle_buf.append((ptype, body, now))
                return
            if ptype == PacketType.STEP_ACK:
                self._on_step_ack(body, now)
                return
        self._forward(ptype, body, now)

    def _on_step_ack(self, body: bytes, now: float) -> None:
        """The end of a lockstep cycle: hand its packets out once, or drop a duplicate."""
        packets, self._cycle_buf = self._cycle_buf, []
        try:
            ack = StepAck.decode(body)
        except ProtocolError:
            self.dropped_cycles += 1
            return
        if ack.cycle <= self.cycle_received:
            self.duplicate_cycles += 1  # already handed out: a re-step crossed the first copy
            return
        if not any(is_sip(p) for p, _, _ in packets):
            self.dropped_cycles += 1  # its SIP was lost: the re-step brings the whole cycle again
            return
        self.cycle_received = ack.cycle
        self.cycle_requested = max(self.cycle_requested, ack.cycle)
        self._step_progress_at = self._restep_at = now
        for ptype, pbody, t in packets:
            self._forward(ptype, pbody, t)

    def _packet_closing(self, ptype: int, body: bytes, now: float) -> None:
        self._forward(ptype, body, now)  # the last SIPs before CLOSE still update the state


_ON_TIMEOUT: dict[ClientState, Callable[[ClientSession, float], None]] = {
    _S.DRAIN: ClientSession._timeout_drain,
    _S.PAUSE: ClientSession._timeout_pause,
    _S.SYNC: ClientSession._timeout_sync,
    _S.STALE: ClientSession._timeout_stale,
    _S.PRE_OPEN: ClientSession._timeout_pre_open,
    _S.CONFIG: ClientSession._timeout_config,
    _S.BAUD_SET: ClientSession._timeout_baud_set,
    _S.BAUD_PULSE: ClientSession._timeout_baud_pulse,
    _S.BAUD_CHECK: ClientSession._timeout_baud_check,
    _S.LOCKSTEP: ClientSession._timeout_lockstep,
    _S.CLOSING: ClientSession._timeout_closing,
}
_ON_RESEND: dict[ClientState, Callable[[ClientSession, float], None]] = {
    _S.CONFIG: ClientSession._resend_config,
    _S.BAUD_CHECK: ClientSession._resend_baud_check,
    _S.LOCKSTEP: ClientSession._resend_lockstep,
}
_ON_PACKET: dict[ClientState, Callable[[ClientSession, int, bytes, float], None]] = {
    _S.SYNC: ClientSession._packet_sync,
    _S.STALE: ClientSession._packet_stale,
    _S.CONFIG: ClientSession._packet_config,
    _S.BAUD_SET: ClientSession._packet_setup,
    _S.BAUD_PULSE: ClientSession._packet_setup,
    _S.BAUD_CHECK: ClientSession._packet_baud_check,
    _S.LOCKSTEP: ClientSession._packet_lockstep,
    _S.CONNECTED: ClientSession._packet_connected,
    _S.CLOSING: ClientSession._packet_closing,
}
