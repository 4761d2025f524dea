"""Byte transports chosen by one robot string: serial (pyserial), TCP, and the in-process emulator.

Robot strings: `/dev/ttyUSB0`, `serial:///dev/ttyUSB0?baud=38400`, `tcp://host:port`,
`sim://` or `sim://SCENARIO`; other pyserial URL schemes (`spy://`, `rfc2217://`, `loop://`)
are passed to `serial.serial_for_url` unchanged.
"""

from __future__ import annotations

import errno
import socket
from dataclasses import dataclass
from typing import Protocol
from urllib.parse import parse_qs, urlsplit

from .errors import LinkError, UnavailableError, UsageError
from .protocol.commands import HOSTBAUD_RATES

DEFAULT_BAUD = 9600
BAUD_RATES = HOSTBAUD_RATES  # the rates a serial link may use, in HOSTBAUD index order
_PYSERIAL_SCHEMES = ("spy", "rfc2217", "loop", "alt", "hwgrep", "cp2110")


@dataclass(frozen=True)
class RobotAddress:
    """A parsed robot string."""

    kind: str  # "serial" | "tcp" | "sim"
    raw: str
    path: str = ""  # serial device (or pyserial URL when url=True)
    baud: int = DEFAULT_BAUD
    host: str = ""
    port: int = 0
    scenario: str = ""  # sim:// scenario name or path ("" = default)
    url: bool = False  # serial path is a pyserial URL, opened with serial_for_url

    @property
    def is_serial(self) -> bool:
        return self.kind == "serial"


def parse_robot(robot: str, baud: int | None = None) -> RobotAddress:
    """Parse a robot string; `baud` (e.g. --baud) overrides the string's baud. UsageError if malformed."""
    s = (robot or "").strip()
    if not s:
        raise UsageError("empty robot string (expected /dev/ttyUSB0, serial://..., tcp://host:port or sim://)")
    if baud is not None and baud <= 0:
        raise UsageError(f"baud must be positive, got {baud}")
    if "://" not in s:
        if s.startswith("/") or s.startswith("COM") or s.startswith("."):
            return RobotAddress("serial", s, path=s, baud=baud or DEFAULT_BAUD)
        raise UsageError(
            f"robot {s!r}: expected a serial device path, serial://DEVICE, tcp://HOST:PORT or sim://[SCENARIO]"
        )
    scheme = s.split("://", 1)[0].lower()
    if scheme == "sim":
        return RobotAddress("sim", s, scenario=s.split("://", 1)[1].strip("/"))
    if scheme == "serial":
        parts = urlsplit(s)
        path = (parts.netloc + parts.path) or ""
        if not path:
            raise UsageError(f"robot {s!r}: serial:// needs a device path, e.g. serial:///dev/ttyUSB0")
        b = DEFAULT_BAUD
        query = parse_qs(parts.query)
        for key in query:
            if key != "baud":
                raise UsageError(f"robot {s!r}: unknown option {key!r} (only baud=N)")
        if "baud" in query:
            try:
                b = int(query["baud"][-1])
            except ValueError:
                raise UsageError(f"robot {s!r}: baud must be an integer") from None
            if b <= 0:
                raise UsageError(f"robot {s!r}: baud must be positive")
        return RobotAddress("serial", s, path=path, baud=baud or b)
    if scheme == "tcp":
        parts = urlsplit(s)
        try:
            port = parts.port
        except ValueError:
            raise UsageError(f"robot {s!r}: port must be a number 1-65535") from None
        if not parts.hostname or port is None or not 0 < port < 65536:
            raise UsageError(f"robot {s!r}: expected tcp://HOST:PORT")
        return RobotAddress("tcp", s, host=parts.hostname, port=port)
    if scheme in _PYSERIAL_SCHEMES:
        return RobotAddress("serial", s, path=s, baud=baud or DEFAULT_BAUD, url=True)
    raise UsageError(f"robot {s!r}: unknown scheme {scheme!r} (serial, tcp, sim, or a pyserial URL)")


class Transport(Protocol):
    """What the Robot runtime needs from a byte link."""

    kind: str
    label: str

    @property
    def baud(self) -> int | None: ...  # serial: the current rate; None on TCP

    def fileno(self) -> int: ...
    def read(self) -> bytes: ...  # after select says readable; b"" if nothing; LinkError on EOF
    def write(self, data: bytes) -> None: ...
    def set_baud(self, baud: int) -> None: ...
    def close(self) -> None: ...


