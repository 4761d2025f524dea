"""`patrolbot run ROBOT --trajectory NAME|FILE [...]`: track a trajectory, print Table II (or --json)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING, Any

from ..app import preflight
from ..errors import PatrolbotError, UsageError
from ._common import ROBOT_HELP, log_file
from ._progress import ProgressLine, is_tty, tracking_progress

if TYPE_CHECKING:
    from ..app.loop import RunResult
    from ..app.plan import RunPlan, RunRequest

CONTROLLERS = ("smc", "smc-paper", "smc-paper-surface", "kanayama")


class NotConfirmed(PatrolbotError):
    """The person at the terminal did not confirm the run (exit 1)."""

EPILOG = """examples:
  patrolbot run sim:// --trajectory fig5
  patrolbot run sim://case-b --trajectory fig5 --initial-error 0.3,0.3,0 --json
  patrolbot run sim:// --trajectory circle --controller kanayama --log circle.mcap
  patrolbot run tcp://127.0.0.1:8101 --trajectory fig5 --dry-run     # check everything, move nothing
  patrolbot run tcp://127.0.0.1:8101 --trajectory fig5 --command vel2 --yes
  patrolbot run /dev/ttyUSB0 --trajectory my-path.yaml --pose-source encoder
  mkdir -p runs && patrolbot run tcp://127.0.0.1:8101 --trajectory fig5 --resume 5 --log runs/

