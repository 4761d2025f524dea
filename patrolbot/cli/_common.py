"""Shared CLI helpers for subcommands that talk to a robot: the ROBOT argument and opening it."""

from __future__ import annotations

import argparse
import math
import os
import shlex
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import IOFailure, UsageError

if TYPE_CHECKING:
    from ..driver.robot import Robot

ROBOT_HELP = (
    "robot string: /dev/ttyUSB0, serial:///dev/ttyUSB0?baud=38400, tcp://HOST:PORT, "
    "or sim://[SCENARIO] (an emulator started in-process)"
)


ROBOT_PARAMS_HELP = ("the robot's parameter file: a model (p3dx-sh), a file name under robots/ or a path "
                     "(default: the file whose subclass the robot reports; the generic Pioneer set "
                     "when none does)")


def add_robot_params_argument(parser: argparse.ArgumentParser) -> None:
    """--robot-params NAME|FILE: the parameter set instead of the one chosen by subclass."""
    parser.add_argument("--robot-params", metavar="NAME|FILE", default=None, help=ROBOT_PARAMS_HELP)


def load_robot_params_arg(args: argparse.Namespace) -> Any:
    """The RobotParams `--robot-params` names (loaded here, at the edge), or None."""
    name = getattr(args, "robot_params", None)
    if name is None:
        return None
    from ..params import load_robot_params

    return load_robot_params(name)


def add_robot_argument(parser: argparse.ArgumentParser, *, positional: bool | str = True) -> None:
    """Add ROBOT plus --baud, --timeout, --robot-id, --pose-source, --link-timeout, --robot-params
    (positional="optional": ROBOT may be left out, e.g. when a config file gives it)."""
    if positional == "optional":
        parser.add_argument("robot", metavar="ROBOT", nargs="?", default=None,
                            help=ROBOT_HELP + "; may come from --config instead")
    elif positional:
        parser.add_argument("robot", metavar="ROBOT", help=ROBOT_HELP)
    else:
        parser.add_argument("--robot", required=True, metavar="ROBOT", help=ROBOT_HELP)
    parser.add_argument("--baud", type=int, default=None, metavar="BAUD",
                        help="serial baud rate to start at, bit/s (default 9600, or the robot string's "
                             "?baud=)")
    parser.add_argument("--timeout", type=float, default=10.0, metavar="S",
                        help="give up connecting after S seconds (default 10)")
    parser.add_argument("--robot-id", default=None,
                        help="robot id for topics and logs (default: CONFIG serial or SYNC2 name, "
                             "lower-cased)")
    parser.add_argument("--pose-source", choices=("sip", "encoder"), default="sip",
                        help="pose from the SIP odometry (default) or from the encoder-tick estimator")
    parser.add_argument("--link-timeout", type=float, default=0.5, metavar="S",
                        help="link lost after S seconds without a SIP (default 0.5)")
    add_robot_params_argument(parser)
    add_world_arguments(parser)


MAP_HELP = ("the map the emulated robot lives in: a name under configs/maps/ (room, corridor, office, "
            "empty) or an ARIA .map file; its sonar echoes from the walls and it stops at them")
START_HELP = ("where the emulated robot starts in the map: X metres, Y metres, heading DEG (default: the "
              "map's RobotHome, else the origin); its odometry still starts at 0,0,0")


def add_world_arguments(parser: argparse.ArgumentParser) -> None:
    """--map and --start, for the commands that start an in-process emulator (sim://)."""
    parser.add_argument("--map", metavar="NAME|FILE", default=None, help=MAP_HELP + " (sim:// only)")
    parser.add_argument("--start", metavar="X_M,Y_M,DEG", default=None, help=START_HELP + " (sim:// only)")


def parse_start(text: str | None) -> tuple[float, float, float] | None:
    """'X,Y,DEG' -> (m, m, deg); None stays None."""
    if text is None:
        return None
    try:
        x, y, deg = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--start {text!r}: expected X_M,Y_M,DEG, e.g. 1.0,2.0,90") from None
    if not all(math.isfinite(v) for v in (x, y, deg)):
        raise UsageError(f"--start {text!r}: values must be finite")
    if max(abs(x), abs(y)) > 100_000:
        raise UsageError(f"--start {text!r}: x and y are metres (at most 100 km), not millimetres")
    return x, y, deg


def world_options(args: argparse.Namespace) -> dict[str, Any]:
    """The sim:// transport options --map and --start ask for (the map read now: a malformed file
    is a ConfigError naming its line); a UsageError for a robot that is not sim://."""
    name, start = getattr(args, "map", None), parse_start(getattr(args, "start", None))
    if name is None and start is None:
        return {}
    robot = str(getattr(args, "robot", "") or "")
    if not robot.startswith("sim://"):
        flag = "--map" if name is not None else "--start"
        raise UsageError(f"{flag} needs an emulator started here (sim://), not {robot or 'this robot'!r}")
    out: dict[str, Any] = {}
    if name is not None:
        from ..world import load_map

        out["world_map"] = load_map(name)
    if start is not None:
        out["start"] = start
    return out


