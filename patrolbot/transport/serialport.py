"""Serial links through pyserial: device paths, `serial://DEVICE?baud=N`, and pyserial URL schemes.

pyserial's URL handlers (`spy://`, `rfc2217://`, `alt://`, `hwgrep://`, `cp2110://`) are opened
with `serial.serial_for_url`. Some have no file descriptor for the I/O loop's selector
(`rfc2217://` keeps its bytes in a queue filled by its own thread; `cp2110://` is a HID device):
for those a reader thread moves the bytes into a socketpair that the selector waits on.
`loop://` is refused when the string is parsed: it echoes every byte, so it can never be a robot.
"""

from __future__ import annotations

import errno
import logging
import socket
import threading
from collections.abc import Mapping
from typing import Any
from urllib.parse import parse_qs, urlsplit

from ..errors import LinkLost, UnavailableError, UsageError
from .base import DEFAULT_BAUD, Endpoint, RobotAddress, Transport, no_options

log = logging.getLogger("patrolbot.transport")

PYSERIAL_SCHEMES = ("spy", "rfc2217", "alt", "hwgrep", "cp2110")
REFUSED_SCHEMES = {"loop": "loop:// echoes every byte back, so it can never be a robot "
                           "(use sim:// for an emulator)"}
PUMP_READ_S = 0.05  # the reader thread's read timeout: how soon it notices a close