Before the robot moves the trajectory is checked (a path larger than --max-extent or longer than
--max-duration, or an --initial-error beyond 2 m, is taken for a unit mistake and refused) and
summed up in one line (length, duration, extent, peak speeds). On a real robot (serial or tcp://,
anything but sim://) it then asks for a confirmation on the terminal; --yes skips the question
(needed when stdin is not a terminal). --dry-run checks everything, connects with the motors off,
reports the robot and moves nothing.
On sim:// the emulator runs in lockstep (as fast as possible) unless --realtime; on tcp:// and
serial robots the loop runs in real time, one control step per SIP (Ts = 100 ms). On a terminal a
progress line shows the trajectory time, the distance driven and the tracking errors (stderr;
not with --json).
The driver's protective layer is on unless --protect off: near an obstacle its sonar sees in the
path the robot slows down, at the clearance it stops, and the run then ends ("obstacle 0.24 m
ahead (sonar 3, 4)") or waits for the way to clear (--on-obstacle wait:S); a bumper contact ends
it with the motors disabled. With a map and the robot's pose in it (sim:// with --map, or --map and
--map-pose for a real robot) the planned path is checked first: a path whose swept body comes
closer to the map than the clearance is refused before anything moves (exit 78, as an implausible
trajectory), with one line naming where it meets the wall.
exit codes: 0 completed (or a dry run that found nothing wrong), 1 aborted (stale link, refused
motion, an obstacle in the way, error) or not confirmed, 130/143 interrupted, 2 usage, 69 robot
unavailable, 74 log not writable, 78 bad configuration (also a trajectory file that is missing or
implausible).
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run", help="track a trajectory with the sliding-mode controller, print the Table II metrics",
        description="Track a reference trajectory at Ts = 100 ms (one step per SIP) with the corrected "
                    "sliding-mode law (or a variant / Kanayama), stop safely at the end (+ settle), on "
                    "a stale link, on Ctrl-C/SIGTERM and on any error, and print the paper's Table II "
                    "metrics against the estimated pose and, on the emulator, against ground truth.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("robot", metavar="ROBOT", help=ROBOT_HELP)
    p.add_argument("--trajectory", required=True, metavar="NAME|FILE",
                   help="a name under configs/trajectories/ (fig5, fig5-fast, circle, figure8, "
                        "rounded-square) or a YAML file (metres, m/s, rad/s)")
    p.add_argument("--controller", choices=CONTROLLERS, default="smc",
                   help="smc (corrected, default), smc-paper (the paper's (27)-(29) as printed), "
                        "smc-paper-surface (the paper's lateral surface), kanayama (baseline)")
    p.add_argument("--gains", metavar="NAME|FILE", help="gains file (default: the controller's own "
                   "under configs/controllers/)")
    p.add_argument("--initial-error", default="0,0,0", metavar="X_M,Y_M,THETA_DEG",
                   help="start that far off the reference, in its frame: X metres ahead, Y metres left, "
                        "THETA degrees (default 0,0,0; the paper's Fig. 9 is 0.3,0.3,0; at most 2 m)")
    p.add_argument("--pose-source", choices=("sip", "encoder"), default="sip",
                   help="pose from the SIP odometry (default) or the encoder-tick estimator")
    p.add_argument("--command", dest="command_mode", choices=("vel", "vel2"), default="vel",
                   help="VEL + RVEL (default) or VEL2 wheel speeds from (30)")
    p.add_argument("--predict", default=None, metavar="off|auto|MS",
                   help="latency-aware control: predict the state at the moment the command takes "
                        "effect, over a delay estimated online (auto), fixed (MS milliseconds) or not "
                        "at all (off); default: smc uses the robot's client.control_delay_ms (null: "
                        "auto), the other controllers off")
    p.add_argument("--settle", type=float, default=5.0, metavar="S",
                   help="keep tracking S seconds after the reference ends (default 5)")
    p.add_argument("--log", metavar="FILE.mcap|DIR/",
                   help="write an MCAP log of the run; a folder gets run-YYYYmmdd-HHMMSS.mcap inside it "
                        "(the folder must exist)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object (last line)")
    p.add_argument("--realtime", action="store_true",
                   help="on sim://, run in real time instead of lockstep")
    p.add_argument("--scenario", metavar="NAME|FILE",
                   help="emulator scenario for sim:// (same as sim://NAME), e.g. case-b, slip, latency")
    p.add_argument("--set", dest="sim_set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key for sim:// (repeatable), e.g. latency.delay_ms=20")
    from ._common import MAP_HELP, START_HELP

    p.add_argument("--map", metavar="NAME|FILE", default=None,
                   help=MAP_HELP + "; on sim:// the emulator runs in it (default: the scenario's world.map)")
    p.add_argument("--start", metavar="X_M,Y_M,DEG", default=None, help=START_HELP + " (sim:// only)")
    p.add_argument("--map-pose", metavar="X_M,Y_M,DEG", default=None,
                   help="where a real robot stands in --map now (metres, metres, degrees): the planned "
                        "path is then checked against the map before the robot moves, as on sim://")
    p.add_argument("--robot-params", metavar="NAME|FILE",
                   help="robot parameter file (default: chosen from the robot's subclass)")
    p.add_argument("--no-anchor", action="store_true",
                   help="use the trajectory in the odometry frame as written (default: anchored at "
                        "the robot's start pose plus --initial-error)")
    p.add_argument("--baud", type=int, default=None, metavar="BAUD",
                   help="serial baud rate to start at (bit/s)")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="give up connecting after S seconds (default 10)")
    p.add_argument("--robot-id", default=None, help="robot id for topics and logs")
    p.add_argument("--link-timeout", type=float, default=0.5, metavar="S",
                   help="link lost after S seconds without a SIP (default 0.5)")
    p.add_argument("--stale", type=float, default=0.3, metavar="S",
                   help="stop and abort when no SIP arrives for S seconds (default 0.3)")
    p.add_argument("--resume", type=float, default=0.0, metavar="S",
                   help="on a stale link or link loss, stay stopped, reconnect and resume the "
                        "trajectory where it paused if fresh state comes within S seconds "
                        "(default 0: abort); the result counts resumes/outage_s and is degraded")
    safety = p.add_argument_group("before the robot moves")
    safety.add_argument("-y", "--yes", action="store_true",
                        help="on a real robot (not sim://), start without asking for a confirmation")
    safety.add_argument("--dry-run", action="store_true",
                        help="check the trajectory, gains, configuration and log path, connect with the "
                             "motors off and report the robot; move nothing")
    safety.add_argument("--max-extent", type=float, default=preflight.MAX_EXTENT_M, metavar="M",
                        help=f"refuse a trajectory wider or taller than M metres (default "
                             f"{preflight.MAX_EXTENT_M:g}: waypoints in mm or cm are caught)")
    safety.add_argument("--max-duration", type=float, default=preflight.MAX_DURATION_S, metavar="S",
                        help=f"refuse a trajectory longer than S seconds "
                             f"(default {preflight.MAX_DURATION_S:g})")
    from ._common import add_protect_arguments

    add_protect_arguments(safety)
    safety.add_argument("--on-obstacle", default="abort", metavar="abort|wait:S",
                        help="when an obstacle is in the way (the protective layer stopped the robot "
                             "at the clearance, or a bumper closed): abort the run (default), or stop "
                             "and wait up to S seconds for the way to clear, then go on (wait:5)")
    from ._foxglove import add_foxglove_argument
    from ._zenoh import add_zenoh_arguments

    add_zenoh_arguments(p)
    add_foxglove_argument(p)
    from ._ros2 import add_ros2_arguments

    add_ros2_arguments(p, log_format=True, what="the run (odom, /tf, reference_path, tracking_error, ...)")
    p.set_defaults(func=run)


