"""Shared by the fault tests: a FaultLink that also records what the client sent."""

from __future__ import annotations

from helpers_emu import CommandLog, Seen

from sim_server.faults import FaultLink


class Tap(CommandLog, FaultLink):
    """A FaultLink that also records Seen(time, cmd, value) of every command the client sent,
    swallowed by the fault or not (`sent`, the same list as `cmds`)."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self._init_log()

    @property
    def sent(self) -> list[Seen]:
        return self.cmds

    def inbound(self, data: bytes, now: float) -> bytes:
        self._record(data, now)
        return super().inbound(data, now)
