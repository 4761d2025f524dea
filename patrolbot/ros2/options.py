"""The `ros2:` options (CLI flags and the `ros2:` section of a service config file), strict.

    opts = build_ros2_options({"enabled": True, "domain": 3, "cmd_vel_type": "twist_stamped"})
    opts = build_ros2_options(load_yaml("serve.yaml")["ros2"], "serve.yaml: ros2")

Unknown keys, wrong types and out-of-range values are ConfigErrors naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

from ..config import bounded, build
from ..errors import ConfigError
from .names import MAX_DOMAIN, check_token, domain_from_env, namespace_for_robot, normalize_namespace

# Odometry covariance diagonals (x, y, z, roll, pitch, yaw): constants, not estimates. The planar
# terms are small; z, roll and pitch are not measured by a planar robot and get 1e6 ("unknown"),
# the usual convention of wheeled-robot drivers so that filters ignore them.
POSE_COVARIANCE = (1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2)
TWIST_COVARIANCE = (1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2)
MAX_OFFSET_M = 100.0


def _check_frame(name: str, what: str) -> None:
    if not name or name.startswith("/") or any(c.isspace() for c in name):
        raise ValueError(f"{what} {name!r}: a tf2 frame id is non-empty, without a leading '/' or spaces")


@dataclass(frozen=True)
class StaticTransform:
    """One static transform on /tf_static: child's pose in parent (m, yaw in degrees)."""

    parent: str
    child: str
    x: float = bounded(0.0, min=-MAX_OFFSET_M, max=MAX_OFFSET_M, unit="m")
    y: float = bounded(0.0, min=-MAX_OFFSET_M, max=MAX_OFFSET_M, unit="m")
    z: float = bounded(0.0, min=-MAX_OFFSET_M, max=MAX_OFFSET_M, unit="m")
    yaw_deg: float = bounded(0.0, min=-360.0, max=360.0, unit="deg")

    def __post_init__(self) -> None:
        _check_frame(self.parent, "parent")
        _check_frame(self.child, "child")
        if self.parent == self.child:
            raise ValueError(f"static transform {self.parent} -> {self.child}: parent and child are the same")


@dataclass(frozen=True)
class Ros2Options:
    """How the service appears to ROS 2 (docs/ros2.md)."""

    enabled: bool = False
    domain: int | None = bounded(None, min=0, max=MAX_DOMAIN)  # None: $ROS_DOMAIN_ID, else 0
    namespace: str | None = None  # None: the robot id ('/emu0001')
    node_name: str = "patrolbot"
    cmd_vel_type: Literal["twist", "twist_stamped"] = "twist"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    reference_frame: str = "reference"  # a tracking run's desired pose, on /tf while a run is active
    truth_frame: str = "world"  # `patrolbot sim`: the emulator's world frame of ground_truth
    map_frame: str = "map"  # the map's frame: /map, and map -> odom on /tf where the map pose is known
    sonar_frame: str = "sonar_frame"  # the sonar cloud's frame (RosAria's name); = base_link, on /tf_static
    wheel_joints: tuple[str, str] = ("left_wheel_joint", "right_wheel_joint")
    diagnostics_period_s: float = bounded(1.0, min=0.1, max=60.0, unit="s")
    path_period_s: float = bounded(1.0, min=0.1, max=60.0, unit="s")  # reference_path republished
    pose_covariance: tuple[float, float, float, float, float, float] = bounded(POSE_COVARIANCE, min=0.0)
    twist_covariance: tuple[float, float, float, float, float, float] = bounded(TWIST_COVARIANCE, min=0.0)
    static_transforms: tuple[StaticTransform, ...] = field(
        default=(StaticTransform("base_link", "base_footprint"),))

    def __post_init__(self) -> None:
        if self.namespace is not None:
            object.__setattr__(self, "namespace", normalize_namespace(self.namespace))
        check_token(self.node_name, "node_name")
        for what in ("odom_frame", "base_frame", "reference_frame", "truth_frame", "map_frame",
                     "sonar_frame"):
            _check_frame(getattr(self, what), what)
        if len(set(self.wheel_joints)) != 2 or not all(self.wheel_joints):
            raise ValueError(f"wheel_joints {list(self.wheel_joints)}: two different, non-empty names")
        if self.odom_frame == self.base_frame:
            raise ValueError(f"odom_frame and base_frame are both {self.odom_frame!r}")

    def resolved_domain(self) -> int:
        """The domain id: the option, else ROS_DOMAIN_ID, else 0 (ConfigError for a bad variable)."""
        if self.domain is not None:
            return self.domain
        try:
            return domain_from_env()
        except ValueError as exc:
            raise ConfigError(str(exc)) from None

    def namespace_for(self, robot_id: str) -> str:
        return self.namespace if self.namespace is not None else namespace_for_robot(robot_id)

    def with_changes(self, **changes: Any) -> Ros2Options:
        """A copy with some options changed (validated again)."""
        try:
            return replace(self, **changes)
        except ValueError as exc:
            raise ConfigError(f"ros2: {exc}") from None


def build_ros2_options(data: Any, where: str = "ros2") -> Ros2Options:
    """`Ros2Options` from a mapping (e.g. the `ros2:` section of a YAML file), strictly."""
    return build(Ros2Options, {} if data is None else data, where)