def parse_initial_error(text: str) -> tuple[float, float, float]:
    """'X,Y,THETA_DEG' -> (m, m, rad), refused when it is implausible (a unit mistake)."""
    try:
        x, y, th = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--initial-error {text!r}: expected X_M,Y_M,THETA_DEG, e.g. 0.3,0.3,0") from None
    if not all(math.isfinite(v) for v in (x, y, th)):
        raise UsageError(f"--initial-error {text!r}: values must be finite")
    ie = (x, y, math.radians(th))
    preflight.check_initial_error(ie)
    return ie


def _positive(name: str, value: float) -> float:
    if not (math.isfinite(value) and value > 0):
        raise UsageError(f"{name} must be a positive number of seconds, got {value}")
    return value


def request_from_args(args: argparse.Namespace) -> RunRequest:
    """The flags as a RunRequest, each checked on its own (UsageError naming the flag); `args.log`
    becomes the log file a --log folder stands for."""
    from controller.predictor import parse_predict

    from ..app.plan import RunRequest
    from ._common import parse_start
    from ._ros2 import log_paths

    if not (math.isfinite(args.settle) and args.settle >= 0):
        raise UsageError(f"--settle must be >= 0 seconds, got {args.settle}")
    _positive("--timeout", args.timeout)
    _positive("--link-timeout", args.link_timeout)
    _positive("--stale", args.stale)
    if not (math.isfinite(args.resume) and args.resume >= 0):
        raise UsageError(f"--resume must be >= 0 seconds, got {args.resume}")
    for flag, value in (("--max-extent", args.max_extent), ("--max-duration", args.max_duration)):
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"{flag} must be a positive number, got {value}")
    ie = parse_initial_error(args.initial_error)
    from ..app.obstacle import parse_on_obstacle
    from ._common import protect_options

    parse_on_obstacle(args.on_obstacle)  # UsageError naming the forms
    prot = protect_options(args)
    try:
        predict = parse_predict(args.predict)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    start = parse_start(args.start)
    map_pose = _map_pose(args)
    args.log = log_file(args.log, "run")
    json_log, _ = log_paths(args, args.log)  # (the ROS 2 log is a sink: see _ros2.run_setup)
    return RunRequest(
        robot=args.robot, trajectory=args.trajectory, controller=args.controller, gains=args.gains,
        initial_error=ie, pose_source=args.pose_source, command=args.command_mode, settle_s=args.settle,
        anchor=not args.no_anchor, realtime=True if args.realtime else None, predict=predict,
        scenario=args.scenario, sim_overrides=tuple(args.sim_set), robot_params=args.robot_params,
        robot_id=args.robot_id, baud=args.baud, connect_timeout_s=args.timeout,
        link_timeout_s=args.link_timeout, stale_s=args.stale, resume_s=args.resume, log_path=json_log,
        bounds=preflight.Bounds(args.max_extent, args.max_duration), map=args.map,
        start=None if start is None else (start[0], start[1], math.radians(start[2])),
        protect=prot.get("protect"), clearance_m=prot.get("protect_clearance_m"),
        on_obstacle=args.on_obstacle, map_pose=map_pose)


def _map_pose(args: argparse.Namespace) -> tuple[float, float, float] | None:
    """--map-pose X,Y,DEG -> (m, m, rad); it needs --map and a robot that is not sim://."""
    text = args.map_pose
    if text is None:
        return None
    if args.map is None:
        raise UsageError("--map-pose says where the robot stands in a map: give the map with --map")
    if str(args.robot).startswith("sim://"):
        raise UsageError("--map-pose is for a real robot; on sim:// the emulator starts where --start (or "
                         "the map's RobotHome) says")
    try:
        x, y, deg = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--map-pose {text!r}: expected X_M,Y_M,DEG, e.g. 1.0,2.0,90") from None
    if not all(math.isfinite(v) for v in (x, y, deg)) or max(abs(x), abs(y)) > 100_000:
        raise UsageError(f"--map-pose {text!r}: finite metres (not millimetres) and degrees")
    return x, y, math.radians(deg)


