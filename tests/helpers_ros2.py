"""A stand-in for a ROS 2 process on rmw_zenoh, written independently of patrolbot.ros2: it sees only
what is on the wire (liveliness tokens, data keys with any type hash, attachments, CDR), and it
can publish Twist the way rmw_zenoh does (node + MP tokens, 33-byte attachments)."""

from __future__ import annotations

import itertools
import struct
import threading
import time
from dataclasses import dataclass
from typing import Any

import zenoh
from helpers_extras import require
from helpers_serve import Emulator, ServingThread, endpoint, free_port, loopback_conf, wait_until

require("ros2")  # a test module importing this helper is skipped, with the reason, without the extra

import xxhash  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)
ATT = struct.Struct("<qqB16s")


def dds(ros_type: str) -> str:
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def key_any_hash(domain: int, fqn: str, ros_type: str) -> str:
    """The data key of a topic with a wildcard where the type hash goes."""
    return f"{domain}/{fqn.strip('/')}/{dds(ros_type)}/*"


@dataclass(frozen=True)
class Entity:
    """One parsed liveliness token (rmw_zenoh's graph cache would see the same)."""

    token: str
    domain: int
    zid: str
    nid: int
    eid: int
    kind: str
    enclave: str
    namespace: str
    node: str
    topic: str | None = None
    type: str | None = None
    hash: str | None = None
    qos: str | None = None

    @property
    def gid(self) -> bytes:
        return xxhash.xxh3_128_intdigest(self.token.encode()).to_bytes(16, "little")


def parse_token(token: str) -> Entity:
    parts = token.split("/")
    assert parts[0] == "@ros2_lv", token
    assert all(parts), f"empty part in {token}"
    unmangle = lambda s: s.replace("%", "/")  # noqa: E731
    common = dict(token=token, domain=int(parts[1]), zid=parts[2], nid=int(parts[3]), eid=int(parts[4]),
                  kind=parts[5], enclave=unmangle(parts[6]), namespace=unmangle(parts[7]), node=parts[8])
    if parts[5] == "NN":
        assert len(parts) == 9, token
        return Entity(**common)
    assert len(parts) >= 13, token
    pkg, kind, _, name = parts[10].split("::")
    return Entity(**common, topic=unmangle(parts[9]), type=f"{pkg}/{kind}/{name.rstrip('_')}", hash=parts[11],
                  qos=parts[12])


def graph(session: zenoh.Session, domain: int = 0, timeout: float = 5.0, want: int = 1) -> list[Entity]:
    """The tokens of `@ros2_lv/<domain>/**` (retried: the first query after opening may see none)."""
    end = time.monotonic() + timeout
    found: list[Entity] = []
    while time.monotonic() < end:
        found = [parse_token(str(r.ok.key_expr)) for r in session.liveliness().get(f"@ros2_lv/{domain}/**",
                                                                                    timeout=2.0) if r.ok]
        if len(found) >= want:
            return found
        time.sleep(0.3)
    return found


@dataclass
class Sample:
    key: str
    seq: int
    source_ns: int
    gid: bytes
    received_ns: int
    msg: Any
    raw: bytes


class Topic:
    """A subscription to one topic, any type hash, keeping every decoded sample."""

    def __init__(self, session: zenoh.Session, fqn: str, ros_type: str, domain: int = 0) -> None:
        self.type = ros_type
        self.samples: list[Sample] = []
        self.errors: list[str] = []
        self._lock = threading.Lock()
        self.sub = session.declare_subscriber(key_any_hash(domain, fqn, ros_type), self._on)

    def _on(self, s: zenoh.Sample) -> None:
        try:
            att = s.attachment.to_bytes()
            assert len(att) == 33, f"attachment of {len(att)} bytes"
            seq, ts, n, g = ATT.unpack(att)
            assert n == 16
            raw = s.payload.to_bytes()
            msg = TS.deserialize_cdr(raw, self.type)
            with self._lock:
                self.samples.append(Sample(str(s.key_expr), seq, ts, g, time.time_ns(), msg, raw))
        except Exception as exc:  # surfaced by the test
            with self._lock:
                self.errors.append(f"{type(exc).__name__}: {exc}")

    def all(self) -> list[Sample]:
        with self._lock:
            return list(self.samples)

    def last(self) -> Sample | None:
        with self._lock:
            return self.samples[-1] if self.samples else None

    def __len__(self) -> int:
        with self._lock:
            return len(self.samples)

    def close(self) -> None:
        self.sub.undeclare()


