"""Shared by the fault tests: a FaultLink that also records what the client sent."""

from __future__ import annotations

from patrolbot.protocol.commands import decode_command
from patrolbot.protocol.framing import PacketReader
from sim_server.faults import FaultLink


class Tap(FaultLink):
    """A FaultLink that also records (time, cmd, value) of every command the client sent,
    swallowed by the fault or not."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.reader = PacketReader()
        self.sent: list[tuple[float, int, int | None]] = []

    def inbound(self, data: bytes, now: float) -> bytes:
        for body in self.reader.feed(data):
            c = decode_command(body)
            self.sent.append((now, c.cmd, c.value))
        return super().inbound(data, now)
