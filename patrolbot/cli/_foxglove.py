"""`--foxglove [HOST:]PORT` for run, serve, sim and replay: the flag and the live-view sink it starts."""

from __future__ import annotations

import argparse
import sys
from typing import Any

FOXGLOVE_HELP = ("serve a Foxglove live view on [HOST:]PORT (host 127.0.0.1 unless given; 0 = a free "
                 "port); needs the extra patrolbot[foxglove]; import the layout from "
                 "`patrolbot foxglove-layout`")


def add_foxglove_argument(parser: argparse.ArgumentParser, what: str = "") -> None:
    """Add --foxglove [HOST:]PORT."""
    parser.add_argument("--foxglove", metavar="[HOST:]PORT", default=None,
                        help=FOXGLOVE_HELP + (f"; {what}" if what else ""))


def foxglove_from_args(args: argparse.Namespace, out: Any = None) -> Any:
    """Start the live view now (before the robot is opened) or return None without --foxglove.

    A taken port or a missing extra raises UnavailableError (exit 69, one line). The address is
    announced on stderr (stdout may carry --json)."""
    spec = getattr(args, "foxglove", None)
    if spec is None:
        return None
    from ..telemetry.foxglove_live import FoxgloveSink, parse_endpoint

    sink = FoxgloveSink(parse_endpoint(spec))
    print(f"foxglove live view on {sink.url} (Foxglove: Open connection > Foxglove WebSocket; "
          f"layout: patrolbot foxglove-layout --out patrolbot.json)", file=out or sys.stderr, flush=True)
    return sink
