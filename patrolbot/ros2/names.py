"""rmw_zenoh wire names, pure: data key expressions, liveliness tokens, QoS strings, GIDs, attachments.

The formats are those of rmw_zenoh_cpp (Jazzy 0.2.x, Kilted 0.6.x; Lyrical and Rolling write the
same for ordinary messages), as summarised in ../shared/docs/ros2-zenoh-notes.md:

    data key  <domain>/<fully qualified topic, no leading or trailing "/">/<dds type>/<RIHS01 hash>
    node      @ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<node>
    entity    @ros2_lv/<domain>/<zid>/<nid>/<eid>/<MP|MS>/<enclave>/<namespace>/<node>/<topic>/<type>/
              <hash>/<qos>    (one key; wrapped here)

Inside tokens every "/" of a name becomes "%" (the root namespace and the default enclave are
"%"). The attachment of every sample is 33 bytes: int64 sequence number, int64 source timestamp
(ns since the UNIX epoch), then the 16-byte GID as a sequence (a length byte 0x10 first).
"""

from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass

ADMIN = "@ros2_lv"
MAX_DOMAIN = 232  # ROS_DOMAIN_ID range (DDS port arithmetic); rmw_zenoh itself accepts any integer
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
ATTACHMENT = struct.Struct("<qqB16s")  # 33 bytes
ATTACHMENT_SIZE = ATTACHMENT.size
_TOKEN_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


# ---- ROS names -------------------------------------------------------------------------------

def check_token(token: str, what: str) -> str:
    """One ROS name token: letters, digits and '_', not starting with a digit (rcl's rules)."""
    if not _TOKEN_RE.match(token) or "__" in token:
        raise ValueError(f"{what} {token!r}: a ROS name token is letters, digits and '_', not starting "
                         "with a digit and without '__'")
    return token


def normalize_namespace(ns: str) -> str:
    """'/a/b', 'a/b' or 'a/b/' -> '/a/b'; '' or '/' -> '/'. ValueError for an invalid name."""
    text = ns.strip()
    if text in ("", "/"):
        return "/"
    if "//" in text:
        raise ValueError(f"namespace {ns!r}: empty name token ('//')")
    tokens = text.strip("/").split("/")
    for t in tokens:
        check_token(t, f"namespace {ns!r}: token")
    return "/" + "/".join(tokens)


def namespace_for_robot(robot_id: str) -> str:
    """The default namespace: the robot id made a valid ROS token ('-' -> '_', 'r' before a digit)."""
    token = re.sub(r"[^A-Za-z0-9_]", "_", robot_id)
    token = re.sub(r"_+", "_", token).strip("_") or "robot"
    if token[0].isdigit():
        token = "r" + token
    return "/" + token


def resolve(namespace: str, name: str) -> str:
    """Fully qualified topic name: absolute names stay, relative ones go under the namespace."""
    if name.startswith("/"):
        return name
    return f"/{name}" if namespace == "/" else f"{namespace}/{name}"


def mangle(name: str) -> str:
    """rmw_zenoh's mangle_name: every '/' becomes '%'."""
    return name.replace("/", "%")


def demangle(name: str) -> str:
    return name.replace("%", "/")


def dds_type(ros_type: str) -> str:
    """'nav_msgs/msg/Odometry' -> 'nav_msgs::msg::dds_::Odometry_'."""
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def ros_type(dds: str) -> str:
    """The inverse of dds_type ('nav_msgs::msg::dds_::Odometry_' -> 'nav_msgs/msg/Odometry')."""
    pkg, kind, _, name = dds.split("::")
    return f"{pkg}/{kind}/{name.rstrip('_')}"


def data_key(domain: int, fqn: str, type_name: str, type_hash: str) -> str:
    """The key expression samples of `fqn` travel on (no mangling; hash as 'RIHS01_<hex>')."""
    return f"{domain}/{fqn.strip('/')}/{dds_type(type_name)}/{type_hash}"


def domain_from_env(environ: dict[str, str] | None = None) -> int:
    """ROS_DOMAIN_ID as rmw reads it (unset or empty: 0). ValueError if it is not 0..232."""
    env = os.environ if environ is None else environ
    raw = env.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    if not raw.isdigit() or int(raw) > MAX_DOMAIN:
        raise ValueError(f"ROS_DOMAIN_ID={raw!r}: expected an integer 0..{MAX_DOMAIN}")
    return int(raw)


