"""`patrolbot teleop ROBOT` / `patrolbot teleop --zenoh ROBOT_ID`: drive a robot from the keyboard."""

from __future__ import annotations

import argparse
import logging
import math
import os
import select
import signal
import sys
import termios
import time
import tty
from typing import Any

from ..errors import UsageError

EPILOG = """keys:
  up / w     faster (by --vel-step)        down / s    slower, then backwards
  left / a   turn left more (--rotvel-step)  right / d  turn right more
  space      stop (setpoint zero)          e           e-stop (latched; r re-enables the motors)
  q          quit (robot stopped, terminal restored); Ctrl-C too
  any other key keeps the current setpoint alive: hold one to cruise.
dead man: no key for --deadman seconds (0.5), the terminal losing focus, or Ctrl-Z stops the robot
and zeroes the setpoint. The status (six lines within 80 columns) shows commanded and measured v
(mm/s) and ω (deg/s, as the dashboard), the motors, the e-stop button, the battery, the link, the
dead man or why the robot is at rest, the protective layer (why the speed is limited: an obstacle
in the path, a bumper; else the nearest obstacle ahead and behind) and the last message.

examples:
  patrolbot teleop sim://                      (the bundled emulator, in real time)
  patrolbot teleop tcp://127.0.0.1:8101 --max-vel 400 --max-rotvel 45
  patrolbot teleop /dev/ttyUSB0
  patrolbot teleop --zenoh emu0001             (through a running `patrolbot serve`)
exit codes: 0 quit with q, 2 usage (or stdin is not a terminal), 69 robot or serve unavailable,
130 Ctrl-C, 143 SIGTERM; the robot is stopped in every case.
"""

ENTER = "\x1b[?1004h\x1b[?25l"  # report focus in/out; hide the cursor
LEAVE = "\x1b[?1004l\x1b[?25h"
DRAW_PERIOD_S = 0.1


def register(subparsers: argparse._SubParsersAction) -> None:
    from ._common import ROBOT_HELP, add_robot_params_argument
    from ._zenoh import add_zenoh_arguments

    p = subparsers.add_parser(
        "teleop", help="drive a robot from the keyboard (dead man, e-stop, status line)",
        description="Drive ROBOT with the arrow keys or WASD in steps of speed and turn rate, with a "
                    "dead man (no key for 0.5 s stops it), a status line, and the robot stopped and "
                    "the terminal restored on exit. With --zenoh, ROBOT_ID is a robot served by a "
                    "running `patrolbot serve`: commands go to its cmd/vel (its watchdog and limits "
                    "apply). Limits come from the robot's parameter set (the service's with --zenoh), "
                    "tightened by --max-vel/--max-rotvel.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("robot", metavar="ROBOT|ROBOT_ID", help=ROBOT_HELP + "; with --zenoh: a robot id")
    p.add_argument("--zenoh", action="store_true",
                   help="ROBOT_ID is served by `patrolbot serve` on Zenoh: drive it through cmd/vel")
    p.add_argument("--max-vel", type=float, default=None, metavar="MM_S",
                   help="top speed in mm/s (default and ceiling: the robot's TransVelMax)")
    p.add_argument("--max-rotvel", type=float, default=None, metavar="DEG_S",
                   help="top turn rate in deg/s (default and ceiling: the robot's RotVelMax)")
    p.add_argument("--vel-step", type=float, default=50.0, metavar="MM_S",
                   help="speed change per key press, mm/s (default 50)")
    p.add_argument("--rotvel-step", type=float, default=10.0, metavar="DEG_S",
                   help="turn-rate change per key press, deg/s (default 10)")
    p.add_argument("--deadman", type=float, default=0.5, metavar="S",
                   help="stop when no key came for S seconds (default 0.5; at most 2)")
    p.add_argument("--baud", type=int, default=None, metavar="BAUD",
                   help="serial baud rate to start at, bit/s")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="give up connecting after S seconds (default 10)")
    p.add_argument("--robot-id", default=None, help="robot id (direct links; default from the robot)")
    p.add_argument("--link-timeout", type=float, default=0.5, metavar="S",
                   help="link lost after S seconds without a SIP (default 0.5)")
    from ._common import add_protect_arguments, add_world_arguments

    add_robot_params_argument(p)
    add_world_arguments(p)
    add_protect_arguments(p)  # a robot driven directly; a served one is protected by its serve
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    for name, value, top in (("--max-vel", args.max_vel, None), ("--max-rotvel", args.max_rotvel, None),
                             ("--vel-step", args.vel_step, None), ("--rotvel-step", args.rotvel_step, None),
                             ("--deadman", args.deadman, 2.0)):
        if value is None:
            continue
        if not (math.isfinite(value) and value > 0) or (top is not None and value > top):
            limit = f" and at most {top:g}" if top is not None else ""
            raise UsageError(f"{name} must be a positive number{limit}, got {value:g}")
    from ..app.preflight import check_limit_mm_s

    check_limit_mm_s("--max-vel", args.max_vel)  # 0.4 typed in m/s would stop every motion
    check_limit_mm_s("--vel-step", args.vel_step)
    if args.zenoh and (args.protect is not None or args.clearance is not None):
        raise UsageError("--protect/--clearance apply to a robot driven directly; a served robot is "
                         "protected by its `patrolbot serve` (serve --protect, --clearance)")


