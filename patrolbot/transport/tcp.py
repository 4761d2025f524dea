"""`tcp://HOST:PORT`: a TCP socket with TCP_NODELAY (any ARCOS server: the emulator, MobileSim)."""

from __future__ import annotations

import socket
from collections.abc import Mapping
from urllib.parse import urlsplit

from ..errors import LinkLost, NotConnected, UnavailableError, UsageError
from .base import Endpoint, RobotAddress, no_options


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
            raise NotConnected(f"{self.label}: closed")
        return self._sock.fileno()

    def read(self) -> bytes:
        if self._sock is None:
            raise NotConnected(f"{self.label}: closed")
        try:
            data = self._sock.recv(65536)
        except (BlockingIOError, TimeoutError, InterruptedError):
            return b""
        except OSError as exc:
            raise LinkLost(f"{self.label}: connection lost ({exc.strerror or exc})") from None
        if not data:
            raise LinkLost(f"{self.label}: connection closed by the robot")
        return data

    def write(self, data: bytes) -> None:
        if self._sock is None:
            raise NotConnected(f"{self.label}: closed")
        try:
            self._sock.sendall(data)
        except OSError as exc:
            raise LinkLost(f"{self.label}: write failed ({exc.strerror or exc})") from None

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


class TcpEndpoint(Endpoint):
    reopen_after_stale_close = True

    def open(self, connect_timeout: float) -> TcpTransport:
        return TcpTransport(self.address.host, self.address.port, connect_timeout=connect_timeout)


def parse_tcp(robot: str, baud: int | None = None) -> RobotAddress:  # noqa: ARG001 - no baud on TCP
    parts = urlsplit(robot)
    try:
        port = parts.port
    except ValueError:
        raise UsageError(f"robot {robot!r}: port must be a number 1-65535") from None
    if not parts.hostname or port is None or not 0 < port < 65536:
        raise UsageError(f"robot {robot!r}: expected tcp://HOST:PORT")
    return RobotAddress("tcp", robot, kind="tcp", host=parts.hostname, port=port)


def tcp_endpoint(address: RobotAddress, options: Mapping[str, object]) -> TcpEndpoint:
    no_options(address, options)
    return TcpEndpoint(address)