class TwistPublisher:
    """A ROS 2 node `/teleop/teleop` with a cmd_vel publisher, as rmw_zenoh would declare them."""

    def __init__(self, session: zenoh.Session, fqn: str, stamped: bool = False, domain: int = 0) -> None:
        self.type = "geometry_msgs/msg/TwistStamped" if stamped else "geometry_msgs/msg/Twist"
        zid = str(session.zid())
        h = TS.hash_rihs01(self.type)
        self.key = f"{domain}/{fqn.strip('/')}/{dds(self.type)}/{h}"
        node = f"@ros2_lv/{domain}/{zid}/0/0/NN/%/%teleop/teleop"
        self.token_key = (f"@ros2_lv/{domain}/{zid}/0/1/MP/%/%teleop/teleop/{fqn.replace('/', '%')}/"
                          f"{dds(self.type)}/{h}/::,10:,:,:,,")
        self.gid = xxhash.xxh3_128_intdigest(self.token_key.encode()).to_bytes(16, "little")
        live = session.liveliness()
        self.tokens = [live.declare_token(node), live.declare_token(self.token_key)]
        self.pub = session.declare_publisher(self.key)
        self.seq = itertools.count(1)

    def cdr(self, v: float, w: float) -> bytes:
        T = TS.types
        tw = T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=v, y=0.0, z=0.0),
                                          angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=w))
        if self.type.endswith("Stamped"):
            sec, ns = divmod(time.time_ns(), 1_000_000_000)
            hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=ns),
                                           frame_id="base_link")
            return bytes(TS.serialize_cdr(T[self.type](header=hdr, twist=tw), self.type))
        return bytes(TS.serialize_cdr(tw, self.type))

    def send(self, v: float, w: float = 0.0, *, raw: bytes | None = None,
             attachment: bytes | None | bool = True) -> None:
        payload = self.cdr(v, w) if raw is None else raw
        if attachment is True:
            attachment = ATT.pack(next(self.seq), time.time_ns(), 16, self.gid)
        if attachment is None or attachment is False:
            self.pub.put(payload)
        else:
            self.pub.put(payload, attachment=attachment)

    def close(self) -> None:
        self.pub.undeclare()
        for t in self.tokens:
            t.undeclare()


class Ros2Service(ServingThread):
    """`RobotService` with the ROS 2 extension, serving `url`, its session on a free loopback port."""

    def __init__(self, url: str, ros2: dict[str, Any] | None = None, zconf: zenoh.Config | None = None,
                 **options: Any) -> None:
        from patrolbot.driver.robot import Robot
        from patrolbot.ros2.options import build_ros2_options
        from patrolbot.ros2.service import ros2_extension
        from patrolbot.service import RobotService, ServiceOptions

        self.ep = endpoint(free_port())
        conf = zconf if zconf is not None else loopback_conf(listen=[self.ep])
        conf.insert_json5("timestamping/enabled", "true")
        self.options = build_ros2_options({"enabled": True, **(ros2 or {})})

        def open_robot() -> Robot:
            robot = Robot(url, lockstep=False, auto_reconnect=True, connect_timeout_s=5.0,
                          reconnect_initial_s=0.2, reconnect_max_s=1.0)
            robot.connect()
            return robot

        super().__init__(RobotService(open_robot, ServiceOptions(**options),
                                      zenoh_session=lambda: zenoh.open(conf),
                                      extensions=[ros2_extension(self.options)]), name="test-serve-ros2")
        self.node = self.service.extensions[0]


def ros_session(ep: str | None = None, *, listen: str | None = None, **extra: Any) -> zenoh.Session:
    """A session shaped like an rmw_zenoh one: peer, loopback, no multicast; connecting to `ep`
    or listening on `listen` (standing in for the rmw_zenohd router the driver connects to)."""
    return zenoh.open(loopback_conf(connect=[ep] if ep else None, listen=[listen] if listen else None,
                                    mode="peer", extra=extra or None))


__all__ = ["TS", "Emulator", "Entity", "Ros2Service", "Sample", "Topic", "TwistPublisher", "graph",
           "key_any_hash", "parse_token", "ros_session", "wait_until"]
