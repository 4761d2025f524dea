"""CLI wiring of the ROS 2 support (docs/ros2.md): the flags, and one helper per subcommand.

`add_ros2_arguments(parser)` adds --ros2, --ros2-domain, --ros2-namespace (and, where they make
sense, --ros2-cmd-vel and --log-format). The helpers build `Ros2Options` through the same strict
builder as the `ros2:` section of a config file, and hand the ROS 2 node the subcommand's own
Zenoh session (opened with timestamping on, which transient-local topics need).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError, UsageError

if TYPE_CHECKING:
    from ..app.plan import RunPlan

LOG_FORMATS = ("json", "ros2", "both")
_FLAGS = {"domain": "--ros2-domain", "namespace": "--ros2-namespace", "cmd_vel_type": "--ros2-cmd-vel"}


def add_ros2_arguments(parser: argparse.ArgumentParser, *, cmd_vel: bool = False, log_format: bool = False,
                       what: str = "the driver's topics") -> None:
    g = parser.add_argument_group(
        "ROS 2", "appear as a native ROS 2 node over rmw_zenoh, on the same Zenoh session (no ROS "
                 "installation, no bridge; needs the extra patrolbot[ros2]; docs/ros2.md)")
    g.add_argument("--ros2", action="store_true", help=f"publish {what} as ROS 2 topics (rmw_zenoh)")
    g.add_argument("--ros2-domain", type=int, default=None, metavar="N",
                   help="ROS domain id, 0..232 (default $ROS_DOMAIN_ID, else 0)")
    g.add_argument("--ros2-namespace", default=None, metavar="NS",
                   help="node namespace (default /<robot id>, e.g. /emu0001)")
    if cmd_vel:
        g.add_argument("--ros2-cmd-vel", choices=("twist", "twist_stamped"), default=None,
                       help="message type of the cmd_vel subscription: geometry_msgs/Twist (default) "
                            "or TwistStamped (ros2_control, Nav2 on Kilted)")
    if log_format:
        g.add_argument("--log-format", choices=LOG_FORMATS, default="json",
                       help="--log as patrolbot JSON (default), as ROS 2 (ros2msg/CDR, for ros2 bag and "
                            "Foxglove), or both (the ROS 2 log beside it as NAME.ros2.mcap)")


def section(args: argparse.Namespace) -> dict[str, Any]:
    """The `ros2:` section of `serve --config` (already checked against Ros2Options), or {}."""
    return dict(getattr(args, "ros2_section", None) or {})


def wanted(args: argparse.Namespace) -> bool:
    """--ros2 given, or `ros2: {enabled: true}` in the serve config."""
    return bool(getattr(args, "ros2", False) or section(args).get("enabled", False))


def log_format(args: argparse.Namespace) -> str:
    return getattr(args, "log_format", "json") or "json"


def options(args: argparse.Namespace, **extra: Any) -> Any:
    """Ros2Options from the `ros2:` section of a serve config with the flags on top (UsageError
    naming the flag; the extra must be installed)."""
    from ..ros2 import require
    from ..ros2.options import build_ros2_options

    pairs = (("domain", "ros2_domain"), ("namespace", "ros2_namespace"), ("cmd_vel_type", "ros2_cmd_vel"))
    given = {k: getattr(args, a, None) for k, a in pairs}
    given = {k: v for k, v in given.items() if v is not None}
    check_zenoh(args)
    data: dict[str, Any] = {**section(args), "enabled": wanted(args), **given, **extra}
    try:
        opts = build_ros2_options(data, "ros2")
    except ConfigError as exc:
        text = str(exc)
        for key, flag in _FLAGS.items():
            if text.startswith(f"ros2: {key}"):
                raise UsageError(flag + text[len(f"ros2: {key}"):]) from None
        raise UsageError(text) from None
    opts.resolved_domain()  # a bad $ROS_DOMAIN_ID fails now (78)
    require()
    return opts


def check_zenoh(args: argparse.Namespace) -> None:
    """--ros2 with --no-zenoh, or a --ros2-* flag without --ros2 (or a ROS 2 log): usage errors."""
    if wanted(args) and getattr(args, "no_zenoh", False):
        raise UsageError("--ros2 needs a Zenoh session: drop --no-zenoh")
    if not wanted(args) and log_format(args) == "json":
        for attr, flag in (("ros2_domain", "--ros2-domain"), ("ros2_namespace", "--ros2-namespace"),
                           ("ros2_cmd_vel", "--ros2-cmd-vel")):
            if getattr(args, attr, None) is not None:
                raise UsageError(f"{flag} needs --ros2")


def enable_timestamping(conf: Any) -> Any:
    """Transient-local topics (/tf_static, reference_path) are advanced publishers: they need it."""
    conf.insert_json5("timestamping/enabled", "true")
    return conf


def log_paths(args: argparse.Namespace, path: str | None) -> tuple[str | None, str | None]:
    """(JSON log path, ROS 2 log path) for --log PATH and --log-format."""
    fmt = log_format(args)
    if path is None:
        if fmt != "json":
            raise UsageError(f"--log-format {fmt} needs --log FILE")
        return None, None
    if fmt == "json":
        return path, None
    if fmt == "ros2":
        return None, path
    p = Path(path)
    stem = p.name[:-len(".mcap")] if p.name.endswith(".mcap") else p.name
    return path, str(p.with_name(stem + ".ros2.mcap"))


# ---- serve -----------------------------------------------------------------------------------

def serve_setup(args: argparse.Namespace,
                log_path: str | None) -> tuple[list[Callable[[Any], Any]], str | None]:
    """(RobotService extensions, the JSON log path to give the service)."""
    check_zenoh(args)
    json_log, ros_log = log_paths(args, log_path)
    if not wanted(args) and ros_log is None:
        return [], json_log
    from ..ros2.service import ros2_extension, ros2_log_extension

    opts = options(args)
    exts: list[Callable[[Any], Any]] = []
    if wanted(args):
        exts.append(ros2_extension(opts))
    if ros_log is not None:
        exts.append(ros2_log_extension(ros_log, opts))
    return exts, json_log


# ---- run -------------------------------------------------------------------------------------

def zenoh_sinks(args: argparse.Namespace, process: str = "run", extra: list[Any] | None = None):
    """A `sinks(robot_id)` factory for run_tracking from the zenoh flags (None with --no-zenoh),
    plus the `extra` sinks (e.g. the Foxglove live view) either way."""
    extra = [s for s in extra or [] if s is not None]
    if getattr(args, "no_zenoh", False):
        return (lambda robot_id: list(extra)) if extra else None
    from ._zenoh import zenoh_from_args

    conf = zenoh_from_args(args)  # a bad --zenoh-config fails now, before the robot is opened
    session = early_session(args, conf)

    def make(robot_id: str) -> list[Any]:
        from ..telemetry.zenoh_sink import ZenohSink
        from ._zenoh import sink_from_args

        if session is not None:
            return [ZenohSink(None, robot_id, process, session=session, owns_session=True), *extra]
        return [sink_from_args(args, robot_id, process), *extra]

    return make


def early_session(args: argparse.Namespace, conf: Any) -> Any:
    """The Zenoh session opened now when the flags asked for Zenoh explicitly (an endpoint that
    cannot be had fails with exit 69 before the robot is opened), else None (opened later, and
    a failure only disables live telemetry)."""
    from ._zenoh import zenoh_explicit

    if conf is None or not zenoh_explicit(args):
        return None
    from ..telemetry.zenoh_sink import open_session

    return open_session(conf)


def run_setup(args: argparse.Namespace, plan: RunPlan, process: str = "run",
              extra: list[Any] | None = None) -> Callable[[str], list[Any]] | None:
    """The `sinks(robot_id)` factory for run_tracking(plan): Zenoh, the ROS 2 node and ROS 2 log
    (--log-format), and the `extra` sinks (e.g. the Foxglove live view)."""
    check_zenoh(args)
    extra = [s for s in extra or [] if s is not None]
    _, ros_log = log_paths(args, args.log)
    if not wanted(args) and ros_log is None:
        return zenoh_sinks(args, process, extra=extra)
    opts = options(args)  # first: without the extra, one line naming it, before rosbags is imported
    from ..ros2.translate import DRIVER, MAP, TRACKING, TRUTH
    from ._zenoh import zenoh_explicit, zenoh_from_args

    endpoints = (DRIVER + TRACKING + (TRUTH if plan.is_sim else ())
                 + (MAP if plan.world_map is not None else ()))
    lockstep = plan.lockstep  # no clock to keep: lose nothing
    conf = zenoh_from_args(args)
    if conf is not None and wanted(args):
        enable_timestamping(conf)
    session = early_session(args, conf)

    def make(robot_id: str) -> list[Any]:
        from ..telemetry.zenoh_sink import ZenohSink

        out: list[Any] = []
        if conf is not None:
            zsink = ZenohSink(None if session is not None else conf, robot_id, process,
                              required=wanted(args) or zenoh_explicit(args), session=session,
                              owns_session=True)
            if wanted(args):
                from ..errors import UnavailableError
                from ..ros2.node import Ros2Node

                if zsink.session is None:
                    raise UnavailableError("--ros2: no Zenoh session could be opened")
                # the loop expresses the emulator's truth in its own odometry frame
                out.append(Ros2Node(zsink.session, opts, robot_id, endpoints=endpoints,
                                    truth_frame=opts.odom_frame, block=lockstep))
            out.append(zsink)  # after the node: closing it closes the session
        if ros_log is not None:
            from ..ros2.mcap_ros2 import Ros2McapLogger

            out.append(Ros2McapLogger(ros_log, opts, robot_id, endpoints=endpoints,
                                      truth_frame=opts.odom_frame))
        return out + extra

    return make


# ---- sim -------------------------------------------------------------------------------------

def describe(opts: Any, robot_id: str, node_name: str | None = None) -> str:
    """The ready lines' words for a ROS 2 node: `ROS 2 node /emu0001/patrolbot, domain 0`."""
    ns = opts.namespace_for(robot_id).rstrip("/")
    return f"ROS 2 node {ns}/{node_name or opts.node_name}, domain {opts.resolved_domain()}"


