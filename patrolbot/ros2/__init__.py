"""ROS 2 without a bridge: the service's own Zenoh session speaks rmw_zenoh (docs/ros2.md).

    from patrolbot.ros2 import require
    require()                                   # UnavailableError naming the extra if missing
    from patrolbot.ros2.options import build_ros2_options
    from patrolbot.ros2.node import Ros2Node
    node = Ros2Node(session, build_ros2_options({"enabled": True}), "emu0001")
    bus.add_sink(node)                          # records in, ROS 2 samples out

Modules: `names` (key expressions, tokens, QoS strings, GIDs, attachments; pure), `options`
(the `ros2:` section), `messages` (rosbags types, CDR, type hashes), `translate` (records ->
messages), `node` (the live node and its cmd_vel subscription), `mcap_ros2` (ros2msg/CDR MCAP
logs), `service` (the hook into `RobotService`). Only `names` and `options` work without the
optional extra `patrolbot[ros2]` (rosbags, xxhash).
"""

from __future__ import annotations

import importlib.util

from ..errors import UnavailableError

EXTRA = "ros2"
REQUIRED = ("rosbags", "xxhash")


def missing() -> list[str]:
    """The distributions of the extra that are not installed."""
    return [name for name in REQUIRED if importlib.util.find_spec(name) is None]


def require() -> None:
    """Raise UnavailableError (exit 69) with the install hint if the ros2 extra is missing."""
    gone = missing()
    if gone:
        raise UnavailableError(f"ROS 2 support needs the optional extra ({', '.join(gone)} not installed): "
                               f"pip install 'patrolbot[{EXTRA}]'")