def _open_link(args: argparse.Namespace) -> tuple[Any, Any]:
    """(link, zenoh session or None)."""
    from ..app.teleop import RobotLink, ZenohLink

    if not args.zenoh:
        from ._common import open_robot_from_args

        args.pose_source = "sip"
        # reconnect by itself: after a suspend (Ctrl-Z, fg) the link has timed out
        robot = open_robot_from_args(args, lockstep=False, auto_reconnect=True, reconnect_initial_s=0.2,
                                     reconnect_max_s=1.0, enable_hint="press r to enable them")
        return RobotLink(robot), None
    if args.robot_params is not None:
        raise UsageError("--robot-params applies to a robot teleop opens itself; through serve "
                         "(--zenoh) the service's parameters apply")
    from ..telemetry.records import check_robot_id
    from ..telemetry.zenoh_sink import open_session
    from ._zenoh import zenoh_from_args

    if args.map is not None or args.start is not None:
        raise UsageError("--map and --start go with an emulator started here (sim://), not with --zenoh")
    try:
        check_robot_id(args.robot)
    except ValueError as exc:
        raise UsageError(f"--zenoh ROBOT_ID: {exc}") from None
    conf = zenoh_from_args(args)
    if conf is None:
        raise UsageError("--zenoh and --no-zenoh together: nothing to drive through")
    session = open_session(conf)
    try:
        return ZenohLink(session, args.robot, info_timeout_s=min(args.timeout, 5.0)), session
    except BaseException:
        session.close()
        raise


class Terminal:
    """cbreak mode (keys at once, no echo; Ctrl-C/Ctrl-Z still signal), focus reports, no cursor;
    `restore()` puts back exactly the modes found (also when suspended and on every exit)."""

    def __init__(self, fd: int, out: Any) -> None:
        self.fd = fd
        self.out = out
        self.saved = termios.tcgetattr(fd)
        self.active = False

    def enter(self) -> None:
        tty.setcbreak(self.fd, termios.TCSANOW)
        self._write(ENTER)
        self.active = True

    def restore(self) -> None:
        if not self.active:
            return
        self.active = False
        self._write("\x1b[1B\r\n" + LEAVE)  # below the protection line
        try:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self.saved)
        except termios.error:  # the terminal is gone (SIGHUP)
            pass

    def _write(self, text: str) -> None:
        try:
            self.out.write(text)
            self.out.flush()
        except OSError:
            pass

    def width(self) -> int:
        try:
            return os.get_terminal_size(self.out.fileno()).columns
        except (OSError, ValueError):
            return 80