def sim_options(args: argparse.Namespace) -> Any:
    """Ros2Options for `sim --ros2` (checked before the session is opened), or None."""
    check_zenoh(args)
    return options(args) if wanted(args) else None


def sim_node(opts: Any, session: Any, robot_id: str, robots: int, in_map: bool = False) -> Any:
    """The node `<ns>/patrolbot_sim` publishing one emulated robot's ground truth (and, `in_map`, the
    map: the emulator's world frame is then the map frame)."""
    from ..ros2.node import Ros2Node
    from ..ros2.translate import MAP, TRUTH

    o = sim_namespace(opts, robot_id, robots)
    return Ros2Node(session, o, robot_id, node_name=f"{opts.node_name}_sim",
                    endpoints=TRUTH + (MAP if in_map else ()), truth_frame=o.map_frame if in_map else None)


def sim_namespace(opts: Any, robot_id: str, robots: int) -> Any:
    """The options of one emulated robot's node: one namespace per robot when there are several."""
    if opts.namespace is not None and robots > 1:
        return opts.with_changes(namespace=f"{opts.namespace.rstrip('/')}/{robot_id}")
    return opts


# ---- replay ----------------------------------------------------------------------------------

def refuse_ros2_log(path: str) -> None:
    """A ROS 2 log (ros2msg/CDR) is played with `ros2 bag play`, not republished as JSON."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:
        return  # unreadable or unfinished: replay's own checks report it
    if summary is not None and any(s.encoding == "ros2msg" for s in summary.schemas.values()):
        raise UsageError(f"{path}: this is a ROS 2 log (ros2msg/CDR); play it with "
                         f"`ros2 bag play {os.path.basename(path)}` or open it in Foxglove")


def replay_node(args: argparse.Namespace, session: Any, robot_id: str, path: str) -> Any:
    """The ROS 2 node a replay feeds, with the publishers its log can fill (None without --ros2)."""
    if not wanted(args):
        return None
    from ..ros2.node import Ros2Node
    from ..ros2.translate import endpoints_for_streams
    from ..telemetry.mcap_log import log_info

    opts = options(args)
    streams = []
    for topic in log_info(path).topics:
        parts = topic.split("/", 2)
        if len(parts) == 3:
            streams.append(parts[2])
    return Ros2Node(session, opts, robot_id, node_name=f"{opts.node_name}_replay",
                    endpoints=[*endpoints_for_streams(streams), "clock"], truth_frame=opts.odom_frame,
                    block=True)