def run(args: argparse.Namespace) -> int:
    from ..app.plan import build_plan
    from ._ros2 import check_zenoh

    # everything that can be checked before the robot is opened: the flags, then the plan (the
    # trajectory within the robot's limits and the plausibility bounds, the gains for the
    # controller, the scenario), then the Zenoh configuration
    plan = build_plan(request_from_args(args))
    check_zenoh(args)
    if not getattr(args, "no_zenoh", False):
        from ._zenoh import zenoh_from_args

        zenoh_from_args(args)
    summary = preflight.summary(plan.reference, plan.loop.initial_error, plan.loop.settle_s)
    say = (lambda *a: print(*a, file=sys.stderr, flush=True)) if args.json else \
        (lambda *a: print(*a, flush=True))
    from ._foxglove import foxglove_from_args

    # a taken port fails now (69), before anything is printed or the robot is opened
    fox = None if args.dry_run else foxglove_from_args(args)
    progress = ProgressLine(enabled=not args.json)
    try:
        say(preflight.format_summary(summary))
        if args.dry_run:
            return _dry_run(args, plan, summary, say)
        if not plan.is_sim and not args.yes:
            _confirm(args)
        result = _run(args, plan, fox, tracking_progress(progress, plan.reference.duration + args.settle))
    finally:
        progress.clear()
        if fox is not None:
            fox.close()
    out = result.as_dict()
    if args.json:
        print(json.dumps(out, separators=(",", ":")))
    else:
        print(format_result(out))
    sys.stdout.flush()
    if result.interrupted == "SIGTERM":
        return 143
    if result.interrupted == "SIGINT":
        return 130
    return 1 if result.aborted else 0


def _confirm(args: argparse.Namespace) -> None:
    """A real robot is about to move: ask on the terminal, or refuse without one."""
    if not is_tty(sys.stdin):
        raise UsageError(f"{args.robot} is not sim://, so it may be a real robot: give --yes to start "
                         "without a confirmation (stdin is not a terminal), or --dry-run to check "
                         "without moving")
    print(f"patrolbot run: {args.robot} is not sim://, so it may be a real robot, and it is about to "
          "drive this trajectory: make room and keep the e-stop in reach. Start? [y/N] ", end="",
          file=sys.stderr, flush=True)
    answer = sys.stdin.readline().strip().lower()
    if answer not in ("y", "yes"):
        raise NotConfirmed("not started (not confirmed): nothing moved")


def _dry_run(args: argparse.Namespace, plan: RunPlan, summary: dict[str, Any], say: Any) -> int:
    """Connect with the motors off, report the robot, close; no motion command is sent."""
    from ..driver.options import RobotOptions
    from ..driver.robot import Robot

    assert plan.address is not None  # `patrolbot run` always names its robot
    o = plan.options  # the plan's connection settings, with the motors off and no lockstep
    robot = Robot(plan.address, RobotOptions(
        baud=o.baud, enable_motors=False, lockstep=False, robot_id=o.robot_id,
        connect_timeout_s=o.connect_timeout_s, tcp_connect_timeout_s=o.tcp_connect_timeout_s,
        link_timeout_s=o.link_timeout_s, transport_options=o.transport_options))
    robot.connect()
    try:
        found = preflight.robot_check(robot, plan.reference)
    finally:
        robot.close()
    if args.json:
        print(json.dumps({"dry_run": True, "trajectory": summary, "robot": found,
                          "log": args.log, "ok": not found["problems"]}, separators=(",", ":")))
    else:
        motors = {None: "unknown", True: "enabled", False: "disabled"}[found["motors_enabled"]]
        batt = "unknown" if found["battery_v"] is None else f"{found['battery_v']:.1f} V"
        say(f"robot {found['robot_id']} ({found['name']} / {found['subclass']}) on {found['robot']}: "
            f"battery {batt}, motors {motors}, limits {found['limits_mm_s_deg_s'][0]:g} mm/s and "
            f"{found['limits_mm_s_deg_s'][1]:g} deg/s")
        for problem in found["problems"]:
            say(f"problem: {problem}")
        if args.log:
            say(f"log would be written to {args.log}")
    say("dry run: " + ("nothing wrong found" if not found["problems"] else "the run would not go well")
        + "; nothing moved")
    return 0 if not found["problems"] else 1