# ---- QoS -------------------------------------------------------------------------------------

# rmw/types.h enum values
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2
AUTOMATIC, MANUAL_BY_TOPIC = 1, 3
INFINITE = (9223372036, 854775807)  # RMW_DURATION_INFINITE as {sec, nsec}
RMW_DEFAULT_DEPTH = 42  # rmw_zenoh's depth for "system default" (written as an empty field)


@dataclass(frozen=True)
class Qos:
    """A QoS profile as rmw_zenoh writes it into tokens (durations in (sec, nsec))."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 10
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: int = AUTOMATIC
    lease: tuple[int, int] = INFINITE

    def keyexpr(self) -> str:
        """qos_to_keyexpr: every field equal to rmw_zenoh's default is left empty."""
        def f(v: int, default: int) -> str:
            return "" if v == default else str(v)

        def d(v: tuple[int, int]) -> str:
            return ",".join(("", "") if v == INFINITE else (str(v[0]), str(v[1])))

        depth = "" if self.history == KEEP_ALL or self.depth in (0, RMW_DEFAULT_DEPTH) else str(self.depth)
        return (f"{f(self.reliability, RELIABLE)}:{f(self.durability, VOLATILE)}:"
                f"{f(self.history, KEEP_LAST)},{depth}:{d(self.deadline)}:{d(self.lifespan)}:"
                f"{f(self.liveliness, AUTOMATIC)},{d(self.lease)}")

    @property
    def best_effort(self) -> bool:
        return self.reliability == BEST_EFFORT

    @property
    def transient_local(self) -> bool:
        return self.durability == TRANSIENT_LOCAL


QOS_DEFAULT = Qos()  # rclcpp QoS(10): reliable, volatile, keep last 10
QOS_SENSOR_DATA = Qos(reliability=BEST_EFFORT, depth=5)  # rclcpp SensorDataQoS()
QOS_TF = Qos(depth=100)  # tf2 DynamicBroadcasterQoS
QOS_LATCHED = Qos(durability=TRANSIENT_LOCAL, depth=1)  # tf2 StaticBroadcasterQoS, latched topics
QOS_CLOCK = Qos(reliability=BEST_EFFORT, depth=1)  # rclcpp ClockQoS (sensor data, keep last 1)


# ---- tokens, GIDs, attachments ---------------------------------------------------------------

def node_token(domain: int, zid: str, nid: int, namespace: str, node: str, enclave: str = "/") -> str:
    return f"{ADMIN}/{domain}/{zid}/{nid}/{nid}/{NODE}/{mangle(enclave)}/{mangle(namespace)}/{node}"


def entity_token(domain: int, zid: str, nid: int, eid: int, kind: str, namespace: str, node: str,
                 fqn: str, type_name: str, type_hash: str, qos: Qos, enclave: str = "/") -> str:
    if kind not in (PUBLISHER, SUBSCRIPTION):
        raise ValueError(f"entity kind {kind!r}: expected {PUBLISHER} or {SUBSCRIPTION}")
    return (f"{ADMIN}/{domain}/{zid}/{nid}/{eid}/{kind}/{mangle(enclave)}/{mangle(namespace)}/{node}/"
            f"{mangle(fqn)}/{dds_type(type_name)}/{type_hash}/{qos.keyexpr()}")


def gid(token: str) -> bytes:
    """The entity GID rmw_zenoh derives from its token: XXH3-128 (seed 0), low 64 bits first, LE."""
    import xxhash

    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(16, "little")


def attachment(seq: int, source_ns: int, gid16: bytes) -> bytes:
    """The 33-byte attachment (zenoh-cpp ext::Serializer of int64, int64, std::array<uint8_t,16>)."""
    return ATTACHMENT.pack(seq, source_ns, 16, gid16)


def parse_attachment(raw: bytes | None) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp ns, GID) of a 33-byte attachment; ValueError otherwise."""
    if raw is None:
        raise ValueError("no attachment (rmw_zenoh drops such samples)")
    if len(raw) != ATTACHMENT_SIZE:
        raise ValueError(f"attachment of {len(raw)} bytes (rmw_zenoh writes {ATTACHMENT_SIZE})")
    seq, ts, n, g = ATTACHMENT.unpack(raw)
    if n != 16:
        raise ValueError(f"attachment GID length {n} (expected 16)")
    return seq, ts, g
