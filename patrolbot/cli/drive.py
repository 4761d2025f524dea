"""`patrolbot drive ROBOT (--vel MM_S [--rotvel DEG_S] | --wheels L,R) --duration S [--json]`."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING

from ..app import preflight
from ..errors import LinkError, Terminated, UsageError
from ._common import add_protect_arguments, add_robot_argument, open_robot_from_args
from .exits import EXIT_INTERRUPTED, EXIT_TERMINATED

if TYPE_CHECKING:
    from ..driver.state import RobotState

SETTLE_S = 3.0  # robot-time allowance to come to rest after the stop


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "drive", help="drive a robot for a while, stop, report the pose change",
        description="Drive with VEL/RVEL or VEL2 for --duration seconds (robot time), stop, wait for rest, "
                    "report start and final pose and the distance travelled. Speeds are mm/s and deg/s "
                    "(ARCOS's units); a speed below the firmware's resolution (a value typed in m/s) or "
                    "above the robot's limit is refused, never clipped. Ctrl-C stops the robot and "
                    "reports the final pose (exit 130).",
        epilog="examples:\n  patrolbot drive sim:// --vel 300 --duration 2\n"
               "  patrolbot drive tcp://127.0.0.1:8101 --vel 200 --rotvel 10 --duration 3 --json\n"
               "  patrolbot drive /dev/ttyUSB0 --wheels 200,400 --duration 1",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_robot_argument(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--vel", type=float, metavar="MM_S",
                   help="translational velocity in mm/s (ARCOS's unit: 300 is 0.3 m/s)")
    g.add_argument("--wheels", metavar="L_MM_S,R_MM_S",
                   help="left,right wheel velocities in mm/s (VEL2; resolution Vel2Divisor, 20 mm/s)")
    p.add_argument("--rotvel", type=float, default=0.0, metavar="DEG_S",
                   help="rotational velocity with --vel, in deg/s (+ ccw; 10 is 0.17 rad/s)")
    p.add_argument("--duration", type=float, required=True, metavar="S",
                   help="how long to drive, in seconds of robot time")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_protect_arguments(p)
    p.set_defaults(func=run)


def _pose(state):
    return state.pose  # the source chosen by --pose-source


def _parse_wheels(text: str) -> tuple[float, float]:
    try:
        left, right = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--wheels {text!r}: expected L,R in mm/s, e.g. 200,400") from None
    if not (math.isfinite(left) and math.isfinite(right)):
        raise UsageError(f"--wheels {text!r}: values must be finite")
    return left, right


def run(args: argparse.Namespace) -> int:
    if not math.isfinite(args.duration) or args.duration < 0:
        raise UsageError(f"--duration must be >= 0 seconds, got {args.duration}")
    wheels = _parse_wheels(args.wheels) if args.wheels is not None else None
    if args.vel is not None and not (math.isfinite(args.vel) and math.isfinite(args.rotvel)):
        raise UsageError("--vel and --rotvel must be finite numbers")
    if wheels is not None and args.rotvel:
        raise UsageError("--rotvel goes with --vel, not with --wheels")
    if wheels is not None:
        for flag, v in (("--wheels (left)", wheels[0]), ("--wheels (right)", wheels[1])):
            preflight.check_speed_mm_s(flag, v)
    else:
        preflight.check_speed_mm_s("--vel", args.vel)
        preflight.check_rotvel_deg_s("--rotvel", args.rotvel)
    robot = open_robot_from_args(args)
    sips = 0
    distance = 0.0
    stopped = False
    interrupted: str | None = None
    sent = False
    start = last = None
    contact = _Contact()
    try:
        lim = robot.limits  # refused above the robot's limits, never clipped
        if wheels is not None:
            div = robot.params.client.vel2_divisor if robot.params is not None else 20
            for flag, v in (("--wheels (left)", wheels[0]), ("--wheels (right)", wheels[1])):
                preflight.check_speed_mm_s(flag, v, lim.trans_max, resolution_mm_s=div,
                                           what=f"VEL2 (Vel2Divisor {div})")
        else:
            preflight.check_speed_mm_s("--vel", args.vel, lim.trans_max)
            preflight.check_rotvel_deg_s("--rotvel", args.rotvel, lim.rot_max)
        start = last = robot.next_state(timeout=2.0)
        prev = _pose(start)
        t0 = start.robot_time
        try:
            sent = (robot.vel2(*wheels) if wheels is not None else robot.vel_rotvel(args.vel, args.rotvel))
            while last.robot_time - t0 < args.duration:
                last = robot.next_state(timeout=2.0)
                contact.add(last)
                sips += 1
                p = _pose(last)
                distance += math.hypot(p.x - prev.x, p.y - prev.y)
                prev = p
        except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM (Terminated): stop, then report
            interrupted = "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"
        prot = robot.protection  # what the protective layer did to the drive (before the stop)
        robot.stop()
        t_stop = last.robot_time
        try:
            while last.robot_time - t_stop < SETTLE_S:
                last = robot.next_state(timeout=2.0)
                sips += 1
                p = _pose(last)
                distance += math.hypot(p.x - prev.x, p.y - prev.y)
                prev = p
                if abs(last.v) < 0.002 and abs(last.w) < 0.005 and last.robot_time - t_stop > 0.15:
                    stopped = True
                    break
        except KeyboardInterrupt as exc:  # a second one: report what is known now
            interrupted = interrupted or ("SIGTERM" if isinstance(exc, Terminated) else "SIGINT")
        final = last
        health = robot.health
    except LinkError:
        raise
    finally:
        robot.close()  # VEL 0, RVEL 0, ENABLE 0, CLOSE
    sp, fp = _pose(start), _pose(final)
    out = {
        "robot": args.robot,
        "robot_id": robot.info.robot_id if robot.info else None,
        "command": ({"wheels_mm_s": list(wheels)} if wheels is not None
                    else {"vel_mm_s": args.vel, "rotvel_deg_s": args.rotvel}),
        "accepted": bool(sent),
        "duration_s": args.duration,
        "start": {"x": sp.x, "y": sp.y, "theta": sp.theta},
        "final": {"x": fp.x, "y": fp.y, "theta": fp.theta},
        "distance_m": distance,
        "stopped": stopped,
        "interrupted": interrupted,
        "pose_source": args.pose_source,
        "truth_final": (None if final.truth is None
                        else {"x": final.truth.x, "y": final.truth.y, "theta": final.truth.theta}),
        "sips": sips,
        "checksum_errors": health.checksum_errors,
        "protection": prot.as_dict(),
        "contact": contact.as_dict(),
    }
    code = {None: 0, "SIGINT": EXIT_INTERRUPTED, "SIGTERM": EXIT_TERMINATED}[interrupted]
    if args.json:
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
        return code
    if not sent:
        print("warning: the robot refused the motion command (motors disabled or e-stop pressed)")
    print(f"start   x {sp.x:+.3f} m  y {sp.y:+.3f} m  theta {math.degrees(sp.theta):+.1f} deg")
    print(f"final   x {fp.x:+.3f} m  y {fp.y:+.3f} m  theta {math.degrees(fp.theta):+.1f} deg")
    rest = "" if stopped else ", not yet at rest"
    driven = f"{last.robot_time - t0:.1f} s of {args.duration:g} s" if interrupted else f"{args.duration:g} s"
    print(f"driven  {distance:.3f} m in {driven} ({sips} SIPs){rest}")
    if prot.limit in ("slow", "stop", "bumper"):
        print(f"limited by the protective layer ({prot.limit}): {prot.cause}")
    if contact.text():
        print(f"contact {contact.text()}")
    if interrupted:
        print(f"interrupted ({interrupted}): robot stopped{'' if stopped else ' (still slowing down)'}, "
              "motors disabled, link closed")
    return code


class _Contact:
    """What the SIPs said of contact during the drive: the stall bits (the wheels pushing and not
    turning) and the bumper segments that closed, at any time (after the stop they open again)."""

    def __init__(self) -> None:
        self.stall_s = {"left": 0, "right": 0}
        self.front: set[int] = set()
        self.rear: set[int] = set()

    def add(self, st: RobotState) -> None:
        self.stall_s["left"] += bool(st.stall_left)
        self.stall_s["right"] += bool(st.stall_right)
        self.front.update(i for i, b in enumerate(st.bumpers_front) if b)
        self.rear.update(i for i, b in enumerate(st.bumpers_rear) if b)

    def as_dict(self) -> dict[str, object]:
        """SIPs with each stall bit set, and the bumper segments that closed (front 0: leftmost)."""
        return {"stall_sips": dict(self.stall_s), "front_bumpers": sorted(self.front),
                "rear_bumpers": sorted(self.rear)}

    def text(self) -> str:
        parts = [f"{side} wheel stalled in {n} SIPs" for side, n in self.stall_s.items() if n]
        if self.front:
            parts.append("front bumper " + ", ".join(map(str, sorted(self.front))) + " pressed")
        if self.rear:
            parts.append("rear bumper " + ", ".join(map(str, sorted(self.rear))) + " pressed")
        return "; ".join(parts)
