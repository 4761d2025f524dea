"""One emulated robot: an ARCOS ServerSession + the Firmware + the robot's virtual clock. No I/O.

The endpoint (listeners.py) passes received bytes to `feed(data, real_now)` and calls
`poll(real_now)` whenever `next_deadline()` comes due; both return nothing/bytes to write.

Sessions and state: a client connection is one session. CLOSE (or a disconnect) ends it; the
next client gets a fresh ServerSession, but the Firmware (pose, odometry, encoders, battery)
persists like a real robot that stays powered on. Only a restart of the emulator is a
power-on reset.
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass, replace

from patrolbot.params import RobotParams
from patrolbot.protocol import server as ps
from patrolbot.protocol.commands import CommandPacket
from patrolbot.protocol.packets import LockstepAck

from .clock import VirtualClock
from .firmware import Firmware

log = logging.getLogger(__name__)

# The lockstep extension (docs/architecture.md): numbers outside ARIA/AMRISim/p2os.
SIM_LOCKSTEP = 241
SIM_STEP = 242
MAX_STEPS = 100
# Catch up at most this many missed SIP cycles at once (a stalled thread must not burst).
MAX_CATCHUP_CYCLES = 5


@dataclass
class EmulatorStats:
    sessions: int = 0
    sips_sent: int = 0
    steps: int = 0
    watchdog_expiries: int = 0
    sync_errors: int = 0
    ignored_packets: int = 0
    bytes_in: int = 0
    dropped_bytes: int = 0
    checksum_errors: int = 0
    restarts: int = 0  # power-on resets after an injected crash


class RobotEmulator:
    """One robot. Thread-safe: every public method takes `self.lock`."""

    def __init__(
        self,
        params: RobotParams,
        scenario=None,
        *,
        robot_id: str | None = None,
        seed: int = 0,
        speed: float = 1.0,
        allow_lockstep: bool = False,
        serial_line: bool = False,
        real_now: float = 0.0,
    ) -> None:
        self.params = params
        self.robot_id = robot_id or params.identity.serial.lower()
        self.allow_lockstep = allow_lockstep
        self.serial_line = serial_line  # after CLOSE a serial line returns to WAIT itself
        self.lock = threading.RLock()
        self.firmware = Firmware(params, scenario, seed=seed)
        self.clock = VirtualClock(real_now, speed=speed)
        self.sip_cycle_s = params.firmware.sip_cycle_ms / 1000.0
        self.stats = EmulatorStats()
        self.session = self._new_session()
        self.session_over = False  # CLOSE seen on a TCP session: the endpoint closes the socket
        self._next_sip: float | None = None
        self._out = bytearray()
        self._vt = 0.0  # last virtual time the firmware was advanced to

    # ---- sessions --------------------------------------------------------------------------

    def _new_session(self) -> ps.ServerSession:
        ident = self.params.identity
        return ps.ServerSession(
            ident.name, ident.robot_class, ident.subclass,
            watchdog_s=self.params.firmware.watchdog_ms / 1000.0,
        )

    def begin_session(self, real_now: float) -> None:
        """A new client attached: fresh protocol session, the robot itself carries on."""
        with self.lock:
            self._end(real_now)
            self._fold_counters()
            self.session = self._new_session()
            self.session_over = False
            self.stats.sessions += 1

    def power_on(self, real_now: float) -> None:
        """Restart after a crash (fault injection): power-on firmware, clock at 0, no session."""
        with self.lock:
            self._fold_counters()
            self.session = self._new_session()
            self.session_over = False
            self.firmware.reset()
            self.clock = VirtualClock(real_now, speed=self.clock.speed)
            self._vt = 0.0
            self._next_sip = None
            self._out.clear()
            self.stats.restarts += 1

    def end_session(self, real_now: float) -> None:
        """The client went away (EOF, error, replaced) without CLOSE: stop as CLOSE would."""
        with self.lock:
            self._end(real_now)

    def _end(self, real_now: float) -> None:
        vt = self._advance_to(self.clock.now(real_now))
        if self.session.is_open:
            self.firmware.on_close(vt)
        self.session.reset()
        self._leave_lockstep(real_now)
        self._next_sip = None
        self._out.clear()

    def _fold_counters(self) -> None:
        s = self.session
        self.stats.bytes_in += s.bytes_in
        self.stats.dropped_bytes += s.dropped_bytes
        self.stats.checksum_errors += s.checksum_errors

    # ---- the byte path ---------------------------------------------------------------------

    def feed(self, data: bytes, real_now: float) -> None:
        """Bytes from the client; replies collect for the next poll()."""
        with self.lock:
            vt = self._run_until(real_now)
            self.session.receive_data(data, vt)
            self._process(real_now)

    def expire_partial(self, real_now: float) -> None:
        """Inter-byte timeout (the endpoint decides when): drop a stalled partial packet."""
        with self.lock:
            if self.session.pending_bytes:
                self.session.discard_partial(self.clock.now(real_now))
                self._process(real_now)

    def poll(self, real_now: float) -> bytes:
        """Run time-driven work (SIPs, watchdog) up to now; return every byte to send."""
        with self.lock:
            self._run_until(real_now)
            out, self._out = bytes(self._out), bytearray()
            return out

    def next_deadline(self, real_now: float) -> float | None:
        """Real time of the next SIP or watchdog expiry (None: nothing scheduled)."""
        with self.lock:
            t = self._next_virtual_event()
            return None if t is None else self.clock.to_real(t)

    @property
    def pending_output(self) -> bool:
        return bool(self._out)

    # ---- time ------------------------------------------------------------------------------

    def _advance_to(self, vt: float) -> float:
        if vt > self._vt:
            self.firmware.advance(vt)
            self._vt = vt
        return self._vt

    def _watchdog_deadline(self) -> float | None:
        s = self.session
        if not s.is_open or s.watchdog_expired or not s.watchdog_s or s.last_packet_at is None:
            return None
        return s.last_packet_at + s.watchdog_s

    def _next_virtual_event(self) -> float | None:
        times = [t for t in (self._watchdog_deadline(),) if t is not None]
        if self._next_sip is not None and not self.clock.lockstep:
            times.append(self._next_sip)
        return min(times) if times else None

    def _run_until(self, real_now: float) -> float:
        """Advance the robot to virtual now, emitting each SIP and watchdog event at its time."""
        vt = self.clock.now(real_now)
        if self._next_sip is not None and not self.clock.lockstep:
            behind = (vt - self._next_sip) / self.sip_cycle_s
            if behind > MAX_CATCHUP_CYCLES:  # the thread stalled: skip, as firmware would
                self._next_sip += int(behind) * self.sip_cycle_s
        while True:
            t = self._next_virtual_event()
            if t is None or t > vt:
                break
            self._advance_to(t)
            if self.session.check_watchdog(t):
                self._process(real_now)
            if self._next_sip is not None and not self.clock.lockstep and self._next_sip <= t:
                self._emit_cycle(t)
                self._next_sip += self.sip_cycle_s
        return self._advance_to(vt)

    # ---- events ----------------------------------------------------------------------------

    def _process(self, real_now: float) -> None:
        s = self.session
        self._out += s.data_to_send()
        while (ev := s.next_event()) is not None:
            vt = self._vt
            if isinstance(ev, ps.CommandReceived):
                self._command(ev.packet, real_now)
            elif isinstance(ev, ps.Opened):
                self.firmware.on_open(vt)
                self._next_sip = vt + self.sip_cycle_s
            elif isinstance(ev, ps.Closed):
                self.firmware.on_close(vt)
                self._leave_lockstep(real_now)
                self._next_sip = None
                if self.serial_line:
                    s.reset()  # a serial line goes back to wait mode on the same port
                else:
                    self.session_over = True
            elif isinstance(ev, ps.WatchdogExpired):
                self.stats.watchdog_expiries += 1
                self.firmware.set_watchdog(True)
            elif isinstance(ev, ps.WatchdogResumed):
                self.firmware.set_watchdog(False)
            elif isinstance(ev, ps.SyncError):
                self.stats.sync_errors += 1
            elif isinstance(ev, ps.Ignored):
                self.stats.ignored_packets += 1

    def _command(self, pkt: CommandPacket, real_now: float) -> None:
        if pkt.cmd == SIM_LOCKSTEP:
            self._lockstep_request(bool(pkt.value), real_now)
        elif pkt.cmd == SIM_STEP:
            if self.clock.lockstep:  # a stray STEP in real time means nothing
                n = pkt.value or 1
                self._step(max(1, min(MAX_STEPS, n)), real_now)
        else:
            for body in self.firmware.handle_command(pkt, self._vt):
                self._send(body)

    def _lockstep_request(self, wanted: bool, real_now: float) -> None:
        if wanted and self.allow_lockstep:
            entering = not self.clock.lockstep
            self.clock.freeze(real_now)
            if entering:
                self._align_for_lockstep()
        else:
            self._leave_lockstep(real_now)
        self._send(LockstepAck(enabled=self.clock.lockstep, sim_time_ms=self._ms()).encode())

    def _align_for_lockstep(self) -> None:
        """Start lockstep on a SIP-cycle boundary at least one cycle away (so commands still in
        the latency queue have landed) with fresh random streams: a lockstep run is then the same
        whatever the real-time handshake before it took."""
        t0 = self.clock.step(0.0)
        cyc = self.sip_cycle_s
        aligned = (math.floor(t0 / cyc + 1e-9) + 2) * cyc
        self.clock.step(aligned - t0)
        self._advance_to(aligned)
        self.firmware.reseed("lockstep")

    def _leave_lockstep(self, real_now: float) -> None:
        if self.clock.lockstep:
            self.clock.resume(real_now)
            if self._next_sip is not None:
                self._next_sip = self.clock.now(real_now) + self.sip_cycle_s

    def _step(self, n: int, real_now: float) -> None:
        """Lockstep: advance n SIP cycles; after each, send what real time would have sent."""
        for _ in range(n):
            if not self.session.is_open:
                break
            target = self.clock.step(self.sip_cycle_s)
            wd = self._watchdog_deadline()
            if wd is not None and wd <= target:
                t = self._advance_to(max(wd, self._vt))
                if self.session.check_watchdog(t):
                    self._process(real_now)
            self._advance_to(target)
            self._emit_cycle(target)
            self.stats.steps += 1
        if self._next_sip is not None:
            self._next_sip = self._vt + self.sip_cycle_s

    def _emit_cycle(self, vt: float) -> None:
        """The SIP, then ENCODER and SIMSTAT if those streams are on (contract order)."""
        if not self.session.is_open:
            return
        sip = self.firmware.sip()
        if sip.uctime is None:
            # Robot time in every clock mode, so a client can stamp state in robot time.
            sip = replace(sip, uctime=int(round(vt * 1e6)) & 0xFFFFFFFF)
        self._send(sip.encode())
        self.stats.sips_sent += 1
        enc = self.firmware.encoder_packet()
        if enc is not None:
            self._send(enc.encode())
        stat = self.firmware.simstat()
        if stat is not None:
            self._send(stat.encode())

    def _send(self, body: bytes) -> None:
        self._out += self.session.send(body)

    def _ms(self) -> int:
        return int(round(self._vt * 1000)) & 0xFFFFFFFF

    # ---- for tests and tools ---------------------------------------------------------------

    def virtual_time(self, real_now: float) -> float:
        with self.lock:
            return self.clock.now(real_now)

    def truth(self) -> tuple[float, float, float]:
        """Ground-truth pose (x m, y m, theta rad) as the firmware keeps it."""
        with self.lock:
            return tuple(self.firmware.truth)  # type: ignore[return-value]
