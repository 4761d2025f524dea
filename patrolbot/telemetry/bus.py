"""Fan-out of telemetry records to sinks (python-can's Notifier idea, synchronous)."""

from __future__ import annotations

import logging
import time
from typing import Any, Protocol

from .records import Record, check_robot_id, make_record

log = logging.getLogger(__name__)


class Sink(Protocol):
    """Anything with `write(record)` and `close()`."""

    def write(self, record: Record) -> None: ...

    def close(self) -> None: ...


class TelemetryBus:
    """Builds each record once and hands it to every sink; a failing sink never raises here."""

    def __init__(self, robot_id: str, sinks: list[Any] | None = None) -> None:
        self.robot_id = check_robot_id(robot_id)
        self.sinks: list[Any] = list(sinks or [])
        self.published = 0
        self.failures: dict[int, int] = {}  # index of sink -> failed writes
        self._warned: set[int] = set()
        self.encode_errors = 0
        self._bad_streams: set[str] = set()
        self._closed = False

    def add_sink(self, sink: Any) -> None:
        """Attach one more sink (e.g. a logger opened after the robot's identity is known)."""
        self.sinks.append(sink)

    def publish(self, stream: str, payload: dict[str, Any], t_ns: int | None = None) -> Record | None:
        """Encode `payload` for `patrolbot/<robot>/<stream>` and write it to every sink.

        Returns the record, or None if the payload could not be encoded (NaN, non-JSON value).
        """
        try:
            record = make_record(self.robot_id, stream, payload, time.time_ns() if t_ns is None else t_ns)
        except (ValueError, TypeError) as exc:
            self.encode_errors += 1
            if stream not in self._bad_streams:
                self._bad_streams.add(stream)
                log.warning("telemetry %s not published: %s (further errors only counted)", stream, exc)
            return None
        self.write(record)
        return record

    def write(self, record: Record) -> None:
        """Fan an already built record out (isolating each sink)."""
        if self._closed:
            return
        self.published += 1
        for i, sink in enumerate(self.sinks):
            try:
                sink.write(record)
            except Exception as exc:  # isolate: telemetry never breaks the control loop
                self.failures[i] = self.failures.get(i, 0) + 1
                if i not in self._warned:
                    self._warned.add(i)
                    log.warning("telemetry sink %s failed (%s); further failures are only counted",
                                type(sink).__name__, exc)

    @property
    def failed_writes(self) -> int:
        """Total failed sink writes."""
        return sum(self.failures.values())

    def close(self) -> None:
        """Close every sink once (idempotent); errors are logged, not raised."""
        if self._closed:
            return
        self._closed = True
        for sink in self.sinks:
            try:
                sink.close()
            except Exception as exc:
                log.warning("closing telemetry sink %s failed: %s", type(sink).__name__, exc)

    def __enter__(self) -> TelemetryBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
