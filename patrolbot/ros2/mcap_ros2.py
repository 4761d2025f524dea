"""An MCAP log of the ROS 2 topics: ros2msg schemas, CDR messages, the MCAP `ros2` profile.

`ros2 bag info/play FILE.mcap` (rosbag2_storage_mcap) and Foxglove read such files as ROS 2 data:
channel topic = the fully qualified ROS name, schema name `pkg/msg/Type` with encoding `ros2msg`
(the concatenated .msg text), message encoding `cdr`, and the channel's `offered_qos_profiles`.
The messages are exactly what the live node publishes (the same `translate.Translator`).
Like the JSON log, the file is written as `FILE.mcap.active` and renamed when finished.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from ..interrupts import held
from ..telemetry.mcap_log import CHUNK_LIMIT, LIBRARY, MESSAGE_OVERHEAD, finish_active, open_active
from . import messages as m
from .names import BEST_EFFORT, INFINITE, KEEP_ALL, TRANSIENT_LOCAL, Qos
from .options import Ros2Options
from .translate import DRIVER, ENDPOINTS, Translator

log = logging.getLogger(__name__)

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"


def offered_qos_profiles(qos: Qos) -> str:
    """The channel metadata rosbag2 writes (bag format 9: policy names, durations as sec/nsec)."""
    def dur(d: tuple[int, int]) -> dict[str, int]:
        return {"sec": d[0], "nsec": d[1]}

    profile = {
        "history": "keep_all" if qos.history == KEEP_ALL else "keep_last",
        "depth": qos.depth,
        "reliability": "best_effort" if qos.reliability == BEST_EFFORT else "reliable",
        "durability": "transient_local" if qos.durability == TRANSIENT_LOCAL else "volatile",
        "deadline": dur(qos.deadline), "lifespan": dur(qos.lifespan),
        "liveliness": "automatic", "liveliness_lease_duration": dur(qos.lease if qos.lease else INFINITE),
        "avoid_ros_namespace_conventions": False,
    }
    return yaml.safe_dump([profile], default_flow_style=False, sort_keys=False).strip()


class Ros2McapLogger:
    """A telemetry sink writing the ROS 2 topics of `endpoints` to an MCAP file (thread-safe).

    As in the JSON `McapLogger`, every call into the mcap Writer runs in `interrupts.held()`, so a
    SIGINT/SIGTERM raised by the CLI's handler never stops a record half-written.
    """

    def __init__(self, path: str | os.PathLike[str], options: Ros2Options, robot_id: str, *,
                 endpoints: Iterable[str] = DRIVER, truth_frame: str | None = None,
                 chunk_limit: int = CHUNK_LIMIT, flush_interval_s: float | None = 1.0) -> None:
        self.path, self.active_path, self._file = open_active(path)
        self.translator = Translator(options, robot_id, endpoints=endpoints, truth_frame=truth_frame)
        self.namespace = self.translator.namespace
        self.chunk_limit = chunk_limit
        self.flush_interval_ns = None if flush_interval_s is None else int(flush_interval_s * 1e9)
        self.messages = 0
        self.errors = 0
        self._lock = threading.Lock()
        self._closed = False
        self._static_done = False
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._pending = 0
        self._last_flush = time.monotonic_ns()
        self._writer = Writer(self._file, chunk_size=chunk_limit, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._writer.add_metadata("patrolbot", {"robot_id": robot_id, "namespace": self.namespace,
                                                "node": options.node_name,
                                                "domain": str(options.resolved_domain())})

    def _channel(self, ep_id: str) -> int:
        cid = self._channels.get(ep_id)
        if cid is None:
            ep = ENDPOINTS[ep_id]
            sid = self._schemas.get(ep.type)
            if sid is None:
                text = m.message_definition(ep.type).encode()
                sid = self._writer.register_schema(ep.type, SCHEMA_ENCODING, text)
                self._schemas[ep.type] = sid
                self._pending += len(text) + 64
            topic = ep.fqn(self.namespace)
            cid = self._writer.register_channel(topic, MESSAGE_ENCODING, sid,
                                                {"offered_qos_profiles": offered_qos_profiles(ep.qos)})
            self._channels[ep_id] = cid
            self._pending += len(topic) + 256
        return cid

    def write(self, record: Any) -> None:
        """Convert one telemetry record and add the resulting ROS 2 messages."""
        with held(), self._lock:
            if self._closed:
                return
            try:
                outs = self.translator.feed(record)
                if not self._static_done:
                    self._static_done = True
                    outs = self.translator.static_messages(record.log_time_ns) + outs
                for ep_id, msg in outs:
                    self._add(ep_id, msg, record.log_time_ns, record.publish_time_ns)
            except (KeyError, TypeError, ValueError) as exc:  # a record this version cannot convert
                self.errors += 1
                if self.errors == 1:
                    log.warning("ROS 2 log: %s not converted (%s: %s)", record.topic, type(exc).__name__, exc)

    def _add(self, ep_id: str, msg: Any, log_ns: int, pub_ns: int) -> None:
        data = m.serialize(msg)
        size = len(data) + MESSAGE_OVERHEAD
        if self._pending and self._pending + size + 256 > self.chunk_limit:
            self._flush_chunk()
        cid = self._channel(ep_id)
        seq = self._seq.get(ep_id, 0) + 1
        self._seq[ep_id] = seq
        self._writer.add_message(cid, log_ns, data, pub_ns, sequence=seq & 0xFFFFFFFF)
        self.messages += 1
        self._pending += size
        interval = self.flush_interval_ns
        if interval is not None and time.monotonic_ns() - self._last_flush > interval:
            self._flush_chunk()

    def _flush_chunk(self) -> None:
        self._writer.flush()
        self._pending = 0
        self._last_flush = time.monotonic_ns()

    def close(self) -> None:
        """Finish the file and give it its final name (idempotent)."""
        with held(), self._lock:
            if self._closed:
                return
            self._closed = True
            finish_active(self._writer.finish, self._file, self.active_path, self.path)

    def __enter__(self) -> Ros2McapLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def is_ros2_log(path: str | os.PathLike[str]) -> bool:
    """True if the (finished) MCAP file has ros2msg schemas, i.e. it is not a patrolbot JSON log."""
    try:
        with open(Path(path), "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:
        return False
    return summary is not None and any(s.encoding == SCHEMA_ENCODING for s in summary.schemas.values())
