"""`patrolbot replay FILE`: republish a log on Zenoh with its original timing."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    from ..telemetry.zenoh_config import add_zenoh_arguments

    p = subparsers.add_parser(
        "replay", help="republish an MCAP log on Zenoh",
        description="Republish the messages of an MCAP log on Zenoh under their topics, with the "
                    "original timing. Command topics (cmd/**, srv/**) are never republished.",
        epilog="examples:\n  patrolbot replay run.mcap --prefix replay\n"
               "  patrolbot replay run.mcap --rate 0 --zenoh-connect tcp/127.0.0.1:7447",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", metavar="FILE", help="an MCAP log written by run, serve or demo (JSON records)")
    p.add_argument("--rate", type=float, default=1.0,
                   help="speed factor (default 1; 0 = as fast as possible)")
    p.add_argument("--loop", action="store_true", help="start again at the end (until Ctrl-C)")
    p.add_argument("--prefix", help="replace the key root 'patrolbot', e.g. replay -> replay/<robot>/...")
    p.add_argument("--robot-id", help="replace the robot id in every key")
    add_zenoh_arguments(p)
    from ._foxglove import add_foxglove_argument

    add_foxglove_argument(p, "with --no-zenoh the log goes to the live view only")
    from ._ros2 import add_ros2_arguments

    add_ros2_arguments(p, what="the log's driver and run topics (as `serve --ros2` would)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..telemetry.records import ROOT
    from ..telemetry.replay import check_prefix, replay_log, robot_of_log, summary_line
    from ..telemetry.zenoh_config import zenoh_from_args
    from ..telemetry.zenoh_sink import ZenohSink

    if args.rate < 0:
        raise UsageError(f"--rate {args.rate}: must be >= 0 (0 = as fast as possible)")
    if args.prefix is not None:
        check_prefix(args.prefix)
    from . import _ros2
    from ._foxglove import foxglove_from_args

    _ros2.check_zenoh(args)
    _ros2.refuse_ros2_log(args.file)
    robot = args.robot_id or robot_of_log(args.file) or "unknown"
    conf = zenoh_from_args(args)
    if conf is not None and _ros2.wanted(args):
        _ros2.options(args)  # bad flags or a missing extra fail before anything is opened
        _ros2.enable_timestamping(conf)
    fox = foxglove_from_args(args)  # a taken port fails now (69)
    sink = None
    node = None
    try:
        # replay exists to publish: failing to open Zenoh is an error, and it must not drop messages
        sink = None if conf is None else ZenohSink(conf, robot, "replay", required=True, block=True,
                                                   root=args.prefix or ROOT)
        node = None if sink is None else _ros2.replay_node(args, sink.session, robot, args.file)
        outputs = [s.write for s in (sink, node, fox) if s is not None]

        def publish(record: Any) -> None:
            for write in outputs:
                write(record)

        stats = replay_log(args.file, publish, rate=args.rate,
                           loop=args.loop, prefix=args.prefix, robot_id=args.robot_id, progress=sys.stderr)
        if sink:
            sink.flush(5.0)
        if node is not None:
            node.flush(5.0)
    finally:
        if node is not None:
            node.close()
        if sink:
            sink.close()
        if fox is not None:
            fox.close()
    print(summary_line(stats), file=sys.stderr)
    return 0