class TcpTransport:
    """A TCP socket with TCP_NODELAY (pyserial's socket:// sets neither NODELAY nor our timeout)."""

    kind = "tcp"
    baud = None

    def __init__(self, host: str, port: int, connect_timeout: float = 3.0, write_timeout: float = 2.0):
        self.label = f"tcp://{host}:{port}"
        try:
            sock = socket.create_connection((host, port), timeout=connect_timeout)
        except socket.gaierror as exc:
            raise UnavailableError(f"{self.label}: cannot resolve host {host!r} ({exc.strerror})") from None
        except ConnectionRefusedError:
            raise UnavailableError(f"{self.label}: connection refused (nothing listening?)") from None
        except TimeoutError:
            raise UnavailableError(f"{self.label}: no answer within {connect_timeout:g} s") from None
        except OSError as exc:
            raise UnavailableError(f"{self.label}: cannot connect ({exc.strerror or exc})") from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(write_timeout)  # bounds sendall; reads only happen after select
        self._sock: socket.socket | None = sock

    def fileno(self) -> int:
        if self._sock is None:
            raise LinkError(f"{self.label}: closed")
        return self._sock.fileno()

    def read(self) -> bytes:
        if self._sock is None:
            raise LinkError(f"{self.label}: closed")
        try:
            data = self._sock.recv(65536)
        except (BlockingIOError, TimeoutError, InterruptedError):
            return b""
        except OSError as exc:
            raise LinkError(f"{self.label}: connection lost ({exc.strerror or exc})") from None
        if not data:
            raise LinkError(f"{self.label}: connection closed by the robot")
        return data

    def write(self, data: bytes) -> None:
        if self._sock is None:
            raise LinkError(f"{self.label}: closed")
        try:
            self._sock.sendall(data)
        except OSError as exc:
            raise LinkError(f"{self.label}: write failed ({exc.strerror or exc})") from None

    def set_baud(self, baud: int) -> None:  # noqa: ARG002 - no baud on TCP
        return None

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            sock.close()


class SerialTransport:
    """A serial port through pyserial: 8N1, no flow control, exclusive open."""

    kind = "serial"

    def __init__(self, path: str, baud: int = DEFAULT_BAUD, url: bool = False, write_timeout: float = 2.0):
        import serial  # pyserial; imported here so TCP-only use does not need it loaded

        self.label = path if url else f"serial://{path}"
        self.baud = baud
        try:
            if url:
                ser = serial.serial_for_url(path, baudrate=baud, timeout=0, write_timeout=write_timeout)
            else:
                ser = serial.Serial(
                    port=path, baudrate=baud, bytesize=8, parity="N", stopbits=1, timeout=0,
                    write_timeout=write_timeout, xonxoff=False, rtscts=False, exclusive=True,
                )
        except serial.SerialException as exc:
            raise UnavailableError(_serial_open_message(path, exc)) from None
        except (OSError, ValueError) as exc:
            raise UnavailableError(f"{self.label}: cannot open ({exc})") from None
        self._ser = ser
        self._serial_exc = serial.SerialException

    def fileno(self) -> int:
        try:
            return self._ser.fileno()
        except Exception:  # url handlers without a file descriptor
            raise LinkError(f"{self.label}: has no file descriptor to wait on") from None

    def read(self) -> bytes:
        try:
            n = self._ser.in_waiting
            return self._ser.read(n or 1)
        except (self._serial_exc, OSError) as exc:
            raise LinkError(f"{self.label}: device lost ({_short(exc)})") from None

    def write(self, data: bytes) -> None:
        try:
            self._ser.write(data)
            self._ser.flush()
        except (self._serial_exc, OSError) as exc:
            raise LinkError(f"{self.label}: write failed ({_short(exc)})") from None

    def set_baud(self, baud: int) -> None:
        try:
            self._ser.baudrate = baud
        except (self._serial_exc, OSError, ValueError) as exc:
            raise LinkError(f"{self.label}: cannot set {baud} baud ({_short(exc)})") from None
        self.baud = baud

    def close(self) -> None:
        try:
            self._ser.close()
        except Exception:  # closing a vanished device must not mask the real error
            pass


def _short(exc: BaseException) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _serial_open_message(path: str, exc: BaseException) -> str:
    code = getattr(exc, "errno", None)
    text = str(exc)
    if code == errno.ENOENT or "No such file" in text:
        return f"serial device {path} not found"
    if code in (errno.EACCES, errno.EPERM) or "Permission denied" in text:
        return f"serial device {path}: permission denied (is the user in the dialout group?)"
    if code in (errno.EBUSY, errno.EAGAIN, errno.EWOULDBLOCK) or "exclusively lock" in text or "busy" in text:
        return f"serial device {path} is busy (another program has it open)"
    return f"serial device {path}: cannot open ({_short(exc)})"


def open_transport(addr: RobotAddress, connect_timeout: float = 3.0) -> Transport:
    """Open the byte link for a serial or TCP address (sim:// is resolved by simlink first)."""
    if addr.kind == "serial":
        return SerialTransport(addr.path, addr.baud, url=addr.url)
    if addr.kind == "tcp":
        return TcpTransport(addr.host, addr.port, connect_timeout=connect_timeout)
    raise UsageError(f"{addr.raw}: sim:// must be started through patrolbot.simlink")
