"""Serial-line timing: how long the bytes of each packet take on a UART at the line's baud.

Pure bookkeeping on virtual time (seconds), full duplex: one clock for each direction. The
emulator (`emulator.py`) asks `send()` when a packet it sends has fully left the line (real time:
it is written then; lockstep: the clock stands, so it goes at once but the time still counts) and
`arrival()` when a command's last byte reached the firmware (it takes effect after that, through
`timing.CommandTiming`). Packets only an emulator sends (SIMSTAT, SimTruth, the lockstep acks)
take no line time but keep their place in the byte stream. HOSTBAUD switches the baud.
"""

from __future__ import annotations

from patrolbot.protocol.commands import HOSTBAUD_RATES, Cmd
from patrolbot.protocol.packets import PacketType

from .scenario import Wire

# What a real PatrolBot never sends or receives: no line time for these.
SIM_ONLY_PACKETS = frozenset({PacketType.SIMSTAT, PacketType.SIM_TRUTH, PacketType.LOCKSTEP_ACK,
                              PacketType.STEP_ACK})
SIM_ONLY_COMMANDS = frozenset({Cmd.SIM_LOCKSTEP, Cmd.SIM_STEP, Cmd.SIM_TRUTH, Cmd.SIM_STAT,
                               Cmd.SIM_SET_POSE, Cmd.SIM_RESET})
FRAME_OVERHEAD = 5  # FA FB, count, two checksum bytes around the body


class SerialWire:
    """One UART link, both directions."""

    def __init__(self, cfg: Wire) -> None:
        self.cfg = cfg
        self.baud = cfg.baud
        self.out_free = 0.0  # when the robot->host line is free again
        self.in_free = 0.0  # host->robot
        self.host_has = 0.0  # when the host had the last real packet sent so far
        self.bytes_out = 0
        self.bytes_in = 0
        self.switches = 0

    @property
    def byte_s(self) -> float:
        return self.cfg.bits_per_byte / self.baud

    def reset(self) -> None:
        """A new session: the line idles at its initial baud (a robot's CLOSE resets HOSTBAUD)."""
        self.baud = self.cfg.baud
        self.out_free = self.in_free = self.host_has = 0.0

    def send(self, body: bytes, nbytes: int, now: float) -> float:
        """The time the last byte of a packet sent at `now` leaves the line (`nbytes` on the wire)."""
        start = max(now, self.out_free)
        if body and body[0] in SIM_ONLY_PACKETS:
            return start  # in its place in the stream, but no line time
        done = start + nbytes * self.byte_s
        self.out_free = done
        self.host_has = max(self.host_has, done)
        self.bytes_out += nbytes
        return done

    def arrival(self, cmd: int, nbytes: int, now: float, lockstep: bool) -> float:
        """When the last byte of a command the host wrote at `now` reaches the firmware.

        In lockstep the host answers a cycle at the frozen instant it was sent, but it cannot have
        written before the last real packet reached it: the line time counts from then."""
        if cmd in SIM_ONLY_COMMANDS:
            return now
        start = max(now, self.in_free, self.host_has if lockstep else now)
        done = start + nbytes * self.byte_s
        self.in_free = done
        self.bytes_in += nbytes
        return done

    def hostbaud(self, index: int | None) -> bool:
        """HOSTBAUD: switch the line (True) if the index is valid and the firmware honours it."""
        if not self.cfg.hostbaud or index is None or not 0 <= index < len(HOSTBAUD_RATES):
            return False
        self.baud = HOSTBAUD_RATES[index]
        self.switches += 1
        return True
