"""The robot service behind `patrolbot serve`: state on Zenoh, validated commands, watchdog.

    svc = RobotService(lambda: open_robot(...), ServiceOptions(cmd_timeout_s=0.5),
                       zenoh_session=lambda: zenoh.open(conf), log_path="serve.mcap")
    svc.serve()            # blocks; svc.request_stop() (or SIGINT/SIGTERM in the CLI) ends it

Command keys and payloads: docs/robot-pc.md ("Commands"); parsing: `service.commands`.
"""

from .commands import COMMANDS, CommandRejected, Limits, parse_command
from .core import Ack, CommandCounters, RobotService, ServiceOptions, robot_limits

__all__ = ["COMMANDS", "Ack", "CommandCounters", "CommandRejected", "Limits", "RobotService",
           "ServiceOptions", "parse_command", "robot_limits"]
