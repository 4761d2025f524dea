"""What the service publishes on its bus: robot info, each SIP's state, state/link, its log records,
and the audit trail of the commands it received (MCAP only: on Zenoh, cmd/** is an input)."""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING, Any

from ..driver.robot import RobotInfo
from ..driver.state import LinkHealth, RobotState
from ..telemetry import records as rec
from ..telemetry.bus import TelemetryBus

if TYPE_CHECKING:  # imported where it is opened: a service without a log never loads it
    from ..telemetry.mcap_log import McapLogger

log = logging.getLogger("patrolbot.serve")

LINK_PUBLISH_S = 1.0  # state/link cadence while no SIPs arrive
LOG_REPEAT_S = 1.0  # one log record per kind of message per second; the rest are counted


class Publisher:
    """The service's outputs. `bus` and `mcap` are set during start-up; until then only Python
    logging gets the log messages."""

    def __init__(self) -> None:
        self.bus: TelemetryBus | None = None
        self.mcap: McapLogger | None = None
        self.world: Any = None  # a telemetry.mapview.WorldTelemetry: sonar, bumpers, the map, map -> odom
        self._log_last: dict[str, float] = {}
        self._log_suppressed: dict[str, int] = {}
        self._last_link_pub = 0.0

    @property
    def _bus(self) -> TelemetryBus:
        bus = self.bus
        assert bus is not None, "telemetry is started before anything publishes"
        return bus

    def info(self, info: RobotInfo, robot_id: str, service: dict[str, float]) -> None:
        """state/info: the robot's identity and parameters, with the service's own (`service`)."""
        from ..telemetry import adapters

        t = time.time_ns()
        payloads = adapters.info_payload(info, t)
        for _, payload in payloads:
            payload["robot_id"] = robot_id
            payload["params"]["service"] = dict(service)
        adapters.publish_all(self._bus, payloads, t)

    def state(self, st: RobotState, health: LinkHealth, counters: dict[str, float],
              protection: dict[str, Any] | None = None) -> None:
        """One SIP's driver streams and state/link (with the service's `counters` and the protective
        layer's status), and its sensors' (`world`)."""
        publish_state_records(self._bus, st, health, counters, protection, world=self.world)

    def map(self) -> None:
        """The map's records (latched: once is enough), when the robot is in a map."""
        if self.world is not None:
            self._bus.write_many(self.world.start(time.time_ns()))

    def link(self, health: LinkHealth, counters: dict[str, float], now: float) -> None:
        """state/link while no state arrives: at most once per LINK_PUBLISH_S (`now`: monotonic)."""
        from ..telemetry import adapters

        if now - self._last_link_pub < LINK_PUBLISH_S:
            return
        self._last_link_pub = now
        t = time.time_ns()
        adapters.publish_all(self._bus, link_payloads(health, counters, t), t)

    def log(self, level: str, message: str, key: str | None = None) -> None:
        """Python logging + a foxglove.Log record on `log`; with `key`, at most one per second."""
        now = time.monotonic()
        if key is not None:
            if now - self._log_last.get(key, -1e9) < LOG_REPEAT_S:
                self._log_suppressed[key] = self._log_suppressed.get(key, 0) + 1
                return
            self._log_last[key] = now
            n = self._log_suppressed.pop(key, 0)
            if n:
                message += f" ({n} similar since the last report)"
        log.log(getattr(logging, level), "%s", message)
        if self.bus is not None:
            t = time.time_ns()
            self.bus.publish("log", rec.log(t, level, message, name="patrolbot.serve"), t)

    def audit(self, robot_id: str, stream: str, name: str, body: Any, accepted: bool,
              reason: str | None) -> None:
        """A command received (`body`: its JSON, or its text when it is not JSON) on `stream`."""
        if self.mcap is None:
            return
        t = time.time_ns()
        try:
            self.mcap.write(rec.make_record(robot_id, stream,
                                            rec.command_received(t, name[:64], body, accepted, reason), t))
        except Exception as exc:
            log.debug("audit record not written: %s", exc)


def log_metadata(info: RobotInfo, robot_id: str, service: dict[str, float]) -> dict[str, dict[str, Any]]:
    """The service's MCAP metadata: the robot, its CONFIG and parameters, the service, versions."""
    import dataclasses

    from ..telemetry.adapters import config_dict, versions

    return {
        "robot": {"robot_id": robot_id, "robot": info.robot, "name": info.name,
                  "class": info.robot_class, "subclass": info.subclass, "serial": info.serial or ""},
        "config": config_dict(info.config) or {},
        "service": dict(service),
        "params": dataclasses.asdict(info.params),
        "versions": versions(),
    }


def publish_state_records(bus: TelemetryBus, st: RobotState, health: LinkHealth,
                          extra_counters: dict[str, float], protection: dict[str, Any] | None = None, *,
                          world: Any = None) -> None:
    """One SIP's driver streams (state/pose, odom, tf, wheels, battery, sip) and state/link, then
    `world`'s records of the state (a WorldTelemetry: state/sonar, viz/sonar, viz/bumpers, map -> odom)."""
    from ..telemetry import adapters

    t = time.time_ns()
    payloads = adapters.state_payloads(st, t) + link_payloads(health, extra_counters, t, protection)
    adapters.publish_all(bus, payloads, t)
    if world is not None:
        bus.write_many(world.state(t, st, adapters.pose_of(st)))


def link_payloads(health: LinkHealth, extra_counters: dict[str, float], t_ns: int,
                  protection: dict[str, Any] | None = None) -> list[tuple[str, Any]]:
    """state/link: the driver's LinkHealth counters plus the service's (cmd_*), and the protective
    layer's status when given."""
    from ..telemetry import adapters

    payloads = adapters.link_payload(health, t_ns, protection)
    for _, payload in payloads:
        payload["counters"].update(extra_counters)
    return payloads
