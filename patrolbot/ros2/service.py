"""The hook between `RobotService` (patrolbot serve) and ROS 2: one extension, same Zenoh session.

    RobotService(open_robot, options, zenoh_session=..., extensions=[ros2_extension(ros2_options)])

The node publishes what the service publishes; its cmd_vel samples become `cmd/vel` commands of
the service, so they go through the same parsing, limits, refusal counters, audit trail and the
cmd/vel watchdog (the robot stops `--cmd-timeout` after the last accepted sample).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from typing import Any

from ..errors import UnavailableError
from ..telemetry import records as rec
from .options import Ros2Options

SERVE_ENDPOINTS = ("odom", "tf", "tf_static", "battery_state", "joint_states", "diagnostics", "footprint",
                   "sonar", "reference_path", "tracking_error")  # cmd/run makes tracking runs possible


def _with_map(service: Any, endpoints: tuple[str, ...]) -> tuple[str, ...]:
    """`endpoints`, and /map when the service's robot is in a map (serve sim:// --map)."""
    world = getattr(service.publisher, "world", None)
    return (*endpoints, "map") if getattr(world, "map", None) is not None and "map" not in endpoints \
        else endpoints


class ServiceCommands:
    """`node.CommandTarget` backed by `RobotService.handle` (cmd/vel) and `RobotService.reject`."""

    def __init__(self, service: Any) -> None:
        self.service = service

    def velocity(self, v: float, w: float) -> tuple[bool, str | None, str | None]:
        key = rec.topic(self.service.robot_id or "", "cmd/vel")
        ack = self.service.handle(key, json.dumps({"v": v, "w": w}).encode())
        return ack.ok, ack.kind, ack.reason

    def refuse(self, kind: str, reason: str) -> None:
        self.service.reject("vel", kind, reason)


def ros2_extension(options: Ros2Options, *, endpoints: Iterable[str] = SERVE_ENDPOINTS,
                   cmd_vel: bool = True) -> Callable[[Any], Any]:
    """A `RobotService` extension that adds the ROS 2 node to the service's bus and session."""
    endpoints = tuple(endpoints)

    def attach(service: Any) -> Any:
        from .node import Ros2Node

        if service.session is None:
            raise UnavailableError("ROS 2 needs the service's Zenoh session, and there is none")
        node = Ros2Node(service.session, options, service.robot_id, endpoints=_with_map(service, endpoints),
                        commands=ServiceCommands(service) if cmd_vel else None)
        service.bus.add_sink(node)
        return node

    return attach


def ros2_log_extension(path: str, options: Ros2Options, *,
                       endpoints: Iterable[str] = SERVE_ENDPOINTS) -> Callable[[Any], Any]:
    """A `RobotService` extension writing the ROS 2 topics to a ros2msg/CDR MCAP file."""
    endpoints = tuple(endpoints)

    def attach(service: Any) -> Any:
        from .mcap_ros2 import Ros2McapLogger

        logger = Ros2McapLogger(path, options, service.robot_id, endpoints=_with_map(service, endpoints))
        service.bus.add_sink(logger)
        return None  # closed by the bus, after the last record

    return attach
