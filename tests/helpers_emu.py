"""Shared test helpers: free loopback ports, bounded waits, emulator start-up and links that
record what the client sent. The fixtures built on them are in conftest.py.

Import these by name (`from helpers_emu import CommandRecorder`); tests/ is on sys.path.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from typing import Any, NamedTuple

from patrolbot.params import load_robot_params
from patrolbot.protocol.commands import Cmd, decode_command
from patrolbot.protocol.framing import PacketReader
from sim_server.listeners import Link
from sim_server.scenario import load_scenario
from sim_server.server import EmulatorServer


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(pred: Callable[[], bool], timeout: float = 5.0, step: float = 0.02) -> bool:
    """Poll `pred` until it is true or `timeout` passes; the last answer of `pred`."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return pred()


def start_emulator(scenario: str = "nominal", overrides: list[str] | None = None, *,
                   params: str = "patrolbot", port: int = 0, **kw: Any) -> EmulatorServer:
    """A started EmulatorServer on 127.0.0.1 (a free port unless `port`); kw go to EmulatorServer."""
    return EmulatorServer(load_robot_params(params), load_scenario(scenario, overrides), port=port,
                          **kw).start()


def tcp_url(server: EmulatorServer, index: int = 0) -> str:
    """The robot string of the server's robot `index` over TCP."""
    return f"tcp://{server.endpoints[index]['tcp']}"


class Seen(NamedTuple):
    t: float  # host monotonic time the emulator received it
    cmd: int
    value: int | None


class CommandLog:
    """Mixin for a sim_server Link: decodes every command the client sent, as Seen(t, cmd, value).
    Call `_record(data, now)` from `inbound`."""

    def _init_log(self) -> None:
        self.reader = PacketReader()
        self.cmds: list[Seen] = []
        self._lock = threading.Lock()

    def _record(self, data: bytes, now: float) -> None:
        with self._lock:
            for body in self.reader.feed(data):
                c = decode_command(body)
                self.cmds.append(Seen(now, c.cmd, c.value))

    def commands(self, *cmds: int, since: float = 0.0) -> list[Seen]:
        """The commands received at or after `since` (only those numbered `cmds`, if given)."""
        with self._lock:
            return [s for s in self.cmds if s.t >= since and (not cmds or s.cmd in cmds)]

    def after(self, t: float) -> list[Seen]:
        return self.commands(since=t)

    def motion(self, since: float = 0.0) -> list[Seen]:
        """VEL/RVEL/VEL2/ROTATE/MOVE/HEAD commands with a non-zero value."""
        moving = (Cmd.VEL, Cmd.RVEL, Cmd.VEL2, Cmd.ROTATE, Cmd.MOVE, Cmd.HEAD)
        return [s for s in self.commands(*moving, since=since) if s.value]

    def first(self, cmd: int, value: int | None = None) -> float | None:
        """Time the first (cmd, value) was received, or None."""
        with self._lock:
            return next((s.t for s in self.cmds if s.cmd == cmd and (value is None or s.value == value)),
                        None)

    def seq(self) -> list[tuple[int, int | None]]:
        with self._lock:
            return [(s.cmd, s.value) for s in self.cmds]

    def opened(self) -> bool:
        """OPEN seen: command 1 after SYNC2 (SYNC1 and OPEN share the number, as do SYNC2 and CLOSE)."""
        seq = self.seq()
        try:
            i = seq.index((Cmd.SYNC2, None))
        except ValueError:
            return False
        return any(c == Cmd.OPEN for c, _ in seq[i + 1:])

    def wait_for(self, cmd: int, value: int | None, timeout: float = 2.0) -> bool:
        """True once the emulator has read (cmd, value); the client's close() returns when the
        bytes are on the socket, the emulator thread reads them a moment later."""
        return wait_until(lambda: self.first(cmd, value) is not None, timeout, step=0.01)


class CommandRecorder(CommandLog, Link):
    """Passes bytes through and records every client command. `pause()` (or `mute = True`) drops
    everything sent to the client from then on; `hold_after_open_s` drops it for that long once
    the client has sent OPEN (a server that is slow to answer the rest of the handshake)."""

    def __init__(self, hold_after_open_s: float = 0.0) -> None:
        self._init_log()
        self.mute = False
        self.muted_at: float | None = None
        self.last_out: float | None = None
        self.hold_after_open_s = hold_after_open_s
        self._opened_at: float | None = None

    def inbound(self, data: bytes, now: float) -> bytes:
        self._record(data, now)
        if self.hold_after_open_s and self._opened_at is None and self.opened():
            self._opened_at = now
        return data

    def outbound(self, data: bytes, now: float) -> bytes:
        if self.mute:
            return b""
        if self._opened_at is not None and now < self._opened_at + self.hold_after_open_s:
            return b""
        self.last_out = now
        return data

    def pause(self) -> None:
        self.muted_at = time.monotonic()
        self.mute = True


__all__ = ["CommandLog", "CommandRecorder", "Seen", "free_port", "start_emulator", "tcp_url", "wait_until"]
