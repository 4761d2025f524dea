"""`patrolbot serve ROBOT`: the driver as a long-running service (state on Zenoh, commands, MCAP)."""

from __future__ import annotations

import argparse
import logging
import math
import signal
from typing import Any

from ..errors import UnavailableError, UsageError
from ..interrupts import raise_or_defer
from ._common import add_robot_argument, open_robot_from_args

log = logging.getLogger("patrolbot.serve")

EPILOG = """commands (JSON payloads; put, or get for an acknowledgement):
  patrolbot/<robot>/cmd/vel     {"v": m/s, "w": rad/s}   streamed; stop after --cmd-timeout of silence
  patrolbot/<robot>/cmd/stop    {}                       VEL 0 + RVEL 0 (ends a trajectory run)
  patrolbot/<robot>/cmd/estop   {}                       emergency stop (ends a trajectory run)
  patrolbot/<robot>/cmd/enable  {"enable": true|false}   motor power
  patrolbot/<robot>/cmd/run     {"trajectory": "fig5", "controller": "smc", "initial_error": [x, y, deg]}
  patrolbot/<robot>/cmd/cancel  {}                       end a trajectory run
Out-of-range, malformed or unknown commands are refused (never clipped), counted in state/link
(cmd_rejected, cmd_malformed) and explained on patrolbot/<robot>/log.

Send them from a shell with `patrolbot cmd ROBOT_ID ...` (it prints the service's reply).
Once connected and serving it prints one ready line (robot, key prefix, what its Zenoh
session listens on and is connected to, log).

examples:
  patrolbot serve /dev/serial/by-id/usb-FTDI_...-port0 --zenoh-config lan --log /var/lib/patrolbot/
  patrolbot serve --config robot     (/etc/patrolbot/serve/robot.yaml; configs/serve/example.yaml)
  patrolbot serve --config ./serve.yaml --cmd-timeout 1   (a flag wins over the file)
  patrolbot serve tcp://127.0.0.1:8101 --max-vel 500 --max-rotvel 60
  patrolbot serve sim://   (the bundled emulator, in real time)
  patrolbot serve sim:// --ros2   (also a ROS 2 node /<robot>/patrolbot: odom, /tf, cmd_vel; docs/ros2.md)
exit codes: 0 stopped by SIGTERM or SIGINT (its normal end), 2 usage, 69 a Zenoh endpoint or the
Foxglove port unavailable, 74 log not writable, 78 bad configuration (not retried by the unit).
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    from ._zenoh import add_zenoh_arguments

    p = subparsers.add_parser(
        "serve", help="run the driver as a service: state on Zenoh, validated commands, watchdog",
        description="Connect to ROBOT and serve it until SIGINT/SIGTERM: every SIP's state on "
                    "patrolbot/<robot>/state/..., commands on patrolbot/<robot>/cmd/..., a liveliness "
                    "token, optionally an MCAP log. Reconnects with backoff; on exit the robot is "
                    "stopped, its motors disabled and the link closed (exit 0). Under systemd "
                    "(Type=notify) it reports READY=1, WATCHDOG=1 and STATUS=.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_robot_argument(p, positional="optional")
    p.add_argument("--config", metavar="NAME|FILE", default=None,
                   help="read the service's settings from a YAML file (serve/NAME.yaml on the "
                        "configuration search path, or a path; template: `patrolbot configs show "
                        "serve/example`); flags given beside it win")
    p.add_argument("--log", metavar="FILE.mcap|DIR/", default=None,
                   help="record everything published (and every command received) to an MCAP file; "
                        "a folder (it must exist) gets serve-YYYYmmdd-HHMMSS.mcap per start")
    p.add_argument("--cmd-timeout", type=float, default=None, metavar="S",
                   help="stop the robot when cmd/vel has been silent for S seconds (default 0.5; "
                        "0 turns the watchdog off)")
    p.add_argument("--max-vel", type=float, default=None, metavar="MM_S",
                   help="refuse cmd/vel faster than this many mm/s (default: the robot's TransVelMax)")
    p.add_argument("--max-rotvel", type=float, default=None, metavar="DEG_S",
                   help="refuse cmd/vel turning faster than this many deg/s (default: the robot's "
                        "RotVelMax)")
    p.add_argument("--reconnect-max", type=float, default=None, metavar="S",
                   help="longest wait between reconnection attempts, seconds (default 5)")
    from ._common import add_protect_arguments

    add_protect_arguments(p)  # cmd/vel, cmd/run and the ROS 2 cmd_vel all go through it
    add_zenoh_arguments(p)
    from ._foxglove import add_foxglove_argument

    add_foxglove_argument(p, "the view shows state, the driven path and cmd/run trajectories")
    from ._ros2 import add_ros2_arguments

    add_ros2_arguments(p, cmd_vel=True, log_format=True)
    # None = not given, so that a --config file can fill it in (the defaults: _serve_config.DEFAULTS)
    p.set_defaults(func=run, timeout=None, link_timeout=None, pose_source=None, log_format=None)


def _options(args: argparse.Namespace):
    from ..service import ServiceOptions

    def positive(name: str, value: float | None, allow_zero: bool = False) -> None:
        if value is None:
            return
        ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
        if not ok:
            raise UsageError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} number, "
                             f"got {value}")

    positive("--cmd-timeout", args.cmd_timeout, allow_zero=True)
    positive("--max-vel", args.max_vel)
    positive("--max-rotvel", args.max_rotvel)
    positive("--reconnect-max", args.reconnect_max)
    from ..app.preflight import RESOLUTION_DEG_S, check_limit_mm_s

    check_limit_mm_s("--max-vel", args.max_vel)
    if args.max_rotvel is not None and args.max_rotvel < RESOLUTION_DEG_S:
        raise UsageError(f"--max-rotvel {args.max_rotvel:g} deg/s would stop every turn: --max-rotvel "
                         f"is in deg/s; for {args.max_rotvel:g} rad/s give "
                         f"{math.degrees(args.max_rotvel):.4g}")
    return ServiceOptions(cmd_timeout_s=args.cmd_timeout, max_vel_mm_s=args.max_vel,
                          max_rotvel_deg_s=args.max_rotvel,
                          reconnect_initial_s=min(0.5, args.reconnect_max),
                          reconnect_max_s=args.reconnect_max)


def _zenoh_opener(args: argparse.Namespace):
    """Check the Zenoh config now (exit 78 before touching the robot); open it once connected.
    -> (the opener or None, the config or None)."""
    from . import _ros2
    from ._zenoh import zenoh_explicit, zenoh_from_args

    conf = zenoh_from_args(args)
    if conf is None:
        return None, None
    explicit = zenoh_explicit(args) or _ros2.wanted(args)  # --ros2 without a session is an error
    if _ros2.wanted(args):
        _ros2.enable_timestamping(conf)

    def open_it() -> Any:
        from ..telemetry.zenoh_sink import open_session

        try:
            return open_session(conf)
        except UnavailableError as exc:
            if explicit:
                raise
            log.warning("%s; serving without Zenoh", exc)
            return None

    return open_it, conf


def ready_line(service: Any, config_file: Any, ros2: Any = None) -> str:
    """The one line `serve` prints once it serves: robot (and the emulator's scenario), key prefix,
    what its Zenoh session listens on and is connected to (as it is, not as configured), the ROS 2
    node (`ros2`: its Ros2Options, when on), log file."""
    from ..telemetry.records import ROOT
    from ..telemetry.zenoh_hub import describe

    robot = service.robot.robot if service.robot is not None else "?"
    head = f"patrolbot serve: ready: {service.robot_id} on {robot}"
    if robot.startswith("sim://"):
        scenario = robot[len("sim://"):].split("?")[0].strip("/") or "nominal"
        head += f" (the bundled emulator, scenario {scenario})"
    parts = [head, f"keys {ROOT}/{service.robot_id}/**"]
    if service.session is None:
        parts.append("zenoh off (no state published, no commands)")
    else:
        parts.append(describe(service.session))
    if ros2 is not None:
        from ._ros2 import describe as describe_ros2

        parts.append(describe_ros2(ros2, service.robot_id))
    parts.append(f"log {service.mcap.path} (written as .active until it ends)" if service.mcap is not None
                 else "no log")
    if config_file is not None:
        parts.append(f"config {config_file}")
    return "; ".join(parts)


def run(args: argparse.Namespace) -> int:
    from ..sdnotify import Notifier
    from ..service import RobotService
    from . import _serve_config
    from ._common import log_file
    from ._ros2 import serve_setup

    config_file = _serve_config.apply(args)
    options = _options(args)
    extensions, log_path = serve_setup(args, log_file(args.log, "serve"))
    opener, _ = _zenoh_opener(args)
    if args.robot_id is not None:
        from ..telemetry.records import check_robot_id

        try:
            check_robot_id(args.robot_id)
        except ValueError as exc:
            raise UsageError(f"--robot-id: {exc}") from None

    def open_robot() -> Any:
        # Real time always (a service is not stepped); the driver itself reconnects after a loss.
        from ..service.commands import ENABLE_HINT

        return open_robot_from_args(args, lockstep=False, auto_reconnect=True,
                                    reconnect_initial_s=options.reconnect_initial_s,
                                    reconnect_max_s=options.reconnect_max_s, enable_hint=ENABLE_HINT)

    from ._foxglove import foxglove_from_args

    fox = foxglove_from_args(args)  # a taken port fails now (69), before the robot is opened
    from . import _ros2

    ros2 = _ros2.options(args) if _ros2.wanted(args) else None  # checked already by serve_setup

    def announce(svc: Any) -> None:
        print(ready_line(svc, config_file, ros2), flush=True)

    service = RobotService(open_robot, options, zenoh_session=opener, log_path=log_path,
                           robot_id=args.robot_id, notifier=Notifier(),
                           extra_sinks=[fox] if fox is not None else None, extensions=extensions,
                           on_ready=announce)

    # First SIGINT/SIGTERM: a clean stop (the loop ends within a quarter second, then stop,
    # ENABLE 0, CLOSE, MCAP finished). A second one interrupts whatever is still waiting.
    def on_signal(signum: int, frame: Any) -> None:  # noqa: ARG001
        if service.stopping:
            raise_or_defer(KeyboardInterrupt())
        log.info("signal %d: stopping", signum)
        service.request_stop()

    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            previous[sig] = signal.signal(sig, on_signal)
        except ValueError:  # not the main thread (tests calling main() from a thread)
            pass
    try:
        return service.serve()
    except KeyboardInterrupt:
        return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if fox is not None:
            fox.close()
