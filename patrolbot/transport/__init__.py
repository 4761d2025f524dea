"""Byte transports chosen by one robot string, through a registry keyed by URL scheme.

Robot strings: `/dev/ttyUSB0`, `serial:///dev/ttyUSB0?baud=38400`, `tcp://host:port`, pyserial
URLs (`spy://`, `rfc2217://`, `alt://`, `hwgrep://`, `cp2110://`), and whatever is registered
(`sim://` by the application). `loop://` is refused: it can never be a robot.

    address = parse_robot("tcp://127.0.0.1:8101")      # UsageError when malformed
    endpoint = open_endpoint(address)                  # no I/O yet
    endpoint.start(); transport = endpoint.open(3.0)   # ... endpoint.close()
"""

from .base import BAUD_RATES, DEFAULT_BAUD, Endpoint, RobotAddress, Transport
from .registry import (
    ENTRY_POINT_GROUP,
    TransportScheme,
    get_scheme,
    known_schemes,
    open_endpoint,
    parse_robot,
    register_transport,
    unregister_transport,
)
from .serialport import SerialTransport
from .tcp import TcpEndpoint, TcpTransport

__all__ = ["BAUD_RATES", "DEFAULT_BAUD", "ENTRY_POINT_GROUP", "Endpoint", "RobotAddress", "SerialTransport",
           "TcpEndpoint", "TcpTransport", "Transport", "TransportScheme", "get_scheme", "known_schemes",
           "open_endpoint", "parse_robot", "register_transport", "unregister_transport"]
