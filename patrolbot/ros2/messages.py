"""ROS 2 messages from plain values, CDR (de)serialisation and type hashes, all through `rosbags`.

The type definitions, the RIHS01 type hashes and the CDR encoding (XCDR1, little-endian, the
4-byte encapsulation header `00 01 00 00`) are rosbags' (its ROS2_JAZZY store; the hashes used here
are the same in its Kilted and Lyrical stores). Nothing is packed by hand.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

STORE = Stores.ROS2_JAZZY
TS = get_typestore(STORE)
_T: dict[str, Any] = TS.types  # generated classes; typed Any (their constants are class attributes)

ODOMETRY = "nav_msgs/msg/Odometry"
PATH = "nav_msgs/msg/Path"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
JOINT_STATE = "sensor_msgs/msg/JointState"
BATTERY_STATE = "sensor_msgs/msg/BatteryState"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
CLOCK = "rosgraph_msgs/msg/Clock"
POLYGON_STAMPED = "geometry_msgs/msg/PolygonStamped"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
ALL_TYPES = (ODOMETRY, PATH, TF_MESSAGE, JOINT_STATE, BATTERY_STATE, DIAGNOSTIC_ARRAY, POSE_STAMPED,
             TWIST, TWIST_STAMPED, CLOCK, POLYGON_STAMPED, POINT_CLOUD2, OCCUPANCY_GRID)

Time = _T["builtin_interfaces/msg/Time"]
Header = _T["std_msgs/msg/Header"]
Point = _T["geometry_msgs/msg/Point"]
Quaternion = _T["geometry_msgs/msg/Quaternion"]
Vector3 = _T["geometry_msgs/msg/Vector3"]
Pose = _T["geometry_msgs/msg/Pose"]
Twist = _T["geometry_msgs/msg/Twist"]
PoseStamped = _T[POSE_STAMPED]
Transform = _T["geometry_msgs/msg/Transform"]
TransformStamped = _T["geometry_msgs/msg/TransformStamped"]
PoseWithCovariance = _T["geometry_msgs/msg/PoseWithCovariance"]
TwistWithCovariance = _T["geometry_msgs/msg/TwistWithCovariance"]
Odometry = _T[ODOMETRY]
Path = _T[PATH]
TFMessage = _T[TF_MESSAGE]
JointState = _T[JOINT_STATE]
BatteryState = _T[BATTERY_STATE]
DiagnosticArray = _T[DIAGNOSTIC_ARRAY]
DiagnosticStatus = _T["diagnostic_msgs/msg/DiagnosticStatus"]
KeyValue = _T["diagnostic_msgs/msg/KeyValue"]
Clock = _T[CLOCK]
Point32 = _T["geometry_msgs/msg/Point32"]
Polygon = _T["geometry_msgs/msg/Polygon"]
PolygonStamped = _T[POLYGON_STAMPED]
PointCloud2 = _T[POINT_CLOUD2]
PointField = _T["sensor_msgs/msg/PointField"]
OccupancyGrid = _T[OCCUPANCY_GRID]
MapMetaData = _T["nav_msgs/msg/MapMetaData"]

OK, WARN, ERROR, STALE = 0, 1, 2, 3  # DiagnosticStatus levels
_EMPTY_F64 = np.zeros(0, dtype=np.float64)
_EMPTY_F32 = np.zeros(0, dtype=np.float32)


@cache
def type_hash(type_name: str) -> str:
    """'RIHS01_<sha256 hex>' of a message type (REP-2016, as rmw_zenoh puts it in keys and tokens)."""
    return TS.hash_rihs01(type_name)


@cache
def message_definition(type_name: str) -> str:
    """The concatenated .msg text (`ros2msg`, as rosbag2 and Foxglove store it in MCAP schemas)."""
    return TS.generate_msgdef(type_name, ros_version=2)[0]


def serialize(msg: Any) -> bytes:
    """CDR bytes of a message (rosbags returns a memoryview; zenoh wants bytes)."""
    return bytes(TS.serialize_cdr(msg, msg.__msgtype__))


def deserialize(raw: bytes, type_name: str) -> Any:
    return TS.deserialize_cdr(raw, type_name)


# ---- builders --------------------------------------------------------------------------------

def stamp(t_ns: int) -> Any:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nsec)


def header(t_ns: int, frame_id: str) -> Any:
    return Header(stamp=stamp(t_ns), frame_id=frame_id)


def yaw_quaternion(theta: float) -> Any:
    h = 0.5 * float(theta)
    return Quaternion(x=0.0, y=0.0, z=math.sin(h), w=math.cos(h))


def quaternion_yaw(q: Any) -> float:
    """The yaw of a quaternion (any rotation; planar ones exactly)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose2d(x: float, y: float, theta: float, z: float = 0.0) -> Any:
    return Pose(position=Point(x=float(x), y=float(y), z=float(z)), orientation=yaw_quaternion(theta))


def covariance(diagonal: tuple[float, ...]) -> np.ndarray:
    c = np.zeros(36, dtype=np.float64)
    c[::7] = diagonal
    return c


