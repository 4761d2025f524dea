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
from collections import deque
from dataclasses import dataclass, replace

from patrolbot.params import RobotParams
from patrolbot.protocol import server as ps
from patrolbot.protocol.commands import MAX_STEP_CYCLES, Cmd, CommandPacket, decode_sim_step
from patrolbot.protocol.packets import LockstepAck, StepAck
from patrolbot.world import World

from .clock import VirtualClock
from .firmware import Firmware
from .wire import FRAME_OVERHEAD, SerialWire
from .world import Surroundings

log = logging.getLogger(__name__)

# Catch up at most this many missed SIP cycles at once (a stalled thread must not burst).
MAX_CATCHUP_CYCLES = 5


@dataclass
class EmulatorStats:
    sessions: int = 0
    sips_sent: int = 0
    steps: int = 0  # lockstep cycles run
    step_repeats: int = 0  # re-sent SIM_STEPs answered by sending their cycle again (not run again)
    steps_refused: int = 0  # SIM_STEPs ignored in lockstep: old relative form, target out of range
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
        world: World | None = None,
    ) -> None:
        """`world`: the indexed map the robot lives in (shared by a fleet), or None for no map."""
        self.params = params
        self.robot_id = robot_id or params.identity.serial.lower()
        self.allow_lockstep = allow_lockstep
        self.serial_line = serial_line  # after CLOSE a serial line returns to WAIT itself
        self.lock = threading.RLock()
        surroundings = None if world is None else Surroundings(world, params, scenario, seed)
        self.firmware = Firmware(params, scenario, seed=seed, world=surroundings)
        self.clock = VirtualClock(real_now, speed=speed)
        self.sip_cycle_s = params.firmware.sip_cycle_ms / 1000.0
        self.stats = EmulatorStats()
        self.session = self._new_session()
        self.session_over = False  # CLOSE seen on a TCP session: the endpoint closes the socket
        self._next_sip: float | None = None
        self._out = bytearray()
        self._vt = 0.0  # last virtual time the firmware was advanced to
        self.lockstep_cycle = 0  # the last lockstep cycle run (0 = none since lockstep began)
        self._last_cycle: list[bytes] = []  # that cycle's packet bodies, StepAck excluded
        # Serial-line timing (sim_server/wire.py): frames wait here until their last byte has left.
        wire = self.firmware.scenario.wire
        self.wire: SerialWire | None = SerialWire(wire) if wire.pace else None
        self._paced: deque[tuple[float, bytes]] = deque()  # (virtual time done, frame)
        # The next cycle's packets, composed at its sampling instant (sim_server/timing.py).
        self._sample_due: float | None = None
        self._sampled: list[bytes] | None = None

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
            self._schedule_sip(None)
            self._out.clear()
            self._paced.clear()
            if self.wire is not None:
                self.wire.reset()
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
        self._schedule_sip(None)
        self._out.clear()
        self._paced.clear()
        if self.wire is not None:
            self.wire.reset()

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
        """Run time-driven work (SIPs, watchdog) up to now; return every byte to send (on a paced
        serial line, the frames whose last byte has left by now)."""
        with self.lock:
            vt = self._run_until(real_now)
            paced = self._paced
            while paced and (self.clock.lockstep or paced[0][0] <= vt + 1e-9):
                self._out += paced.popleft()[1]
            out, self._out = bytes(self._out), bytearray()
            return out

    def next_deadline(self, real_now: float) -> float | None:
        """Real time of the next SIP, watchdog expiry or paced frame (None: nothing scheduled)."""
        with self.lock:
            t = self._next_virtual_event()
            if self._paced:
                t = self._paced[0][0] if t is None else min(t, self._paced[0][0])
            if t is None:
                return None
            if self.clock.lockstep and self._paced:
                return real_now
            return self.clock.to_real(t)

    @property
    def pending_output(self) -> bool:
        return bool(self._out) or bool(self._paced)

    # ---- time ------------------------------------------------------------------------------

    def _advance_to(self, vt: float) -> float:
        if vt > self._vt:
            s = self._sample_due
            if s is not None and s <= vt:  # the next cycle's sampling instant comes first
                if s > self._vt:
                    self.firmware.advance(s)
                    self._vt = s
                self._sampled = self._compose()
                self._sample_due = None
            self.firmware.advance(vt)
            self._vt = vt
        return self._vt

    def _schedule_sip(self, t: float | None) -> None:
        """The next real-time SIP at virtual time t (None: none), its sampling instant armed."""
        self._next_sip = t
        self._arm_sample(t)

    def _arm_sample(self, t: float | None) -> None:
        """Compose the packets of the cycle sent at t at the state of `timing.sample_time(t)`."""
        self._sampled = None
        self._sample_due = None
        if t is None:
            return
        s = self.firmware.timing.sample_time(t)
        if s <= self._vt:
            self._sampled = self._compose()
        else:
            self._sample_due = s

    def _watchdog_deadline(self) -> float | None:
        s = self.session
        if not s.is_open or s.watchdog_expired or not s.watchdog_s or s.last_packet_at is None:
            return None
        return s.last_packet_at + s.watchdog_s

    def _next_virtual_event(self) -> float | None:
        wd = self._watchdog_deadline()
        sip = self._next_sip
        if sip is None or self.clock.lockstep:
            return wd
        return sip if wd is None or sip < wd else wd

    def _run_until(self, real_now: float) -> float:
        """Advance the robot to virtual now, emitting each SIP and watchdog event at its time."""
        vt = self.clock.now(real_now)
        if self._next_sip is not None and not self.clock.lockstep:
            behind = (vt - self._next_sip) / self.sip_cycle_s
            if behind > MAX_CATCHUP_CYCLES:  # the thread stalled: skip, as firmware would
                self._schedule_sip(self._next_sip + int(behind) * self.sip_cycle_s)
        while True:
            t = self._next_virtual_event()
            if t is None or t > vt:
                break
            self._advance_to(t)
            if self.session.check_watchdog(t):
                self._process(real_now)
            if self._next_sip is not None and not self.clock.lockstep and self._next_sip <= t:
                self._emit_cycle(t)
                self._schedule_sip(self._next_sip + self.sip_cycle_s)
        return self._advance_to(vt)

    # ---- events ----------------------------------------------------------------------------

    def _process(self, real_now: float) -> None:
        s = self.session
        self._queue_frame(b"", s.data_to_send())
        while (ev := s.next_event()) is not None:
            vt = self._vt
            if isinstance(ev, ps.CommandReceived):
                self._command(ev.packet, real_now)
            elif isinstance(ev, ps.Opened):
                self.firmware.on_open(vt)
                self._schedule_sip(self.firmware.timing.first_sip(vt, self.sip_cycle_s))
            elif isinstance(ev, ps.Closed):
                self.firmware.on_close(vt)
                self._leave_lockstep(real_now)
                self._schedule_sip(None)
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
        if pkt.cmd == Cmd.SIM_LOCKSTEP:
            self._lockstep_request(bool(pkt.value), real_now)
        elif pkt.cmd == Cmd.SIM_STEP:
            if self.clock.lockstep:  # a stray STEP in real time means nothing
                self._step_to(decode_sim_step(pkt), real_now)
        else:
            arrived = None
            if self.wire is not None:
                n = (len(pkt.body) if pkt.body else 2 + len(pkt.data)) + FRAME_OVERHEAD
                arrived = self.wire.arrival(pkt.cmd, n, self._vt, self.clock.lockstep)
                if pkt.cmd == Cmd.HOSTBAUD and self.wire.hostbaud(pkt.value):
                    log.info("%s: serial line now at %d baud", self.robot_id, self.wire.baud)
            for body in self.firmware.handle_command(pkt, self._vt, arrived):
                self._send(body)

    def _lockstep_request(self, wanted: bool, real_now: float) -> None:
        if wanted and self.allow_lockstep:
            entering = not self.clock.lockstep
            self.clock.freeze(real_now)
            self.firmware.lockstep = True
            if entering:
                self._align_for_lockstep()
                self.lockstep_cycle = 0
                self._last_cycle = []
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
        self.firmware.lockstep = False
        if self.clock.lockstep:
            self.clock.resume(real_now)
            if self._next_sip is not None:
                self._schedule_sip(self.clock.now(real_now) + self.sip_cycle_s)

    def _step_to(self, target: int | None, real_now: float) -> None:
        """Lockstep SIM_STEP to cycle `target`: run the cycles up to it once; a step to the cycle
        just run (a client re-sending a step whose packets it did not get in time) re-sends that
        cycle's packets without running it again. Anything else is ignored and counted."""
        last = self.lockstep_cycle
        if target is not None and last < target <= last + MAX_STEP_CYCLES:
            self._step(target - last, real_now)
        elif target is not None and target == last and self._last_cycle:
            for body in self._last_cycle:
                self._send(body)
            self._send(StepAck(last, repeat=True).encode())
            self.stats.step_repeats += 1
        else:
            self.stats.steps_refused += 1
            log.debug("%s: SIM_STEP to %s ignored (last cycle %d)", self.robot_id, target, last)

    def _step(self, n: int, real_now: float) -> None:
        """Lockstep: advance n SIP cycles; after each, send what real time would have sent and
        the cycle's StepAck."""
        for _ in range(n):
            if not self.session.is_open:
                break
            target = self.clock.step(self.sip_cycle_s)
            self._arm_sample(target)
            wd = self._watchdog_deadline()
            if wd is not None and wd <= target:
                t = self._advance_to(max(wd, self._vt))
                if self.session.check_watchdog(t):
                    self._process(real_now)
            self._advance_to(target)
            self._last_cycle = self._emit_cycle(target)
            self.lockstep_cycle += 1
            self._send(StepAck(self.lockstep_cycle).encode())
            self.stats.steps += 1
        if self._next_sip is not None:
            self._schedule_sip(self._vt + self.sip_cycle_s)

    def _emit_cycle(self, vt: float) -> list[bytes]:
        """The SIP, then ENCODER, SIMSTAT and SimTruth if those streams are on (contract order),
        as sampled at the cycle's sampling instant; returns the bodies sent."""
        bodies = self._sampled if self._sampled is not None else self._compose()
        self._sampled = None
        self._sample_due = None
        if not self.session.is_open:
            return []
        self.stats.sips_sent += 1
        for body in bodies:
            self._send(body)
        return bodies

    def _compose(self) -> list[bytes]:
        """The cycle's packet bodies from the firmware's state now."""
        if not self.session.is_open:
            return []
        fw = self.firmware
        sip = fw.sip()
        if sip.uctime is None:
            # Robot time in every clock mode, so a client can stamp state in robot time.
            sip = replace(sip, uctime=int(round(self._vt * 1e6)) & 0xFFFFFFFF)
        bodies = [sip.encode()]
        for pkt in (fw.encoder_packet(), fw.simstat(), fw.sim_truth()):
            if pkt is not None:
                bodies.append(pkt.encode())
        return bodies

    def _send(self, body: bytes) -> None:
        self._queue_frame(body, self.session.send(body))

    def _queue_frame(self, body: bytes, frame: bytes) -> None:
        """Bytes to the client: at once, or (paced serial line) once their last byte has left."""
        if not frame:
            return
        if self.wire is None:
            self._out += frame
            return
        done = self.wire.send(body, len(frame), self._vt)
        self._paced.append((done, frame))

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
