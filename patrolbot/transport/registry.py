"""The transport registry: URL scheme -> how to parse that robot string and open its endpoint.

Built in: device paths and `serial://`, `tcp://`, and the pyserial URL schemes. Other schemes
are registered with `register_transport()` or found through the `patrolbot.transports` entry
point group (as python-can finds its interfaces): the application registers `sim://` that way,
so the driver never imports the emulator.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib.metadata import entry_points

from ..errors import UsageError
from .base import Endpoint, RobotAddress
from .serialport import (
    PYSERIAL_SCHEMES,
    REFUSED_SCHEMES,
    parse_device,
    parse_pyserial_url,
    parse_serial,
    serial_endpoint,
)
from .tcp import parse_tcp, tcp_endpoint

log = logging.getLogger("patrolbot.transport")

ENTRY_POINT_GROUP = "patrolbot.transports"

Parser = Callable[[str, int | None], RobotAddress]
EndpointFactory = Callable[[RobotAddress, Mapping[str, object]], Endpoint]


@dataclass(frozen=True)
class TransportScheme:
    """One URL scheme: `parse(robot, baud)` checks the string (UsageError), `endpoint(address,
    options)` makes the endpoint the driver connects through (no I/O until it is opened)."""

    name: str
    parse: Parser
    endpoint: EndpointFactory
    help: str = ""


_SCHEMES: dict[str, TransportScheme] = {}
_entry_points_loaded = False


def register_transport(scheme: TransportScheme, *, replace: bool = False) -> None:
    """Add a scheme; registering a taken name is a UsageError unless `replace`."""
    name = scheme.name.lower()
    if not re.fullmatch(r"[a-z][a-z0-9+.-]*", name):  # RFC 3986 scheme syntax
        raise UsageError(f"transport scheme {scheme.name!r}: not a URL scheme name")
    if name in _SCHEMES and not replace and _SCHEMES[name] is not scheme:
        raise UsageError(f"transport scheme {name!r} is already registered")
    _SCHEMES[name] = scheme


def unregister_transport(name: str) -> None:
    _SCHEMES.pop(name.lower(), None)


def _load_entry_points() -> None:
    """Register the schemes other packages declare (once; an explicit registration wins)."""
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name.lower() in _SCHEMES:
            continue
        try:
            scheme = ep.load()
        except Exception as exc:  # a broken plugin must not break the schemes that work
            log.warning("transport %r (%s) not loaded: %s", ep.name, ep.value, exc)
            continue
        if not isinstance(scheme, TransportScheme) or scheme.name.lower() != ep.name.lower():
            log.warning("transport %r (%s) is not a TransportScheme named %r", ep.name, ep.value, ep.name)
            continue
        register_transport(scheme)


def known_schemes() -> list[str]:
    """Every scheme that can be opened now (built-in, registered, declared by entry points)."""
    _load_entry_points()
    return sorted(_SCHEMES)


def get_scheme(name: str) -> TransportScheme:
    key = name.lower()
    if key not in _SCHEMES:
        _load_entry_points()
    if key not in _SCHEMES:
        raise UsageError(f"unknown robot scheme {name}:// (known: {', '.join(known_schemes())})")
    return _SCHEMES[key]


def parse_robot(robot: str, baud: int | None = None) -> RobotAddress:
    """Parse a robot string; `baud` (e.g. --baud) overrides the string's. UsageError if malformed."""
    s = (robot or "").strip()
    if not s:
        raise UsageError("empty robot string (expected /dev/ttyUSB0, serial://..., tcp://host:port or sim://)")
    if baud is not None and baud <= 0:
        raise UsageError(f"baud must be positive, got {baud}")
    if "://" not in s:
        return parse_device(s, baud)
    name = s.split("://", 1)[0].lower()
    if name in REFUSED_SCHEMES:
        raise UsageError(f"robot {s!r}: {REFUSED_SCHEMES[name]}")
    try:
        scheme = get_scheme(name)
    except UsageError as exc:
        raise UsageError(f"robot {s!r}: {exc}") from None
    return scheme.parse(s, baud)


def open_endpoint(address: RobotAddress, options: Mapping[str, object] | None = None) -> Endpoint:
    """The endpoint for a parsed robot string (transport options go to its scheme, checked there)."""
    return get_scheme(address.scheme).endpoint(address, dict(options or {}))


register_transport(TransportScheme("serial", parse_serial, serial_endpoint,
                                   "serial:///dev/ttyUSB0?baud=38400 (or a bare device path)"))
register_transport(TransportScheme("tcp", parse_tcp, tcp_endpoint, "tcp://HOST:PORT"))
for _name in PYSERIAL_SCHEMES:
    register_transport(TransportScheme(_name, parse_pyserial_url, serial_endpoint,
                                       f"{_name}://... through pyserial's serial_for_url"))
