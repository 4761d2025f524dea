"""What every transport shares: the parsed robot string, the byte link, and the endpoint it opens.

An `Endpoint` is what a robot string names (a serial port, a TCP server, an emulator started for
the run). The driver asks it for a fresh `Transport` at every connect and reconnect and closes it
once at the end, so an endpoint that owns something (an in-process emulator) keeps it for the
whole life of the `Robot` and the driver never has to know what it is.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

from ..errors import UsageError
from ..protocol.commands import HOSTBAUD_RATES

DEFAULT_BAUD = 9600
BAUD_RATES = HOSTBAUD_RATES  # the rates a serial link may use, in HOSTBAUD index order


@dataclass(frozen=True)
class RobotAddress:
    """A parsed robot string. `scheme` is the registry key; `kind` says how the bytes travel:
    "serial" (a UART: WMS2, baud sweep and HOSTBAUD apply) or "tcp" (a byte stream)."""

    scheme: str
    raw: str
    kind: str = "serial"
    path: str = ""  # serial device, or the whole pyserial URL when url=True
    baud: int = DEFAULT_BAUD
    host: str = ""
    port: int = 0
    target: str = ""  # the text after SCHEME:// for schemes with their own syntax (sim://SCENARIO)
    url: bool = False  # path is a pyserial URL, opened with serial.serial_for_url

    @property
    def is_serial(self) -> bool:
        return self.kind == "serial"


class Transport(Protocol):
    """One open byte link, as the I/O loop uses it."""

    @property
    def kind(self) -> str: ...  # "serial" | "tcp"
    @property
    def label(self) -> str: ...
    @property
    def baud(self) -> int | None: ...  # None: no baud (TCP)

    def fileno(self) -> int: ...  # what the selector waits on
    def read(self) -> bytes: ...  # after select says readable; b"" if nothing; LinkLost on EOF
    def write(self, data: bytes) -> None: ...
    def set_baud(self, baud: int) -> None: ...
    def close(self) -> None: ...


class Endpoint:
    """Where a robot string points. Subclasses implement `open`; `start`/`close` bracket its use."""

    #: a TCP server ends the connection after a CLOSE to a session it still had open (spec 2.7),
    #: so the driver connects again inside the same handshake instead of failing
    reopen_after_stale_close = False
    #: what the driver asks for when the caller did not say (an emulator offers lockstep and SIMSTAT)
    lockstep_default = False
    sim_stat_default = False
    sim_truth_default = False  # the emulator's full-precision truth extension (SIM_TRUTH 1)
    #: the robot's end runs in this process (sim://): its threads share our GIL, so a lockstep
    #: client must not busy-poll for its answer (RobotOptions.lockstep_spin_s)
    in_process = False

    def __init__(self, address: RobotAddress) -> None:
        self.address = address
        self.label = address.raw

    @property
    def serial(self) -> bool:
        return self.address.kind == "serial"

    @property
    def baud(self) -> int:
        return self.address.baud

    def start(self) -> None:
        """Acquire what the endpoint owns, once per `Robot.connect()` (nothing for a port or host)."""

    def open(self, connect_timeout: float) -> Transport:
        """A new transport to the robot (UnavailableError when it cannot be reached)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release what `start` acquired; safe to call twice."""


def no_options(address: RobotAddress, options: Mapping[str, object]) -> None:
    """Endpoints without options refuse any, naming them (a sim:// option given to tcp://, say)."""
    if options:
        raise UsageError(f"robot {address.raw!r}: {address.scheme}:// takes no transport options "
                         f"(got {', '.join(sorted(options))})")
