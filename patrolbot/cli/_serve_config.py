"""`patrolbot serve --config NAME|FILE`: the service's settings from a YAML file, flags on top.

The file (`configs/serve/example.yaml` is the commented template; a name is looked up as
`serve/NAME.yaml` on the configuration search path, so `--config robot` is
`/etc/patrolbot/serve/robot.yaml` on the robot PC) is validated strictly like every other config
(unknown key, wrong type, out of range: one line, exit 78). Its keys are the flags of `serve`:
a flag given on the command line wins, a key in the file comes next, the flag's default last.
The `ros2:` section is built with `patrolbot.ros2.options.build_ros2_options` and merged with
the --ros2* flags in `patrolbot.cli._ros2`.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ..config import bounded, build, load_yaml
from ..errors import ConfigError

# the built-in defaults of the flags whose parser default is None (so that "given" can be told
# from "not given"): applied after the file
DEFAULTS = {"timeout": 10.0, "link_timeout": 0.5, "cmd_timeout": 0.5, "reconnect_max": 5.0,
            "pose_source": "sip", "log_format": "json"}


@dataclass(frozen=True)
class ZenohSection:
    """`zenoh:`, the --zenoh-* flags."""

    config: str | None = None
    connect: list[str] = bounded([])
    listen: list[str] = bounded([])
    mode: Literal["peer", "client", "router"] | None = None
    enabled: bool = True


@dataclass(frozen=True)
class ServeConfig:
    """One `serve` config file; None means "not set here"."""

    robot: str | None = None
    robot_params: str | None = None  # a model, a file name under robots/ or a path (--robot-params)
    baud: int | None = bounded(None, gt=0, unit="bit/s")
    robot_id: str | None = None
    pose_source: Literal["sip", "encoder"] | None = None
    connect_timeout_s: float | None = bounded(None, gt=0, unit="s")
    link_timeout_s: float | None = bounded(None, gt=0, unit="s")
    reconnect_max_s: float | None = bounded(None, gt=0, unit="s")
    max_vel_mm_s: float | None = bounded(None, min=1.0, unit="mm/s")
    max_rotvel_deg_s: float | None = bounded(None, min=1.0, unit="deg/s")
    cmd_timeout_s: float | None = bounded(None, min=0.0, unit="s")
    protect: bool | None = None  # the driver's protective layer (--protect; YAML on/off read as true/false)
    clearance_m: float | None = bounded(None, min=0.0, max=2.0, unit="m")  # its stop distance (--clearance)
    log: str | None = None
    log_format: Literal["json", "ros2", "both"] | None = None
    zenoh: ZenohSection = field(default_factory=ZenohSection)
    foxglove: str | None = None
    ros2: dict[str, Any] | None = None


# file key -> (args attribute, the flag)
FLAT = {
    "robot": ("robot", "ROBOT"), "robot_params": ("robot_params", "--robot-params"),
    "baud": ("baud", "--baud"), "robot_id": ("robot_id", "--robot-id"),
    "pose_source": ("pose_source", "--pose-source"), "connect_timeout_s": ("timeout", "--timeout"),
    "link_timeout_s": ("link_timeout", "--link-timeout"),
    "reconnect_max_s": ("reconnect_max", "--reconnect-max"), "max_vel_mm_s": ("max_vel", "--max-vel"),
    "max_rotvel_deg_s": ("max_rotvel", "--max-rotvel"), "cmd_timeout_s": ("cmd_timeout", "--cmd-timeout"),
    "protect": ("protect", "--protect"), "clearance_m": ("clearance", "--clearance"),
    "log": ("log", "--log"), "log_format": ("log_format", "--log-format"),
    "foxglove": ("foxglove", "--foxglove"),
}


def load_serve_config(name_or_path: str) -> tuple[ServeConfig, Path]:
    """Read and check a serve config (the `ros2:` section too). -> (config, the file)."""
    from ..paths import resolve_config

    path = resolve_config("serve", name_or_path)
    cfg = build(ServeConfig, load_yaml(path), str(path))
    if cfg.ros2 is not None:
        from ..ros2.options import build_ros2_options

        build_ros2_options(cfg.ros2, f"{path}: ros2")  # checked now (78), merged with the flags later
    if cfg.robot_id is not None:
        from ..telemetry.records import check_robot_id

        try:
            check_robot_id(cfg.robot_id)
        except ValueError as exc:
            raise ConfigError(f"{path}: robot_id: {exc}") from None
    return cfg, path


def apply(args: argparse.Namespace) -> Path | None:
    """Fill `args` from `--config` where no flag was given, then the built-in defaults.
    -> the config file used (None without --config)."""
    path = None
    if getattr(args, "config", None):
        cfg, path = load_serve_config(args.config)
        for key, (attr, _) in FLAT.items():
            value = getattr(cfg, key)
            if getattr(args, attr, None) is None and value is not None:
                setattr(args, attr, value)
        z = cfg.zenoh
        if not z.enabled and not _zenoh_flags_given(args):
            args.no_zenoh = True
        if args.zenoh_config is None and z.config is not None:
            args.zenoh_config = z.config
        if not args.zenoh_connect and not args.zenoh_listen and (z.connect or z.listen):
            args.zenoh_connect, args.zenoh_listen = list(z.connect), list(z.listen)
        if args.zenoh_mode is None and z.mode is not None:
            args.zenoh_mode = z.mode
        args.ros2_section = cfg.ros2 or None
    for attr, value in DEFAULTS.items():
        if getattr(args, attr, None) is None:
            setattr(args, attr, value)
    if getattr(args, "robot", None) is None:
        from ..errors import UsageError

        raise UsageError("give the robot (ROBOT, e.g. /dev/ttyUSB0 or sim://) or a --config file "
                         "with a robot: key")
    return path


def _zenoh_flags_given(args: argparse.Namespace) -> bool:
    return bool(args.zenoh_config or args.zenoh_connect or args.zenoh_listen or args.zenoh_mode)


__all__ = ["DEFAULTS", "FLAT", "ServeConfig", "ZenohSection", "apply", "load_serve_config"]
