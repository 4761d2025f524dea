"""The Foxglove live view: a telemetry sink serving every record on a Foxglove WebSocket server.

Uses the official `foxglove-sdk` (optional extra `patrolbot[foxglove]`, imported only here and
only when a live view is asked for). Each topic becomes one generic JSON channel with the same
schema name and schema bytes the MCAP writer registers, and `log()` gets the record's bytes and
log time as they are: the live view, Zenoh and the MCAP log carry identical messages, so one
layout (`patrolbot.app.foxglove_layout`) serves a live robot and a log file.

What it costs the caller: `write()` is a dict lookup and the SDK's `log()`, which drops the
message at once when nobody is subscribed and otherwise queues it for each client (a full
queue drops the oldest message; the control loop never waits for a viewer). Static topics
(the robot body, the reference path, the robot info, the run summary, the map, the bumpers) are
re-sent to a client when it subscribes, so a late viewer sees them at once.

Security: no authentication in the protocol, read-only (no client capabilities), 127.0.0.1 by
default; view a robot remotely through `ssh -L 8765:127.0.0.1:8765 robot`.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Any

from ..errors import MissingDependency, UnavailableError, UsageError
from .records import Record
from .schemas import SCHEMA_NAMES, schema_bytes

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
EXTRA_HINT = "pip install 'patrolbot[foxglove]'"
LATCHED = ("viz/robot", "viz/reference_path", "viz/actual_path", "viz/truth_path", "state/info",
           "control/summary", "control/trajectory", "viz/map", "viz/map_points", "viz/bumpers")


@dataclass(frozen=True)
class Endpoint:
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


def parse_endpoint(text: str, option: str = "--foxglove") -> Endpoint:
    """`[HOST:]PORT` -> Endpoint (host 127.0.0.1 when omitted; port 0 = any free port)."""
    host, sep, port_s = str(text).strip().rpartition(":")
    if not sep:
        host = DEFAULT_HOST
    host = host.strip("[]") or DEFAULT_HOST
    try:
        port = int(port_s)
    except ValueError:
        raise UsageError(f"{option} {text!r}: expected [HOST:]PORT, e.g. 8765 or 0.0.0.0:8765") from None
    if not 0 <= port <= 65535:
        raise UsageError(f"{option} {text!r}: port must be 0..65535")
    return Endpoint(host, port)


def import_sdk() -> Any:
    """The `foxglove` module, or a one-line MissingDependency naming the extra to install."""
    try:
        import foxglove
    except ImportError:
        raise MissingDependency(f"the Foxglove live view needs the optional extra: {EXTRA_HINT}") from None
    return foxglove


class FoxgloveSink:
    """Serves records to Foxglove clients; `write(record)` never blocks and never raises."""

    def __init__(self, endpoint: Endpoint | str | int = DEFAULT_PORT, *, name: str = "patrolbot",
                 message_backlog_size: int = 1024) -> None:
        """Start the server now: UnavailableError (exit 69) when the port is taken or the address
        cannot be used; MissingDependency when foxglove-sdk is not installed."""
        if not isinstance(endpoint, Endpoint):
            endpoint = parse_endpoint(str(endpoint))
        fg = import_sdk()
        self._fg = fg
        self.context = fg.Context()
        self.channels: dict[str, Any] = {}
        self.logged = 0
        self.errors = 0
        self.resent = 0
        self._latest: dict[str, Record] = {}
        self._lock = threading.Lock()
        self._closed = False
        listener = _listener(fg, self)
        try:
            self.server = fg.start_server(name=name, host=endpoint.host, port=endpoint.port,
                                          context=self.context, server_listener=listener,
                                          message_backlog_size=message_backlog_size)
        except (RuntimeError, OSError, ValueError) as exc:
            raise UnavailableError(_bind_message(endpoint, exc)) from None
        self.host = endpoint.host
        self.port = int(self.server.port)

    @property
    def url(self) -> str:
        """ws://HOST:PORT, what Foxglove's "Open connection" → "Foxglove WebSocket" takes."""
        return f"ws://{self.host}:{self.port}"

    def app_url(self) -> str:
        """A link that opens the Foxglove app connected to this server."""
        try:
            return str(self.server.app_url())
        except Exception:  # older SDKs: the plain URL is enough
            return self.url

    def _channel(self, record: Record) -> Any:
        ch = self.channels.get(record.topic)
        if ch is None:
            with self._lock:
                ch = self.channels.get(record.topic)
                if ch is None:
                    data = schema_bytes(record.schema_name) if record.schema_name in SCHEMA_NAMES else b""
                    ch = self._fg.Channel(record.topic, message_encoding="json", context=self.context,
                                          schema=self._fg.Schema(name=record.schema_name,
                                                                 encoding="jsonschema", data=data))
                    self.channels[record.topic] = ch
        return ch

    def write(self, record: Record) -> None:
        """Hand one record to the server (dropped at once when no client subscribes to it)."""
        if self._closed:
            return
        try:
            if record.topic.split("/", 2)[-1] in LATCHED:
                self._latest[record.topic] = record
            self._channel(record).log(record.data, log_time=record.log_time_ns)
            self.logged += 1
        except Exception as exc:  # the view is optional: count, warn once, never raise into the loop
            self.errors += 1
            if self.errors == 1:
                log.warning("foxglove live view: %s on %s (further errors only counted)", exc, record.topic)

    def _on_subscribe(self, topic: str) -> None:
        """A client subscribed to `topic`: give it the latest static message right away."""
        r = self._latest.get(topic)
        ch = self.channels.get(topic)
        if r is None or ch is None or self._closed:
            return
        try:
            ch.log(r.data, log_time=r.log_time_ns)
            self.resent += 1
        except Exception:
            pass

    def close(self) -> None:
        """Stop the server (clients are disconnected); idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self.server.stop()
        except Exception as exc:
            log.warning("stopping the foxglove server: %s", exc)


def _listener(fg: Any, sink: FoxgloveSink) -> Any:
    """A foxglove ServerListener (the SDK's no-op methods) re-sending static topics on subscribe."""

    class Listener(fg.ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:  # noqa: ARG002 - on an SDK thread
            topic = getattr(channel, "topic", None)
            if topic:
                sink._on_subscribe(topic)

    return Listener()


def _bind_message(endpoint: Endpoint, exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    if "in use" in text.lower():
        why = "address already in use"
    elif "assign requested address" in text.lower() or "not available" in text.lower():
        why = "no such local address"
    else:
        why = text.removeprefix("FoxgloveError: ")
    return (f"foxglove live view: cannot listen on {endpoint} ({why}); choose another port with "
            f"--foxglove [HOST:]PORT")


__all__ = ["DEFAULT_PORT", "Endpoint", "FoxgloveSink", "import_sdk", "parse_endpoint"]