class _ReaderPump:
    """A thread reading a pyserial port that has no file descriptor into a socketpair."""

    def __init__(self, ser: Any, label: str) -> None:
        self._ser = ser
        self.label = label
        self._rx, self._tx = socket.socketpair()
        self._rx.setblocking(False)
        self._stop = threading.Event()
        self.error: str | None = None
        ser.timeout = PUMP_READ_S
        self._thread = threading.Thread(target=self._run, name=f"patrolbot-rx {label}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                data = self._ser.read(self._ser.in_waiting or 1)
                if data:
                    self._tx.sendall(data)
        except Exception as exc:  # the port went away: the I/O loop sees EOF and this reason
            if not self._stop.is_set():
                self.error = _short(exc)
        finally:
            self._tx.close()

    def fileno(self) -> int:
        return self._rx.fileno()

    def read(self) -> bytes:
        try:
            data = self._rx.recv(65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            raise LinkLost(f"{self.label}: device lost ({exc.strerror or exc})") from None
        if not data:
            raise LinkLost(f"{self.label}: device lost ({self.error or 'reader stopped'})")
        return data

    def stop(self) -> None:
        """Ask the thread to end at its next read timeout (before the port is closed under it)."""
        self._stop.set()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self._rx.close()


class SerialTransport:
    """A serial port through pyserial: 8N1, no flow control, exclusive open (device paths)."""

    kind = "serial"

    def __init__(self, path: str, baud: int = DEFAULT_BAUD, url: bool = False, write_timeout: float = 2.0):
        import serial  # pyserial; imported here so TCP-only use does not need it loaded

        self.label = path if url else f"serial://{path}"
        self.baud = baud
        self._serial_exc = serial.SerialException
        try:
            ser = _open_url(path, baud, write_timeout) if url else serial.Serial(
                port=path, baudrate=baud, bytesize=8, parity="N", stopbits=1, timeout=0,
                write_timeout=write_timeout, xonxoff=False, rtscts=False, exclusive=True,
            )
        except serial.SerialException as exc:
            raise UnavailableError(_serial_open_message(path, exc)) from None
        except (OSError, ValueError, NotImplementedError) as exc:
            raise UnavailableError(f"{self.label}: cannot open ({_short(exc)})") from None
        self._ser = ser
        self._pump: _ReaderPump | None = None
        try:
            ser.fileno()
        except (OSError, AttributeError, ValueError):  # io.UnsupportedOperation is an OSError
            self._pump = _ReaderPump(ser, self.label)
            log.debug("%s: no file descriptor; reading through a thread", self.label)

    @property
    def threaded(self) -> bool:
        """True when a reader thread feeds the selector (the port has no file descriptor)."""
        return self._pump is not None

    def fileno(self) -> int:
        if self._pump is not None:
            return self._pump.fileno()
        return int(self._ser.fileno())

    def read(self) -> bytes:
        if self._pump is not None:
            return self._pump.read()
        try:
            n = self._ser.in_waiting
            return bytes(self._ser.read(n or 1))
        except (self._serial_exc, OSError) as exc:
            raise LinkLost(f"{self.label}: device lost ({_short(exc)})") from None

    def write(self, data: bytes) -> None:
        try:
            self._ser.write(data)
            self._ser.flush()
        except (self._serial_exc, OSError) as exc:
            raise LinkLost(f"{self.label}: write failed ({_short(exc)})") from None

    def set_baud(self, baud: int) -> None:
        try:
            self._ser.baudrate = baud
        except (self._serial_exc, OSError, ValueError) as exc:
            raise LinkLost(f"{self.label}: cannot set {baud} baud ({_short(exc)})") from None
        self.baud = baud

    def close(self) -> None:
        pump, self._pump = self._pump, None
        if pump is not None:
            pump.stop()
        try:
            self._ser.close()
        except Exception:  # closing a vanished device must not mask the real error
            pass
        if pump is not None:
            pump.close()


def _open_url(url: str, baud: int, write_timeout: float) -> Any:
    """serial_for_url, with the write timeout only where the handler has one (rfc2217:// has not;
    it refuses one at open, after connecting, so the timeout is set once the port is open)."""
    import serial

    ser = serial.serial_for_url(url, baudrate=baud, timeout=0)
    try:
        ser.write_timeout = write_timeout
    except NotImplementedError:
        ser.write_timeout = None
    return ser


def _short(exc: BaseException) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _serial_open_message(path: str, exc: BaseException) -> str:
    code = getattr(exc, "errno", None)
    if code == errno.ENOENT:
        return f"serial device {path} not found"
    if code in (errno.EACCES, errno.EPERM):
        return f"serial device {path}: permission denied (is the user in the dialout group?)"
    if code in (errno.EBUSY, errno.EAGAIN, errno.EWOULDBLOCK):
        return f"serial device {path} is busy (another program has it open)"
    return f"serial device {path}: cannot open ({_short(exc)})"


class SerialEndpoint(Endpoint):
    def open(self, connect_timeout: float) -> Transport:  # noqa: ARG002 - opening a port does not wait
        a = self.address
        return SerialTransport(a.path, a.baud, url=a.url)


def parse_device(robot: str, baud: int | None = None) -> RobotAddress:
    """A bare device path: /dev/ttyUSB0, ./ttyS0, COM3."""
    if not (robot.startswith("/") or robot.startswith("COM") or robot.startswith(".")):
        raise UsageError(f"robot {robot!r}: expected a serial device path, serial://DEVICE, "
                         f"tcp://HOST:PORT or sim://[SCENARIO]")
    return RobotAddress("serial", robot, kind="serial", path=robot, baud=baud or DEFAULT_BAUD)


def parse_serial(robot: str, baud: int | None = None) -> RobotAddress:
    """serial://DEVICE[?baud=N]."""
    parts = urlsplit(robot)
    path = (parts.netloc + parts.path) or ""
    if not path:
        raise UsageError(f"robot {robot!r}: serial:// needs a device path, e.g. serial:///dev/ttyUSB0")
    b = DEFAULT_BAUD
    query = parse_qs(parts.query)
    for key in query:
        if key != "baud":
            raise UsageError(f"robot {robot!r}: unknown option {key!r} (only baud=N)")
    if "baud" in query:
        try:
            b = int(query["baud"][-1])
        except ValueError:
            raise UsageError(f"robot {robot!r}: baud must be an integer") from None
        if b <= 0:
            raise UsageError(f"robot {robot!r}: baud must be positive")
    return RobotAddress("serial", robot, kind="serial", path=path, baud=baud or b)


def parse_pyserial_url(robot: str, baud: int | None = None) -> RobotAddress:
    """A pyserial URL (spy://, rfc2217://, ...), handed to serial_for_url as it is."""
    scheme = robot.split("://", 1)[0].lower()
    if scheme in REFUSED_SCHEMES:
        raise UsageError(f"robot {robot!r}: {REFUSED_SCHEMES[scheme]}")
    return RobotAddress(scheme, robot, kind="serial", path=robot, baud=baud or DEFAULT_BAUD, url=True)


def serial_endpoint(address: RobotAddress, options: Mapping[str, object]) -> SerialEndpoint:
    no_options(address, options)
    return SerialEndpoint(address)