def _run(args: argparse.Namespace, plan: RunPlan, fox: Any, on_cycle: Any) -> RunResult:
    from ..app.runner import run_tracking
    from ._ros2 import run_setup

    return run_tracking(plan, sinks=run_setup(args, plan, extra=[fox]), on_cycle=on_cycle,
                        on_ready=_freeze_setup)


def _freeze_setup(_robot: Any) -> None:
    """Set-up is done (modules, parameter sets, the map, the law, the sinks): frozen, those objects
    are not walked again by a full garbage collection, a pause of 10-30 ms inside a cycle otherwise
    (as `patrolbot sim` does after its start-up). Only the command does this, not the library: a
    program that calls run_tracking itself keeps its own collector settings."""
    import gc

    gc.freeze()


TABLE_ROWS = (
    ("max |xe|", "max_xe_m", "m", "{:.4f}"), ("RMS xe", "rms_xe_m", "m", "{:.4f}"),
    ("max |ye|", "max_ye_m", "m", "{:.4f}"), ("RMS ye", "rms_ye_m", "m", "{:.4f}"),
    ("max |θe|", "max_theta_e_deg", "deg", "{:.2f}"), ("RMS θe", "rms_theta_e_rad", "rad", "{:.4f}"),
    ("convergence", "convergence_s", "s", "{:.1f}"),
)


def format_result(out: dict[str, Any], paper: bool = True) -> str:
    """Table II-style text: estimated pose, ground truth (if any), the paper's bar."""
    from controller.metrics import PAPER_BAR, PAPER_CONVERGENCE_S

    est, tru = out.get("metrics") or {}, out.get("truth_metrics")
    cols = ["estimated"] + (["truth"] if tru else []) + (["paper bar"] if paper else [])
    lines = [f"{out.get('controller')} on {out.get('trajectory')} ({out.get('robot')}, "
             f"{'lockstep' if out.get('lockstep') else 'real time'})",
             f"{'':<16}" + "".join(f"{c:>12}" for c in cols)]

    def cell(v: Any, fmt: str) -> str:
        return f"{'-':>12}" if v is None else f"{fmt.format(v):>12}"

    for label, key, unit, fmt in TABLE_ROWS:
        row = f"{label + ' (' + unit + ')':<16}{cell(est.get(key), fmt)}"
        if tru:
            row += cell(tru.get(key), fmt)
        if paper:
            row += cell(PAPER_BAR.get(key, PAPER_CONVERGENCE_S if key == "convergence_s" else None), fmt)
        lines.append(row)
    status = "ABORTED: " + str(out.get("reason")) if out.get("aborted") else "completed"
    if out.get("resumes"):
        status += f" (degraded: {out['resumes']} resume(s), {out.get('outage_s', 0):.2f} s lost)"
    lines.append(f"{status}; {out.get('cycles')} cycles, {out.get('duration_s', 0):.1f} s trajectory time, "
                 f"{out.get('late')} late, {out.get('missed')} missed, {out.get('wall_s', 0):.2f} s wall")
    ext, pred = out.get("extended") or {}, out.get("predict") or {}
    if ext.get("ci_w") is not None:
        extra = f"chattering index ci_w {ext['ci_w']:.2f} (TV(ω_cmd)/TV(ω_d))"
        if ext.get("max_v_cmd") is not None:
            extra += f"; max |v_cmd| {ext['max_v_cmd']:.3f} m/s, max |ω_cmd| {ext['max_w_cmd']:.3f} rad/s"
        lines.append(extra)
    if pred:
        lines.append(f"predictor: {pred.get('mode')}, delay {pred.get('delay_ms')} ms"
                     + (" (estimated)" if pred.get("mode") == "auto" else ""))
    from ..app.obstacle import footer

    prot = footer(out.get("protection"))
    if prot:
        lines.append(prot)
    if out.get("log"):
        lines.append(f"log: {out['log']}")
    return "\n".join(lines)