PROTECT_HELP = ("the protective layer: on (default) slows the robot near an obstacle its sonar sees in "
                "its path and stops it at the clearance, and a bumper contact stops it and disables the "
                "motors until they are enabled again; off turns both off for this command (logged as a "
                "warning), for a lab that needs it")


def add_protect_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --protect on|off and --clearance M (the driver's protective layer, see PROTECT_HELP)."""
    parser.add_argument("--protect", choices=("on", "off"), default=None, help=PROTECT_HELP)
    parser.add_argument("--clearance", type=float, default=None, metavar="M",
                        help="the protective layer's stop distance from the body, metres (default: the "
                             "robot file's protection.clearance_m, 0.25)")


def protect_options(args: argparse.Namespace) -> dict[str, Any]:
    """RobotOptions keywords of --protect/--clearance (nothing when neither was given)."""
    out: dict[str, Any] = {}
    protect = getattr(args, "protect", None)
    if protect is not None:
        out["protect"] = protect == "on" if isinstance(protect, str) else bool(protect)
    clearance = getattr(args, "clearance", None)
    if clearance is not None:
        if not (math.isfinite(clearance) and 0 <= clearance <= 2):
            raise UsageError(f"--clearance must be 0..2 metres, got {clearance:g}")
        out["protect_clearance_m"] = float(clearance)
    return out


def open_robot_from_args(args: argparse.Namespace, **kwargs: Any) -> Robot:
    """Create and connect a `Robot` from the arguments of `add_robot_argument` (extra kwargs passed on)."""
    from ..app import simlink
    from ..driver.robot import Robot

    simlink.register()  # sim:// works from a source checkout too, without the installed entry point

    timeout = float(args.timeout)
    if not math.isfinite(timeout) or timeout <= 0:
        raise UsageError(f"--timeout must be a positive number of seconds, got {args.timeout}")
    link_timeout = float(getattr(args, "link_timeout", 0.5))
    if not math.isfinite(link_timeout) or link_timeout <= 0:
        raise UsageError(f"--link-timeout must be positive, got {link_timeout}")
    params = load_robot_params_arg(args)
    kwargs = {**protect_options(args), **kwargs}  # --protect/--clearance, where the command has them
    world = world_options(args)
    if world:
        kwargs["transport_options"] = {**kwargs.get("transport_options", {}), **world}
    robot = Robot(
        args.robot, baud=args.baud, robot_id=getattr(args, "robot_id", None), params=params,
        pose_source=getattr(args, "pose_source", "sip"), link_timeout_s=link_timeout,
        connect_timeout_s=timeout, tcp_connect_timeout_s=min(3.0, timeout), **kwargs,
    )
    robot.connect()
    return robot


def log_file(arg: str | None, command: str) -> str | None:
    """`--log` of run and serve, the same way for both: FILE(.mcap) as given, or a folder (one that
    exists, or a path ending in /) gets a fresh COMMAND-YYYYmmdd-HHMMSS.mcap inside it, so a restart
    keeps the older logs. A folder that does not exist is refused (IOFailure, exit 74), never
    created: a typo must not scatter logs into new folders."""
    if arg is None:
        return None
    p = Path(arg).expanduser()
    if arg.endswith(("/", os.sep)) or p.is_dir():
        if not p.is_dir():
            raise IOFailure(f"--log {arg}: no such folder (create it first: mkdir -p {shlex.quote(str(p))}; "
                            "patrolbot does not create folders for a log)")
        folder, out = p, str(p / time.strftime(f"{command}-%Y%m%d-%H%M%S.mcap"))
    else:
        folder, out = p.parent, str(p)
        if not folder.is_dir():
            raise IOFailure(f"--log {arg}: the folder {folder} does not exist (create it first: mkdir -p "
                            f"{shlex.quote(str(folder))}; patrolbot does not create folders for a log)")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise IOFailure(f"--log {arg}: the folder {folder} is not writable")
    return out


def add_figure_arguments(parser: argparse.ArgumentParser) -> None:
    """--format and --dpi of the figures (report, demo); checked by `app.plots.check_format`."""
    parser.add_argument("--format", default="png", choices=("png", "pdf", "svg"),
                        help="file format of the figures (default png; pdf and svg are vector)")
    parser.add_argument("--dpi", type=int, default=110, metavar="DPI",
                        help="resolution of png figures, dots per inch (default 110; 30..1200)")
