"""`patrolbot bench NAME|all [--json] [--quick]`: the benchmarks of docs/benchmarks.md."""

from __future__ import annotations

import argparse
import importlib
import json
import math
import time
from typing import Any

from ..errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    from ..bench import NAMES

    p = subparsers.add_parser(
        "bench",
        help="benchmarks: loop timing, lockstep speed, cycle cost, codec, world, protection, tracking "
             "suite, fleet",
        description="Run one benchmark (or all) on this machine and print its table (markdown) with "
                    "the machine it ran on. Figures are measured side by side in one run; nothing "
                    "passes or fails. On a terminal a line on stderr shows which benchmark runs and "
                    "for how long (`bench all` takes about 10 minutes). See docs/benchmarks.md.",
        epilog="benchmarks:\n"
               "  codec     SIP decode / command encode / framing throughput\n"
               "  world     sonar and collision per cycle on a building-size map: grid index vs brute force\n"
               "  protect   the protective layer per command and per state: no echo, an echo, off\n"
               "  cycle     CPU time per control cycle of the controller process (real time)\n"
               "  lockstep  fig5 through the full stack in lockstep, telemetry on: speedup\n"
               "  loop      real-time period jitter, missed deadlines, SIP->command; idle vs loaded\n"
               "  tracking  the scenario matrix: 8 scenarios x 5 trajectories x 3 controllers, acceptance;\n"
               "            then fig5 and circle on every robot model\n"
               "  fleet     N robots + N controllers on one Zenoh network: max_robots_no_miss\n"
               "  ros2      what --ros2 adds per cycle (conversion, CDR, puts), side by side with it off\n"
               "examples:\n  patrolbot bench lockstep\n  patrolbot bench loop --duration 30 --json\n"
               "  patrolbot bench all --quick",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", choices=[*NAMES, "all"], metavar="NAME", help=f"{' | '.join(NAMES)} | all")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    p.add_argument("--quick", action="store_true",
                   help="short runs (seconds each; the smoke test uses it): a check that each benchmark "
                        "runs, not its figures")
    p.add_argument("--duration", type=float, metavar="S",
                   help="real-time seconds per run for loop (default 120), cycle (30), fleet (20 per N)")
    p.add_argument("--sizes", metavar="N,N,...",
                   help="fleet sizes to try (default 1,5,10,20,30,40,50,64,80,96,128)")
    p.add_argument("--workers", type=int, metavar="K",
                   help="fleet: controller processes the robots are spread over (default: one per "
                        "core, or one per 24 robots when that is more); tracking: runs in parallel "
                        "(default: the number of cores)")
    p.add_argument("--repeats", type=int, metavar="K",
                   help="lockstep: runs per condition (median; default 3)")
    p.add_argument("--map", metavar="NAME|FILE|building",
                   help="fleet: every robot in this map (a name under maps/, a .map file, or 'building': "
                        "the generated building of bench world, 500 walls and 60,000 scan points)")
    p.add_argument("--priorities", choices=("deploy", "flat"),
                   help="fleet: flat (default) runs the emulator, the controllers and the hub "
                        "alike; deploy runs the emulator ahead of the controllers (below 0 with "
                        "root) and the hub behind them, as a deployment may run the robots' "
                        "firmware and a dashboard")
    p.set_defaults(func=run)


def _options(args: argparse.Namespace) -> dict[str, Any]:
    opts: dict[str, Any] = {}
    if args.duration is not None:
        if not (math.isfinite(args.duration) and 0 < args.duration <= 3600):
            raise UsageError(f"--duration must be in (0, 3600] s, got {args.duration}")
        opts["duration"] = args.duration
    if args.sizes is not None:
        try:
            sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
        except ValueError:
            raise UsageError(f"--sizes {args.sizes!r}: expected comma-separated robot counts") from None
        from sim_server.server import MAX_ROBOTS

        if not sizes or any(not 1 <= n <= MAX_ROBOTS for n in sizes):
            raise UsageError(f"--sizes {args.sizes!r}: each size must be 1..{MAX_ROBOTS}")
        opts["sizes"] = sizes
    if args.workers is not None:
        if not 1 <= args.workers <= 64:
            raise UsageError(f"--workers must be 1..64, got {args.workers}")
        opts["workers"] = args.workers
    if getattr(args, "map", None) is not None:
        if args.map != "building":
            from ..paths import resolve_config
            from ..world import read_map

            path = resolve_config("maps", args.map, (".map",)).resolve()
            read_map(path)  # a malformed map fails now (78), not in the emulator's process
            opts["world_map"] = str(path)
        else:
            opts["world_map"] = "building"
    if getattr(args, "priorities", None) is not None:
        opts["priorities"] = args.priorities
    if args.repeats is not None:
        if not 1 <= args.repeats <= 50:
            raise UsageError(f"--repeats must be 1..50, got {args.repeats}")
        opts["repeats"] = args.repeats
    return opts


def run(args: argparse.Namespace) -> int:
    from ..bench import NAMES
    from ..bench.machine import load_average, machine, machine_line
    from ._progress import ProgressLine, Ticker, elapsed

    opts = _options(args)
    names = list(NAMES) if args.name == "all" else [args.name]
    results: dict[str, Any] = {}
    m = machine()
    if not args.json:
        print(machine_line(m), flush=True)
    line = ProgressLine(enabled=not args.json)  # stderr, on a terminal only
    t_all = time.monotonic()
    for i, name in enumerate(names, 1):
        mod = importlib.import_module(f"patrolbot.bench.{name}")
        t0 = time.monotonic()
        what = f"bench {name}" + (f" ({i}/{len(names)}, all: " if len(names) > 1 else " (")

        def text(what: str = what, t0: float = t0) -> str:
            return f"{what}{elapsed(t_all)}): running for {elapsed(t0)}{' (--quick)' if args.quick else ''}"

        with Ticker(line, text):
            res = mod.run(quick=args.quick, **opts)
        res["bench_wall_s"] = round(time.monotonic() - t0, 2)
        results[name] = res
        if not args.json:
            print(f"\n## {name}{' (--quick)' if args.quick else ''}\n\n{mod.table(res)}", flush=True)
    if args.json:
        m["load_average_end"] = load_average()
        if args.name == "all":
            out: dict[str, Any] = {"machine": m, "quick": args.quick, "benchmarks": results}
        else:
            out = {"benchmark": args.name, "machine": m, "quick": args.quick, **results[args.name]}
        print(json.dumps(out, separators=(",", ":")))
    return 0
