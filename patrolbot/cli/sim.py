"""`patrolbot sim`: run the ARCOS firmware emulator (a PatrolBot, or any robot model of
configs/robots/, a fleet may mix them) until SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import gc
import json
import os
import signal
import sys
import threading

from sim_server import ROBOTS_PER_PROCESS  # --processes auto: one process per this many robots

from ..errors import UsageError

SIM_EPILOG = """examples:
  patrolbot sim                                   # one robot on tcp 127.0.0.1:8101 (Ctrl-C stops it)
  patrolbot sim --pty --json                      # on a pseudo-terminal, ready line as JSON
  patrolbot sim --robots 3 --scenario case-b      # three robots on 8101..8103, +3 kg payload
  patrolbot sim --model p3dx-sh                   # a Pioneer 3-DX (SYNC2, CONFIG, limits, dynamics)
  patrolbot sim --model p3dx-sh,p3at-sh,patrolbot-sh   # three robots, one of each model
  patrolbot sim --map office                      # in the bundled office floor: sonar, walls, bumpers
  patrolbot sim --map my.map --start 2.5,1,90     # an ARIA .map file, starting at (2.5, 1) m facing +y
  patrolbot sim --robots 64 --processes 2         # a large fleet over two processes (default auto)
  patrolbot sim --lockstep --fault loss=10        # clients may step the clock; 10 % of packets lost
  patrolbot sim --zenoh-config default            # ... and publish each robot's ground truth