def odometry(t_ns: int, frame_id: str, child_frame_id: str, x: float, y: float, theta: float, v: float,
             w: float, pose_cov: np.ndarray, twist_cov: np.ndarray) -> Any:
    """nav_msgs/Odometry: pose in `frame_id`, twist (v forward, w about z) in `child_frame_id`."""
    return Odometry(
        header=header(t_ns, frame_id), child_frame_id=child_frame_id,
        pose=PoseWithCovariance(pose=pose2d(x, y, theta), covariance=pose_cov),
        twist=TwistWithCovariance(twist=Twist(linear=Vector3(x=float(v), y=0.0, z=0.0),
                                              angular=Vector3(x=0.0, y=0.0, z=float(w))),
                                  covariance=twist_cov))


def transform(t_ns: int, parent: str, child: str, x: float, y: float, theta: float, z: float = 0.0) -> Any:
    return TransformStamped(header=header(t_ns, parent), child_frame_id=child,
                            transform=Transform(translation=Vector3(x=float(x), y=float(y), z=float(z)),
                                                rotation=yaw_quaternion(theta)))


def tf_message(transforms: list[Any]) -> Any:
    return TFMessage(transforms=transforms)


def joint_state(t_ns: int, frame_id: str, names: list[str], position: list[float] | None,
                velocity: list[float] | None) -> Any:
    return JointState(header=header(t_ns, frame_id), name=list(names),
                      position=_EMPTY_F64 if position is None else np.asarray(position, dtype=np.float64),
                      velocity=_EMPTY_F64 if velocity is None else np.asarray(velocity, dtype=np.float64),
                      effort=_EMPTY_F64)


def battery_state(t_ns: int, frame_id: str, voltage: float, percentage: float, status: int,
                  technology: int, serial_number: str = "") -> Any:
    """sensor_msgs/BatteryState: what is not measured is NaN (as the message defines)."""
    nan = float("nan")
    return BatteryState(
        header=header(t_ns, frame_id), voltage=float(voltage), temperature=nan, current=nan, charge=nan,
        capacity=nan, design_capacity=nan, percentage=float(percentage), power_supply_status=int(status),
        power_supply_health=BatteryState.POWER_SUPPLY_HEALTH_UNKNOWN,
        power_supply_technology=int(technology), present=True, cell_voltage=_EMPTY_F32,
        cell_temperature=_EMPTY_F32, location="", serial_number=serial_number)


def diagnostic_status(level: int, name: str, message: str, hardware_id: str,
                      values: dict[str, Any]) -> Any:
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=str(k), value=_value_text(v)) for k, v in values.items()])


def diagnostic_array(t_ns: int, statuses: list[Any]) -> Any:
    return DiagnosticArray(header=header(t_ns, ""), status=statuses)


def pose_stamped(t_ns: int, frame_id: str, x: float, y: float, theta: float) -> Any:
    return PoseStamped(header=header(t_ns, frame_id), pose=pose2d(x, y, theta))


def polygon_stamped(t_ns: int, frame_id: str, points: list[tuple[float, float]]) -> Any:
    """geometry_msgs/PolygonStamped: a planar polygon (m) in `frame_id` (a robot's footprint)."""
    return PolygonStamped(header=header(t_ns, frame_id), polygon=Polygon(
        points=[Point32(x=float(x), y=float(y), z=0.0) for x, y in points]))


def clock(t_ns: int) -> Any:
    """rosgraph_msgs/Clock: the time a replay stands at (for nodes with use_sim_time)."""
    return Clock(clock=stamp(t_ns))


def path(t_ns: int, frame_id: str, poses: list[Any]) -> Any:
    return Path(header=header(t_ns, frame_id), poses=poses)


def point_cloud_xyz(t_ns: int, frame_id: str, points: list[tuple[float, float, float]]) -> Any:
    """sensor_msgs/PointCloud2 of x, y, z (float32, little-endian, 12 bytes a point, one row): the
    layout ROS's PointCloud -> PointCloud2 conversion gives (RosAria's sonar_pointcloud2)."""
    xyz = np.asarray(points, dtype="<f4").reshape(-1, 3)
    n = len(xyz)
    fields = [PointField(name=k, offset=4 * i, datatype=PointField.FLOAT32, count=1)
              for i, k in enumerate("xyz")]
    return PointCloud2(header=header(t_ns, frame_id), height=1, width=n, fields=fields, is_bigendian=False,
                       point_step=12, row_step=12 * n, data=np.frombuffer(xyz.tobytes(), dtype=np.uint8),
                       is_dense=False)


def occupancy_grid(t_ns: int, frame_id: str, resolution: float, width: int, height: int,
                   origin: tuple[float, float], cells: np.ndarray) -> Any:
    """nav_msgs/OccupancyGrid: `cells` int8 row-major from the origin cell (0 free, 100 occupied)."""
    info = MapMetaData(map_load_time=stamp(t_ns), resolution=float(resolution), width=int(width),
                       height=int(height), origin=pose2d(origin[0], origin[1], 0.0))
    return OccupancyGrid(header=header(t_ns, frame_id), info=info,
                         data=np.ascontiguousarray(cells, dtype=np.int8).reshape(-1))


def twist(v: float, w: float, vy: float = 0.0) -> Any:
    return Twist(linear=Vector3(x=float(v), y=float(vy), z=0.0), angular=Vector3(x=0.0, y=0.0, z=float(w)))


def twist_stamped(t_ns: int, frame_id: str, v: float, w: float) -> Any:
    return _T[TWIST_STAMPED](header=header(t_ns, frame_id), twist=twist(v, w))


def _value_text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)
