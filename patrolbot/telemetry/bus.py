"""Fan-out of telemetry records to sinks (python-can's Notifier idea, synchronous).

A control cycle's records go out as one batch (`publish_many`): a sink with `write_many(records)`
gets the list in one call (one lock, one wake-up of a sink thread), any other sink one `write` per
record."""

from __future__ import annotations

import logging
import time
from typing import Any, Protocol

from .records import Record, check_robot_id, encode, new_record, schema_for_stream, topic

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
        self._routes: dict[str, tuple[str, str]] = {}  # stream -> (topic, schema name)

    def add_sink(self, sink: Any) -> None:
        """Attach one more sink (e.g. a logger opened after the robot's identity is known)."""
        self.sinks.append(sink)

    def publish(self, stream: str, payload: dict[str, Any], t_ns: int | None = None) -> Record | None:
        """Encode `payload` for `patrolbot/<robot>/<stream>` and write it to every sink.

        Returns the record, or None if the payload could not be encoded (NaN, non-JSON value).
        """
        record = self._record(stream, payload, time.time_ns() if t_ns is None else t_ns)
        if record is not None:
            self.write(record)
        return record

    def publish_many(self, items: list[tuple[str, dict[str, Any]]], t_ns: int | None = None) -> list[Record]:
        """Encode every (stream, payload) once, all stamped `t_ns`, and write them as one batch.

        Returns the records written (a payload that cannot be encoded is counted and left out)."""
        t = time.time_ns() if t_ns is None else t_ns
        build = self._record
        records = [r for r in (build(stream, payload, t) for stream, payload in items) if r is not None]
        self.write_many(records)
        return records

    def _record(self, stream: str, payload: dict[str, Any], t_ns: int) -> Record | None:
        try:
            route = self._routes.get(stream)
            if route is None:
                route = self._routes[stream] = (topic(self.robot_id, stream), schema_for_stream(stream))
            return new_record(route[0], route[1], encode(payload), t_ns, t_ns)
        except (ValueError, TypeError) as exc:
            self.encode_errors += 1
            if stream not in self._bad_streams:
                self._bad_streams.add(stream)
                log.warning("telemetry %s not published: %s (further errors only counted)", stream, exc)
            return None

    def write(self, record: Record) -> None:
        """Fan an already built record out (isolating each sink)."""
        if self._closed:
            return
        self.published += 1
        for i, sink in enumerate(self.sinks):
            try:
                sink.write(record)
            except Exception as exc:  # isolate: telemetry never breaks the control loop
                self._failed(i, sink, exc)

    def write_many(self, records: list[Record]) -> None:
        """Fan already built records out, in order, as one batch per sink (isolating each sink)."""
        if self._closed or not records:
            return
        self.published += len(records)
        for i, sink in enumerate(self.sinks):
            many = getattr(sink, "write_many", None)
            if many is not None:
                try:
                    many(records)
                except Exception as exc:  # the batch counts as failed writes, as one write each would
                    self._failed(i, sink, exc, len(records))
                continue
            for record in records:
                try:
                    sink.write(record)
                except Exception as exc:
                    self._failed(i, sink, exc)

    def _failed(self, i: int, sink: Any, exc: Exception, n: int = 1) -> None:
        self.failures[i] = self.failures.get(i, 0) + n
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