ground truth: with --zenoh-config FILE|default|lan|secured, --zenoh-connect or --zenoh-listen (or
$ZENOH_CONFIG), each robot's true pose and speed is published on patrolbot/<robot>/sim/truth once
per SIP period (with viz/truth and viz/truth_path for the 3D view); off by default and with
--no-zenoh. --foxglove serves the same records to Foxglove. The emulator publishes no state/**
itself: run `patrolbot serve tcp://127.0.0.1:8101` (or `patrolbot run`) beside it for the robot's
own telemetry.

models: --model takes a robot's subclass (p3dx-sh, p3at-sh, peoplebot-sh, powerbot-sh, amigo-sh,
patrolbot-sh, the older p3dx and p3at, or any file added under robots/ on the config search path);
a comma list gives robot i the i-th model (--robots defaults to the list's length). Without
--model the scenario's robot_model is used, else the PatrolBot. An unknown model is refused with
the list of known ones (exit 78). docs/robot-models.md has the models and their sources.

maps: --map takes a name under maps/ on the config search path (room, corridor, office, empty) or an
ARIA .map file (Mapper3, MobileEyes, MobileSim/AMRISim maps); the scenario key world.map does the same.
The robot starts at the map's RobotHome (or --start X_M,Y_M,DEG) with its odometry at 0,0,0; each
SIP carries every transducer's range to the first wall or scan point along its ray (0.1 .. 5 m), the
robot stops at the first contact with both stall bits while its motors push and its bump ring's bits
set; ground truth (SIMSTAT, SimTruth) is its pose in the map. Without a map there is nothing to
sense or touch, as before. Robots of a fleet share the map but do not see or touch each other.
docs/world.md has the details.

exit codes: 0 stopped by SIGINT (Ctrl-C) or SIGTERM, its normal end (like serve); 1 the emulator
threads (or one of its --processes) died; 2 usage; 69 a port in use or Zenoh unavailable; 78 bad
scenario, robot file or model.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sim",
        help="run the ARCOS firmware emulator: a PatrolBot or another model (TCP or pseudo-terminal)",
        description=(
            "Headless ARCOS firmware emulator (a PatrolBot by default, or any robot model of "
            "configs/robots/) speaking ARCOS over TCP (default 127.0.0.1:8101) or a "
            "pseudo-terminal. Prints one ready line per robot endpoint, then runs until "
            "SIGINT/SIGTERM."
        ),
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8101,
                   help="TCP port of robot 1; robot i gets PORT+i-1; 0 = ephemeral (default 8101)")
    p.add_argument("--robots", type=int, default=None, metavar="N",
                   help="number of independent robots (default 1, or one per --model listed)")
    p.add_argument("--pty", action="store_true", help="serve each robot on a pseudo-terminal instead of TCP")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--speed", type=float, default=1.0, metavar="X",
                       help="virtual time runs X times faster than real time (default 1.0)")
    clock.add_argument("--lockstep", action="store_true",
                       help="allow clients that opt in (SIM_LOCKSTEP) to step the clock themselves")
    p.add_argument("--scenario", default="nominal", metavar="NAME|FILE",
                   help="scenario under configs/sim/ or a YAML file (default nominal)")
    robot = p.add_mutually_exclusive_group()
    robot.add_argument("--model", metavar="SUBCLASS[,...]",
                       help="the robot model by its subclass (e.g. p3dx-sh); a comma list gives one "
                            "model per robot (default: the scenario's robot_model, else patrolbot-sh)")
    robot.add_argument("--robot-config", metavar="NAME|FILE",
                       help="robot parameters under configs/robots/ or a YAML file, for every robot")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="override a scenario key (e.g. uncertainty.delta_mass_kg.value=3) or, with "
                        "a 'robot.' prefix, a robot parameter (e.g. robot.firmware.watchdog_ms=1000)")
    p.add_argument("--fault", action="append", default=[], metavar="NAME=VALUE[,...]",
                   help="inject a fault (docs/reliability.md): loss=PCT, corrupt=PCT, latency=MS, "
                        "jitter=MS, fragment=[MIN..]MAX, drop=AT:FOR, crash=AT[:RESTART|never], "
                        "stall=AT:FOR[:left|right|both], estop=AT[:RELEASE], battery=VOLTS[:SAG]; "
                        "same as --set faults.KEY=VALUE (times in s, robot time)")
    from ._common import MAP_HELP, START_HELP

    p.add_argument("--map", metavar="NAME|FILE", default=None, help=MAP_HELP)
    p.add_argument("--start", metavar="X_M,Y_M,DEG", default=None, help=START_HELP)
    p.add_argument("--seed", type=int, default=0, help="random seed (robot i uses SEED+i-1)")
    p.add_argument("--json", action="store_true", help="ready lines as JSON objects")
    p.add_argument("--processes", metavar="N|auto", default=None,
                   help="run the robots in N processes, consecutive robots in each (default auto: one "
                        f"per {ROBOTS_PER_PROCESS} robots, at most one per core): a large fleet, above all "
                        "in a map, needs more than one core")
    from ._zenoh import add_zenoh_arguments

    # Ground truth on patrolbot/<robot>/sim/truth: off unless a Zenoh flag (or $ZENOH_CONFIG) asks
    # for it, so a plain emulator for ARIA clients opens no Zenoh session at all.
    add_zenoh_arguments(p)
    from ._foxglove import add_foxglove_argument

    add_foxglove_argument(p, "shows each robot's ground truth (sim/truth, viz/truth, viz/truth_path)")

    from ._ros2 import add_ros2_arguments

    add_ros2_arguments(p, what="each robot's ground truth (<ns>/ground_truth, nav_msgs/Odometry)")
    p.epilog = SIM_EPILOG
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.set_defaults(func=run)


def split_overrides(items: list[str]) -> tuple[list[str], list[str]]:
    """(scenario overrides, robot overrides with the 'robot.' prefix removed)."""
    scenario, robot = [], []
    for item in items:
        key = item.partition("=")[0].strip()
        if key.startswith("robot."):
            robot.append(item.strip()[len("robot."):])
        elif key == "robot":
            raise UsageError(f"--set {item!r}: give a robot parameter, e.g. robot.firmware.watchdog_ms=1000")
        else:
            scenario.append(item)
    return scenario, robot


def parse_models(spec: str) -> list[str]:
    """`p3dx-sh,p3at-sh` -> ["p3dx-sh", "p3at-sh"]; an empty item is a usage error."""
    names = [n.strip() for n in spec.split(",")]
    if not all(names):
        raise UsageError(f"--model {spec!r}: expected SUBCLASS or a comma list of them, e.g. p3dx-sh,p3at-sh")
    return names


def models_and_scenario(model: str | None, robot_config: str | None, scenario_name: str,
                        sc_over: list[str], robot_over: list[str]):
    """The parameter set of each listed model (or the one robot file, or the scenario's model) and
    the scenario, checked against every model's physical parameters (ConfigError otherwise)."""
    from patrolbot.params import DEFAULT_MODEL, load_robot_params
    from sim_server.scenario import check_scenario, load_scenario

    if model is not None:
        names = parse_models(model)
    else:
        names = [robot_config] if robot_config else []
    sets = {n: load_robot_params(n, robot_over) for n in dict.fromkeys(names)}
    scenario = load_scenario(scenario_name, sc_over, sets[names[0]].physical if names else None)
    if not names:
        names = [scenario.robot_model or DEFAULT_MODEL]
        sets = {names[0]: load_robot_params(names[0], robot_over)}
    for params in sets.values():
        check_scenario(scenario, params.physical, scenario.source or scenario_name)
    return [sets[n] for n in names], scenario


def ready_line(ep: dict, as_json: bool, scenario: str = "nominal", ros2: str | None = None) -> str:
    """One robot's ready line: its endpoint, the scenario, and its ROS 2 node when on (`ros2`)."""
    if as_json:
        return json.dumps({**ep, "scenario": scenario, **({"ros2": ros2} if ros2 else {})})
    kind = "tcp" if "tcp" in ep else "pty"
    return f"{ep['robot']} ready on {kind} {ep[kind]} (scenario {scenario}" + (f"; {ros2})" if ros2 else ")")


def process_count(spec: str | None, robots: int, single_port: bool = False) -> int:
    """How many processes `patrolbot sim --processes SPEC` runs `robots` robots in: a number
    (1..robots), or auto (None): one per ROBOTS_PER_PROCESS robots, at most one per core, and one
    when `single_port` (a live view or a ROS 2 graph serves the whole emulator from one process)."""
    import math

    if spec is None or str(spec).strip().lower() == "auto":
        if single_port:
            return 1
        return max(1, min(os.cpu_count() or 1, math.ceil(robots / ROBOTS_PER_PROCESS)))
    try:
        n = int(str(spec).strip())
    except ValueError:
        raise UsageError(f"--processes {spec!r}: expected a number of processes or auto") from None
    if not 1 <= n <= robots:
        raise UsageError(f"--processes {n}: must be 1..{robots} (one robot per process at most)")
    if n > 1 and single_port:
        raise UsageError(f"--processes {n}: --foxglove and --ros2 serve the whole emulator from one "
                         f"process; give --processes 1 with them")
    return n


def _inputs(args: argparse.Namespace):
    """The models, the scenario (its start pose applied) and the map the arguments name: ConfigError
    (78) naming the file for a bad scenario, robot file or map."""
    from sim_server.faults import fault_overrides
    from sim_server.scenario import with_start

    from ..world import load_map
    from ._common import parse_start

    sc_over, robot_over = split_overrides(args.overrides)
    sc_over = fault_overrides(args.fault) + sc_over  # an explicit --set wins
    models, scenario = models_and_scenario(args.model, args.robot_config, args.scenario, sc_over, robot_over)
    scenario = with_start(scenario, parse_start(args.start))
    world_map = None if args.map is None else load_map(args.map)  # a malformed map: 78, file:line
    return models, scenario, world_map


def run(args: argparse.Namespace) -> int:
    if not args.speed > 0 or args.speed != args.speed or args.speed == float("inf"):
        raise UsageError(f"--speed must be a positive number, got {args.speed}")
    models, scenario, world_map = _inputs(args)
    robots = args.robots if args.robots is not None else len(models)
    from sim_server.server import MAX_ROBOTS

    # the whole fleet's checks, before it is split over processes
    if not 1 <= robots <= MAX_ROBOTS:
        raise UsageError(f"--robots must be 1..{MAX_ROBOTS}, got {robots}")
    if len(models) not in (1, robots):
        raise UsageError(f"--model: {len(models)} models for {robots} robots (give one model, or one "
                         f"per robot)")
    single_port = getattr(args, "foxglove", None) is not None or bool(getattr(args, "ros2", False))
    procs = process_count(getattr(args, "processes", None), max(1, robots), single_port)
    # A shell starts background jobs with SIGINT ignored; a service should still stop on it.
    try:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    except ValueError:  # not the main thread (tests calling main() from a thread)
        pass
    if procs > 1:
        return _run_processes(args, robots, procs, scenario.name)
    return _serve(args, models, scenario, world_map, robots)


def _serve(args: argparse.Namespace, models, scenario, world_map, robots: int, *, first: int = 1,
           fleet: int | None = None, port: int | None = None, on_ready=None, stop=None) -> int:
    """Run robots first .. first + robots - 1 of a fleet of `fleet` here until SIGINT/SIGTERM (or
    `stop` is set); print their ready lines, or hand their endpoints to `on_ready` (a process of
    --processes)."""
    from sim_server.listeners import LOCKSTEP_SPIN_S
    from sim_server.server import EmulatorServer

    server = EmulatorServer(
        models, scenario, host=args.host, port=args.port if port is None else port, robots=robots,
        pty=args.pty, speed=args.speed, allow_lockstep=args.lockstep, seed=args.seed, world_map=world_map,
        first_robot=first, fleet_size=fleet,
    )
    from . import _ros2

    ros2 = _ros2.sim_options(args)  # before binding: bad ROS 2 flags fail fast (2/69/78)
    truth = _truth_session(args, ros2 is not None)  # before binding: a bad Zenoh config fails fast (78/69)
    publisher = None
    fox = None
    try:
        from ._foxglove import foxglove_from_args

        fox = foxglove_from_args(args)  # a taken port fails now (69)
        if truth is None and ros2 is None and fox is None:
            # The robot thread has the process to itself: it may busy-poll between lockstep steps.
            server.lockstep_spin_s = LOCKSTEP_SPIN_S if server.allow_lockstep and server.robots == 1 else 0.0
        server.start()
        # What start-up made (modules, parameter sets, the map and its index) lives as long as the
        # process: frozen, a full garbage collection does not walk it again, which would hold the
        # GIL every robot thread of the process needs for its next SIP.
        gc.collect()
        gc.freeze()
    except BaseException:
        if truth is not None:
            truth.close()
        if fox is not None:
            fox.close()
        raise
    try:
        if truth is not None or fox is not None:
            from ..service.sim_truth import TruthPublisher

            in_map = getattr(server, "world", None) is not None
            nodes = None if ros2 is None else (
                lambda rid: [_ros2.sim_node(ros2, truth, rid, server.robots, in_map=in_map)])
            publisher = TruthPublisher(server, truth, [fox], robot_sinks=nodes).start()
        if on_ready is not None:
            on_ready(server.endpoints)
        else:
            for ep in server.endpoints:
                node = None if ros2 is None else _ros2.describe(
                    _ros2.sim_namespace(ros2, ep["robot"], server.robots), ep["robot"],
                    f"{ros2.node_name}_sim")
                print(ready_line(ep, args.json, scenario.name, node), flush=True)
        # The dispatcher turns SIGTERM into Terminated (a KeyboardInterrupt) in this thread.
        forever = stop if stop is not None else threading.Event()
        while not forever.wait(1.0):
            if not server.running:
                print("patrolbot sim: error: the emulator threads stopped", file=sys.stderr)
                return 1
    except KeyboardInterrupt:
        pass  # SIGINT/SIGTERM: a requested, clean stop
    finally:
        if publisher is not None:
            publisher.close()
        server.stop()
        if truth is not None:
            truth.close()
        if fox is not None:
            fox.close()
    return 0


# ---- several processes -----------------------------------------------------------------------
# The robots of one emulator process share its interpreter lock: a large fleet in a map (each SIP
# casting 16 sonar rays) saturates one core and delays every robot's next SIP, which a fleet of
# real robots, each with its own microcontroller, never does. --processes splits the fleet into
# slices of consecutive robots, one process each (robot ids, serials, seeds and ports as in one).

def _slices(robots: int, procs: int) -> list[tuple[int, int]]:
    """(first robot, count) of each process: consecutive, sizes differing by at most one."""
    out, first = [], 1
    for k in range(procs):
        n = robots // procs + (1 if k < robots % procs else 0)
        out.append((first, n))
        first += n
    return out


def _run_processes(args: argparse.Namespace, robots: int, procs: int, scenario_name: str) -> int:
    import multiprocessing as mp
    from multiprocessing.connection import wait

    from ..errors import PatrolbotError

    ctx = mp.get_context("spawn")
    shards = []  # (process, our end of its pipe, its first robot): it sends its endpoints; closing
    # our end stops it
    try:
        for first, n in _slices(robots, procs):
            port = 0 if not args.port else args.port + first - 1
            ours, theirs = ctx.Pipe()
            pr = ctx.Process(target=_shard, args=(args, first, n, robots, port, theirs),
                             name=f"patrolbot-sim-{first}", daemon=True)
            pr.start()
            theirs.close()
            shards.append((pr, ours, first))
        endpoints: list[dict] = []  # in robot order: the slices are consecutive
        for pr, conn, first in shards:
            try:
                kind, payload = conn.recv()
            except EOFError:
                raise PatrolbotError(f"the emulator process of robots from {first} ended while "
                                     f"starting (exit {pr.exitcode})") from None
            if kind == "error":
                raise payload
            endpoints += payload
        for ep in endpoints:
            print(ready_line(ep, args.json, scenario_name), flush=True)
        while True:  # until SIGINT/SIGTERM, or a process ends (its pipe reads EOF)
            for ended in wait([conn for _, conn, _ in shards], timeout=1.0):
                pr, _, first = next(sh for sh in shards if sh[1] is ended)
                pr.join(2.0)
                print(f"patrolbot sim: error: the emulator process of robots from {first} "
                      f"stopped (exit {pr.exitcode})", file=sys.stderr)
                return 1
    except KeyboardInterrupt:
        return 0  # SIGINT/SIGTERM: a requested, clean stop
    finally:
        for _, conn, _ in shards:
            conn.close()  # each process reads EOF and stops its robots
        for pr, _, _ in shards:
            pr.join(10.0)
        for pr, _, _ in shards:
            if pr.is_alive():
                pr.kill()
                pr.join(2.0)


def _shard(args: argparse.Namespace, first: int, n: int, robots: int, port: int, conn) -> None:
    """One process of --processes: robots first .. first + n - 1 until the parent closes its end of
    `conn` (or ends: the same end of file)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops it (a terminal's Ctrl-C reaches all)
    from ..errors import PatrolbotError

    class _Stop:
        def wait(self, timeout: float) -> bool:
            return conn.poll(timeout)  # the parent's end closed: end of file, readable

    try:
        models, scenario, world_map = _inputs(args)
        per_robot = models * robots if len(models) == 1 else models
        _serve(args, per_robot[first - 1:first - 1 + n], scenario, world_map, n, first=first, fleet=robots,
               port=port, on_ready=lambda eps: conn.send(("ready", eps)), stop=_Stop())
    except PatrolbotError as exc:  # raised again in the parent: its one line and exit code
        conn.send(("error", exc))
    except Exception as exc:  # noqa: BLE001 - reported by the parent as one line
        conn.send(("error", PatrolbotError(f"the emulator process of robots from {first}: "
                                           f"{type(exc).__name__}: {exc}")))


def _truth_session(args: argparse.Namespace, ros2: bool = False):
    """The Zenoh session for sim/truth, or None (no Zenoh flag and no --ros2, or --no-zenoh)."""
    from ._zenoh import zenoh_explicit, zenoh_from_args

    if getattr(args, "no_zenoh", False) or not (zenoh_explicit(args) or ros2):
        return None
    conf = zenoh_from_args(args)
    if conf is None:
        return None
    if ros2:
        from ._ros2 import enable_timestamping

        enable_timestamping(conf)
    from ..telemetry.zenoh_sink import open_session

    return open_session(conf)
