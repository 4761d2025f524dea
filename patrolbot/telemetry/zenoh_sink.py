"""Zenoh publisher sink: declared publishers, a liveliness token and queryables for latched streams.

Zenoh keeps no sample for a subscriber that comes later, so the streams published once (`state/info`,
and the map: LATCHED) are also queryables: a `get` on their key answers the latest record (state/info
from the start, the others once their first record is out).

`write()` only appends to a bounded queue (`queue.BoundedQueue`: drop-oldest, counted); a
background thread does the puts, so a dead router or a slow network costs the caller nothing.
`write_many()` queues a cycle's records at once and wakes that thread once; it takes everything
queued per wake-up.
"""

from __future__ import annotations

import logging
import threading
from typing import Any

import zenoh

from ..errors import UnavailableError
from .presence import DRIVER_PROCESSES, check_unique_driver
from .queue import BoundedQueue
from .records import ROOT, Record, check_robot_id
from .zenoh_hub import open_session as open_session  # where every command opens its session

log = logging.getLogger(__name__)

LATCHED = ("viz/map", "viz/map_points")  # besides state/info: published once, answered to a get


class ZenohSink:
    """Publishes records on their topic with encoding `application/json;<schema name>`."""

    def __init__(self, conf: zenoh.Config | None, robot_id: str, process: str = "driver", *,
                 required: bool = False, queue_size: int = 1024, block: bool = False,
                 root: str = ROOT, session: zenoh.Session | None = None,
                 owns_session: bool | None = None) -> None:
        """Open the session now; on failure raise UnavailableError if `required`, else warn and disable.

        `block=True` (replay) waits for queue space and uses CongestionControl.BLOCK so nothing
        is dropped; the default drops the oldest queued record instead. A `session` given is
        not closed by `close()` unless `owns_session=True` (one opened here always is).
        """
        self.robot_id = check_robot_id(robot_id)
        self.root = root
        self.block = block
        self.sent = 0
        self.errors = 0
        self.enabled = False
        self._owns_session = session is None if owns_session is None else owns_session
        self._queue: BoundedQueue[Record] = BoundedQueue(queue_size, block=block)
        self._publishers: dict[str, Any] = {}
        self._latest_info: Record | None = None
        self._latched: dict[str, Record] = {}  # topic -> the latest record of a LATCHED stream
        self._latched_queryables: dict[str, Any] = {}
        self._token = self._queryable = None
        self._thread: threading.Thread | None = None
        self.session: zenoh.Session | None = session
        if self.session is None:
            if conf is None:
                return
            try:
                self.session = open_session(conf)
            except UnavailableError as exc:
                if required:
                    raise
                log.warning("%s; live telemetry disabled, the run goes on", exc)
                return
        base = f"{root}/{self.robot_id}"
        self.token_key = f"{base}/alive/{process}"
        self.info_key = f"{base}/state/info"
        self._latched_keys = frozenset(f"{base}/{stream}" for stream in LATCHED)
        if process in DRIVER_PROCESSES:
            self._refuse_a_second_driver()
        self._token = self.session.liveliness().declare_token(self.token_key)
        self._queryable = self.session.declare_queryable(self.info_key, self._on_info_query)
        self.enabled = True
        self._thread = threading.Thread(target=self._run, name=f"zenoh-sink-{process}", daemon=True)
        self._thread.start()

    def _refuse_a_second_driver(self) -> None:
        """One robot id, one driver: UnavailableError naming the other (our session closed if ours)."""
        assert self.session is not None
        try:
            check_unique_driver(self.session, self.root, self.robot_id)
        except UnavailableError:
            if self._owns_session:
                self.session.close()
            raise

    # -- caller side: never blocks unless block=True --------------------------------------------
    @property
    def dropped(self) -> int:
        """Records dropped because the queue was full (never with block=True)."""
        return self._queue.dropped

    def write(self, record: Record) -> None:
        """Queue a record for publishing (drops the oldest when the queue is full)."""
        if not self.enabled:
            return
        if record.topic == self.info_key:
            self._latest_info = record
        elif record.topic in self._latched_keys:
            self._latched[record.topic] = record
        self._queue.put(record)

    def write_many(self, records: list[Record]) -> None:
        """Queue the records of one cycle, in order (one wake-up of the publishing thread)."""
        if not self.enabled:
            return
        info, latched = self.info_key, self._latched_keys
        for record in records:
            if record.topic == info:
                self._latest_info = record
            elif record.topic in latched:
                self._latched[record.topic] = record
        self._queue.put_many(records)

    # -- background thread ----------------------------------------------------------------------
    def _publisher(self, record: Record) -> Any:
        pub = self._publishers.get(record.topic)
        if pub is None:
            session = self.session
            if session is None:  # the publishing thread is only started with a session
                raise RuntimeError("ZenohSink: no Zenoh session to publish on")
            cc = zenoh.CongestionControl.BLOCK if self.block else zenoh.CongestionControl.DROP
            pub = session.declare_publisher(
                record.topic, encoding=zenoh.Encoding.APPLICATION_JSON.with_schema(record.schema_name),
                congestion_control=cc)
            self._publishers[record.topic] = pub
        return pub

    def _run(self) -> None:
        queue = self._queue
        while batch := queue.take_all():  # everything queued: a cycle's records per wake-up
            for record in batch:
                try:
                    self._publisher(record).put(record.data)
                    self.sent += 1
                    if record.topic in self._latched_keys and record.topic not in self._latched_queryables:
                        self._declare_latched(record.topic)
                except Exception as exc:  # a put failure must not kill the thread
                    self.errors += 1
                    if self.errors == 1:
                        log.warning("zenoh put on %s failed: %s", record.topic, exc)
            queue.done()
        # [] only once closed and drained: the thread ends

    def _on_info_query(self, query: zenoh.Query) -> None:
        rec = self._latest_info
        if rec is None:
            query.reply_err(b"no robot info yet")
        else:
            query.reply(self.info_key, rec.data,
                        encoding=zenoh.Encoding.APPLICATION_JSON.with_schema(rec.schema_name))

    def _declare_latched(self, key: str) -> None:
        """A queryable answering a get on `key` with its latest record (on the publishing thread)."""
        assert self.session is not None

        def answer(query: zenoh.Query) -> None:
            r = self._latched.get(key)
            if r is not None:
                query.reply(key, r.data, encoding=zenoh.Encoding.APPLICATION_JSON.with_schema(r.schema_name))

        self._latched_queryables[key] = self.session.declare_queryable(key, answer)

    def flush(self, timeout: float = 2.0) -> bool:
        """Wait until the queue is empty (True) or `timeout` passes (False)."""
        return not self.enabled or self._queue.join(timeout)

    def close(self, timeout: float = 1.0) -> None:
        """Publish what is queued (bounded by `timeout`), drop the token and close the session."""
        if not self.enabled:
            return
        self.flush(timeout)
        self.enabled = False
        self._queue.close(discard=True)  # what the flush could not send in time is not sent
        if self._thread is not None:
            self._thread.join(timeout)
        for ent in (self._queryable, *self._latched_queryables.values(), self._token,
                    *self._publishers.values()):
            if ent is None:
                continue
            try:
                if ent is not None:
                    ent.undeclare()
            except Exception:
                pass
        if self._owns_session and self.session is not None:
            try:
                self.session.close()
            except Exception as exc:
                log.warning("closing zenoh session: %s", exc)
