"""Server side of an ARCOS connection, sans-IO (h11 style): bytes and a clock in, events out.

The firmware (or the emulator) feeds received bytes with `receive_data(data, now)`, drains
`next_event()` until it returns None, sends `data_to_send()` (the SYNC replies this object
answers by itself) and frames its own packets with `send(body)`. Nothing here sleeps or reads
a clock: `now` is whatever time base the caller uses (the emulator passes virtual time).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from .commands import Cmd, CommandPacket, decode_command
from .errors import LocalProtocolError
from .framing import PacketReader, encode_packet
from .packets import RESET_TYPES, SyncReply

# SYNC0/1/2 share their numbers with PULSE/OPEN/CLOSE (spec 2.1): the state decides which it is.
# Longest packet on the wire (count byte 255 + 3): the reader never holds more pending bytes.
_MAX_WIRE = 258


class State(Enum):
    WAIT = "wait"  # wait/sync mode: after power-up, reset or CLOSE
    OPEN = "open"  # servers running, SIPs flowing
    CLOSED = "closed"  # CLOSE received; reset() returns to WAIT (serial), TCP ends the session


@dataclass(frozen=True)
class SyncStep:
    """SYNCn answered (the reply is queued in data_to_send())."""

    n: int


@dataclass(frozen=True)
class SyncError:
    """A SYNC out of order: the handshake restarts at SYNC0 (spec 2.2)."""

    expected: int
    got: int


@dataclass(frozen=True)
class Opened:
    """OPEN after a complete handshake: start the servers and the SIP stream."""


@dataclass(frozen=True)
class Closed:
    """CLOSE while open: stop the servers; the session is over."""


@dataclass(frozen=True)
class CommandReceived:
    """Any other command while open (PULSE included: it only feeds the watchdog)."""

    packet: CommandPacket


@dataclass(frozen=True)
class Ignored:
    """A valid packet that means nothing in the current state (e.g. VEL while syncing)."""

    packet: CommandPacket


@dataclass(frozen=True)
class WatchdogExpired:
    """No packet for the watchdog time while open: the firmware must stop the motors."""

    idle_s: float


@dataclass(frozen=True)
class WatchdogResumed:
    """The first packet after an expiry: the firmware resumes its setpoints."""


Event = SyncStep | SyncError | Opened | Closed | CommandReceived | Ignored | WatchdogExpired | WatchdogResumed


class ServerSession:
    """One ARCOS server endpoint: handshake, open/close, watchdog, packet framing."""

    def __init__(
        self,
        name: str = "PatrolBot",
        robot_class: str = "Pioneer",
        subclass: str = "patrolbot-sh",
        watchdog_s: float | None = 2.0,
    ) -> None:
        self._sync0 = encode_packet(SyncReply(0).encode())
        self._sync1 = encode_packet(SyncReply(1).encode())
        self._sync2 = SyncReply(2, name, robot_class, subclass).encode()
        self.watchdog_s = watchdog_s  # None or <= 0 disables the watchdog
        self._reader = PacketReader()
        self._tail = bytearray()  # last bytes fed: the reader's pending bytes are its suffix
        self._base_in = self._base_dropped = self._base_cksum = 0
        self._events: list[Event] = []
        self._out = bytearray()
        self.state = State.WAIT
        self._sync_next = 0  # 0..2 = next SYNC expected, 3 = synced, waiting for OPEN
        self.last_packet_at: float | None = None
        self.watchdog_expired = False
        self.packets_received = 0

    # ---- input -------------------------------------------------------------------------

    def receive_data(self, data: bytes, now: float) -> None:
        """Feed raw bytes (any chunking, garbage allowed); events queue up for next_event()."""
        if not data:
            return
        data = bytes(data)
        self._tail += data[-_MAX_WIRE:]
        if len(self._tail) > _MAX_WIRE:
            del self._tail[:-_MAX_WIRE]
        self._dispatch(self._reader.feed(data), now)

    def _dispatch(self, bodies: list[bytes], now: float) -> None:
        for body in bodies:
            if self.state is State.CLOSED:
                continue  # the session is over; bytes after CLOSE mean nothing
            self._handle(decode_command(body), now)

    def discard_partial(self, now: float) -> int:
        """Give up on a stalled partial packet (the caller's inter-byte timeout); returns bytes dropped.

        A garbage `FA FB FF` would otherwise hold back every later packet until 255 more bytes
        arrive, which on a quiet serial line is never. Drops one byte at a time and rescans,
        so a complete packet inside the stalled bytes is still delivered.
        """
        dropped = 0
        while self._reader.pending:
            pend = bytes(self._tail[-self._reader.pending :])
            old = self._reader
            self._base_in += old.bytes_in - (len(pend) - 1)
            self._base_dropped += old.dropped_bytes + 1
            self._base_cksum += old.checksum_errors
            dropped += 1
            self._reader = PacketReader()
            self._dispatch(self._reader.feed(pend[1:]), now)
            dropped += self._reader.dropped_bytes
        return dropped

    def _handle(self, pkt: CommandPacket, now: float) -> None:
        self.packets_received += 1
        self.last_packet_at = now
        if self.state is State.WAIT:
            self._handle_wait(pkt)
            return
        # OPEN: any valid packet feeds the watchdog, and resumes it after an expiry.
        if self.watchdog_expired:
            self.watchdog_expired = False
            self._events.append(WatchdogResumed())
        if pkt.cmd == Cmd.CLOSE:
            self.state = State.CLOSED
            self._events.append(Closed())
        elif pkt.cmd == Cmd.OPEN:
            self._events.append(Ignored(pkt))  # already open: a re-OPEN changes nothing
        else:
            self._events.append(CommandReceived(pkt))

    def _handle_wait(self, pkt: CommandPacket) -> None:
        cmd, expected = pkt.cmd, self._sync_next
        if cmd == Cmd.SYNC0:
            # SYNC0 always (re)starts the handshake, so a client that restarts is answered.
            self._out += self._sync0
            self._sync_next = 1
            self._events.append(SyncStep(0))
        elif cmd == Cmd.SYNC1 and expected == 1:
            self._out += self._sync1
            self._sync_next = 2
            self._events.append(SyncStep(1))
        elif cmd == Cmd.SYNC2 and expected == 2:
            self._out += encode_packet(self._sync2)
            self._sync_next = 3
            self._events.append(SyncStep(2))
        elif cmd == Cmd.OPEN and expected == 3:
            self.state = State.OPEN
            self._sync_next = 0
            self.watchdog_expired = False
            self._events.append(Opened())
        elif cmd in (Cmd.SYNC1, Cmd.SYNC2):
            # Out of order (or ARIA's CLOSE/OPEN "dislodge" attempts): restart, say nothing.
            self._sync_next = 0
            self._events.append(SyncError(expected=min(expected, 2), got=cmd))
        else:
            self._events.append(Ignored(pkt))

    # ---- time ----------------------------------------------------------------------------

    def check_watchdog(self, now: float) -> bool:
        """Queue WatchdogExpired once if open and silent for watchdog_s; True if it fired now."""
        if (
            self.state is not State.OPEN
            or self.watchdog_expired
            or not self.watchdog_s
            or self.watchdog_s <= 0
            or self.last_packet_at is None
        ):
            return False
        idle = now - self.last_packet_at
        # Compare with the deadline exactly as a caller computes it (last + watchdog_s): `idle`
        # can round below watchdog_s at that very instant, and a caller woken at the deadline
        # would otherwise ask again forever.
        if now >= self.last_packet_at + self.watchdog_s:
            self.watchdog_expired = True
            self._events.append(WatchdogExpired(idle))
            return True
        return False

    # ---- output --------------------------------------------------------------------------

    def next_event(self) -> Event | None:
        """The oldest pending event, or None when there is nothing more to process."""
        return self._events.pop(0) if self._events else None

    def data_to_send(self) -> bytes:
        """Bytes this session produced by itself (SYNC replies); empties the queue."""
        out, self._out = bytes(self._out), bytearray()
        return out

    def send(self, body: bytes) -> bytes:
        """Frame one server packet body (type byte + data) for the wire.

        Raises ValueError for an empty or too long body and `LocalProtocolError` for a reserved type.
        """
        if not body:
            raise ValueError("empty packet body")
        if body[0] in RESET_TYPES:
            # A client reads 0xFE/0xFF as "microcontroller reset" and drops the link (spec 1.6).
            raise LocalProtocolError(
                f"server packet type {body[0]:#04x} is reserved: ARIA reads it as a microcontroller "
                "reset and drops the link (arcos-protocol.md 1.6)")
        return encode_packet(body)

    # ---- lifecycle -----------------------------------------------------------------------

    def reset(self) -> None:
        """Back to wait/sync mode (serial line after CLOSE); byte counters are kept."""
        self.state = State.WAIT
        self._sync_next = 0
        self.watchdog_expired = False
        self.last_packet_at = None
        self._events.clear()
        self._out.clear()

    @property
    def is_open(self) -> bool:
        return self.state is State.OPEN

    @property
    def synced(self) -> bool:
        """Handshake complete, OPEN not yet received."""
        return self.state is State.WAIT and self._sync_next == 3

    # ---- counters (from the packet reader) -----------------------------------------------

    @property
    def bytes_in(self) -> int:
        return self._base_in + self._reader.bytes_in

    @property
    def dropped_bytes(self) -> int:
        return self._base_dropped + self._reader.dropped_bytes

    @property
    def checksum_errors(self) -> int:
        return self._base_cksum + self._reader.checksum_errors

    @property
    def pending_bytes(self) -> int:
        return self._reader.pending
