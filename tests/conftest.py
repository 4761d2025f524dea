"""Shared fixtures. The plain helpers they use (free ports, bounded waits, emulator start-up,
recording links) are in helpers_emu.py, Zenoh loopback configs in helpers_zenoh.py, the serve
rig in helpers_serve.py: import those by name.

Markers: `slow` marks real-time and long full-stack tests; `pytest -m "not slow"` is the fast
subset (README, "Development").
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest
from helpers_emu import CommandRecorder, start_emulator

from sim_server.server import EmulatorServer


@pytest.fixture
def make_emulator() -> Iterator[Callable[..., EmulatorServer]]:
    """make_emulator(scenario="nominal", overrides=None, **EmulatorServer kwargs) -> a started
    emulator on a free 127.0.0.1 port; every one started is stopped after the test."""
    started: list[EmulatorServer] = []

    def make(*args: Any, **kw: Any) -> EmulatorServer:
        srv = start_emulator(*args, **kw)
        started.append(srv)
        return srv

    yield make
    for srv in reversed(started):
        srv.stop()


@pytest.fixture
def recorded_emulator(make_emulator) -> tuple[EmulatorServer, CommandRecorder]:
    """(server, recorder): one emulated robot over TCP, lockstep allowed, whose link records every
    command the client sends."""
    rec = CommandRecorder()
    return make_emulator(allow_lockstep=True, link_factory=lambda emu: rec), rec