class _StatusLog(logging.Handler):
    """While the status line is up, log records go to it instead of scrolling the screen."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.last = ""

    def emit(self, record: logging.LogRecord) -> None:
        self.last = record.getMessage()[:160]


class _Hangup(KeyboardInterrupt):
    """SIGHUP: the terminal went away; the cleanup path stops the robot."""


def run(args: argparse.Namespace) -> int:
    from ..app.teleop import UNITS, KeyDecoder, TeleopCore, effective_limits, status_lines

    _check(args)
    fd = sys.stdin.fileno()
    if not os.isatty(fd):
        raise UsageError("teleop reads keys from a terminal, and stdin is not one")
    link, session = _open_link(args)
    term = Terminal(fd, sys.stdout)
    old: dict[int, Any] = {}
    root = logging.getLogger()
    handlers, status_log = list(root.handlers), _StatusLog()
    root.handlers = [status_log]
    try:
        robot_vel, robot_rot = link.limits()
        limits = effective_limits(robot_vel, robot_rot, args.max_vel, args.max_rotvel)
        core = TeleopCore(limits, args.vel_step, args.rotvel_step, args.deadman)
        # each line within 80 columns (a longer robot string may wrap the first)
        model = f" [{link.model}]" if link.model else ""
        via = "through serve on Zenoh" if session else args.robot
        header = "\r\n".join((
            f"patrolbot teleop {link.name}{model} ({via})",
            f"limits {limits.vel_mm_s:g} mm/s, {limits.rotvel_deg_s:g} °/s; steps {args.vel_step:g} mm/s, "
            f"{args.rotvel_step:g} °/s", f"units: {UNITS}",
            "keys: ↑/w ↓/s speed, ←/a →/d turn, space stop, e e-stop, r re-enable, q quit",
            f"hold any key to keep going: the dead man stops the robot after {args.deadman:g} s",
            "")) + "\r\n"
        drawn = {"lines": 0}  # status lines on the screen below the header (0: draw from here)

        def draw(lines: list[str]) -> None:
            up = f"\x1b[{drawn['lines'] - 1}A" if drawn["lines"] > 1 else ""
            term._write(up + "\r" + "\r\n".join(line + "\x1b[K" for line in lines))
            drawn["lines"] = len(lines)

        def do(actions: list[tuple]) -> None:
            for a in actions:
                if a[0] != "quit":
                    link.act(a)

        def on_tstp(signum: int, frame: Any) -> None:  # noqa: ARG001
            do(core.suspend("suspended (Ctrl-Z): stopped"))
            term.restore()
            signal.signal(signal.SIGTSTP, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTSTP)  # stops here until SIGCONT (fg)
            signal.signal(signal.SIGTSTP, on_tstp)
            term.enter()
            term._write(header)
            drawn["lines"] = 0

        def on_hup(signum: int, frame: Any) -> None:  # noqa: ARG001
            raise _Hangup()

        old[signal.SIGTSTP] = signal.signal(signal.SIGTSTP, on_tstp)
        old[signal.SIGHUP] = signal.signal(signal.SIGHUP, on_hup)
        term.enter()
        term._write(header)
        decoder = KeyDecoder()
        next_draw = 0.0
        while not core.quit:
            try:
                ready, _, _ = select.select([fd], [], [], 0.02)
            except InterruptedError:
                ready = []
            now = time.monotonic()
            if ready:
                data = os.read(fd, 1024)
                if not data:  # end of input: the terminal is gone
                    do(core.suspend("end of input"))
                    break
                keys = decoder.feed(data)
            else:
                keys = decoder.flush()
            for k in keys:
                do(core.key(k, now))
            do(core.tick(now))
            link.periodic(core, now)
            link.poll()
            if now >= next_draw:
                next_draw = now + DRAW_PERIOD_S
                st = link.status()
                if status_log.last and not st.note:
                    st.note = status_log.last
                draw(status_lines(core, st, term.width()))
        return 0
    finally:
        root.handlers = handlers
        try:
            link.close()  # stop (and for a direct link: ENABLE 0, CLOSE)
        finally:
            term.restore()
            for sig, handler in old.items():
                signal.signal(sig, handler)
            if session is not None:
                try:
                    session.close()
                except Exception:
                    pass
            print(f"teleop: {link.name} stopped", flush=True)
