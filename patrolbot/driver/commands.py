"""Commands: what each `Robot` command puts on the wire, and the one path every command takes there.

A command is a `Command` value: its session calls in order -- `Hold` a setpoint (VEL, RVEL, VEL2,
ROTATE: sent when it changes, re-sent by the session every refresh as ARIA does), `Send` once,
`Release` held ones -- and whether it moves the robot. `CommandBuilder` makes them from user
units, clipped to the limits in force (counted, one warning a second per kind).

`CommandPath.submit` is the only way from a `Command` to the session:

1. NotConnected unless the link is up (a command is refused, never queued);
2. a motion command is refused (False, counted) while the e-stop is pressed or the motors are off;
3. `guard(command, latest_state)`, when one is set, returns the command that goes out instead
   (the protective layer's `Protector.guard` by default: it sees every command, with the newest
   state); the layer's other half is `on_state`, which the intake calls for every new state, since
   a held setpoint is re-sent by the session and would otherwise keep its old limit;
4. the session calls, in order; `enable()` and `set_max()` update what the driver keeps;
5. the bytes are written (in caller-driven lockstep they leave with the next SIM_STEP).

The session's own traffic does not pass the path: the handshake, PULSE keep-alives, the re-sends
of a held setpoint, and the stop, ENABLE 0 and CLOSE of `close()`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import NamedTuple, Protocol

from ..errors import NotConnected
from ..params import RobotParams
from ..protocol.client import ClientSession
from ..protocol.commands import Cmd, vel2_value
from .identity import MotionLimits
from .intake import StateIntake
from .logs import RateLimitedWarning
from .pump import SessionPump
from .state import RobotState

MOVE_LIMIT_MM = 5000  # ARIA advises keeping MOVE within (-5000, 5000] (spec 6.5)


# The command values are NamedTuples, not frozen dataclasses: a few are built for every command,
# many times a second, and a frozen dataclass's __init__ costs three times as much.
class Hold(NamedTuple):
    """A held setpoint: sent now if it changed (always with `force`), then re-sent by the session."""

    cmd: int
    value: int
    force: bool = False

    def apply(self, s: ClientSession, now: float) -> None:
        s.hold(self.cmd, self.value, now, force=self.force)


class Send(NamedTuple):
    """A one-shot command."""

    cmd: int
    arg: int | str | bytes | None = None

    def apply(self, s: ClientSession, now: float) -> None:
        s.send(self.cmd, self.arg, now)


class Release(NamedTuple):
    """Stop re-sending these held setpoints (a MOVE, HEAD or ESTOP takes over)."""

    cmds: tuple[int, ...]

    def apply(self, s: ClientSession, now: float) -> None:
        s.release(*self.cmds)


Op = Hold | Send | Release


class Command(NamedTuple):
    """One `Robot` command: its session calls in order, and what the driver notes once it is out.
    A guard changes one with `_replace` (e.g. `command._replace(ops=...)`)."""

    name: str  # the Robot method: "vel_rotvel", "stop", ...
    ops: tuple[Op, ...]
    motion: bool = False  # refused while the e-stop is pressed or the motors are off
    motors: bool | None = None  # enable(): the motor power wanted from now on
    trans_max: int | None = None  # set_max(): the new current maxima (later commands clip to them)
    rot_max: int | None = None


# A guard sees every command with the newest state (None before the first) and returns the
# command that goes out: the same one, a changed one, or another (a stop).
CommandGuard = Callable[[Command, RobotState | None], Command]


class CommandLayer(Protocol):
    """A layer on the command path that also sees each new state (the protective layer,
    driver/protect.py `Protector`): `guard` is its CommandGuard, `on_state` may return a command to
    send for a state, `latched`/`latch_reason` refuse motion while it holds the motors off."""

    def guard(self, command: Command, latest: RobotState | None) -> Command: ...

    def on_state(self, st: RobotState) -> Command | None: ...

    @property
    def latched(self) -> bool: ...

    @property
    def latch_reason(self) -> str: ...


def aria_round(x: float) -> int:
    """ARIA's rounding (floor(x + 0.49)), as the firmware units are integers."""
    return int(math.floor(x + 0.49))


class CommandBuilder:
    """User units -> `Command`, clipped to the limits in force. NotConnected before the first
    connect (no limits yet); ValueError for a value that is not a finite number."""

    def __init__(self, robot: str, lock: threading.Condition, intake: StateIntake,
                 warn: RateLimitedWarning) -> None:
        self._robot = robot
        self._lock = lock
        self._intake = intake
        self._warn = warn
        self.clipped = 0  # values clipped to a limit (health.clipped_commands)

    def limits(self) -> MotionLimits:
        """The limits in force (NotConnected before the first connect)."""
        lim = self._intake.limits
        if lim is None:
            raise NotConnected(f"not connected to {self._robot} (command refused, not queued)")
        return lim

    def _params(self) -> RobotParams:
        p = self._intake.params
        if p is None:
            raise NotConnected(f"not connected to {self._robot} (command refused, not queued)")
        return p

    def _clip(self, what: str, value: float, limit: float, unit: str) -> float:
        if not math.isfinite(value):
            raise ValueError(f"{what}: {value} is not a finite number")
        if abs(value) > limit:
            clipped = math.copysign(limit, value)
            with self._lock:
                self.clipped += 1
            self._warn.warn(f"clip:{what}",
                            f"{what} {value:g} {unit} clipped to {clipped:g} {unit} (robot limit)")
            return clipped
        return value

    def vel(self, mm_s: float) -> Command:
        v = self._clip("vel", mm_s, self.limits().trans_max, "mm/s")
        return Command("vel", (Hold(Cmd.VEL, aria_round(v)),), motion=True)

    def rotvel(self, deg_s: float) -> Command:
        w = self._clip("rotvel", deg_s, self.limits().rot_max, "deg/s")
        return Command("rotvel", (Hold(Cmd.RVEL, aria_round(w)),), motion=True)

    def vel_rotvel(self, mm_s: float, deg_s: float) -> Command:
        lim = self.limits()
        v = self._clip("vel", mm_s, lim.trans_max, "mm/s")
        w = self._clip("rotvel", deg_s, lim.rot_max, "deg/s")
        return Command("vel_rotvel", (Hold(Cmd.VEL, aria_round(v)), Hold(Cmd.RVEL, aria_round(w))),
                       motion=True)

    def vel2(self, left_mm_s: float, right_mm_s: float) -> Command:
        lim = self.limits()
        div = self._params().client.vel2_divisor
        wheel_max = min(lim.trans_max, 127 * div)
        left = self._clip("vel2", left_mm_s, wheel_max, "mm/s")
        right = self._clip("vel2", right_mm_s, wheel_max, "mm/s")
        return Command("vel2", (Hold(Cmd.VEL2, vel2_value(left, right, div)),), motion=True)

    def wheel_speeds(self, omega_r: float, omega_l: float) -> Command:
        r_mm = self._params().physical.wheel_radius_m * 1000.0
        return self.vel2(omega_l * r_mm, omega_r * r_mm)

    def stop(self) -> Command:
        return Command("stop", (Hold(Cmd.VEL, 0, force=True), Hold(Cmd.RVEL, 0, force=True)))

    def estop(self) -> Command:
        return Command("estop", (Release((Cmd.VEL, Cmd.RVEL, Cmd.VEL2, Cmd.ROTATE)), Send(Cmd.ESTOP, 1),
                                 Hold(Cmd.VEL, 0), Hold(Cmd.RVEL, 0)))

    def enable(self, on: bool) -> Command:
        return Command("enable", (Send(Cmd.ENABLE, 1 if on else 0),), motors=on)

    def set_accel(self, trans_mm_s2: float | None, decel_mm_s2: float | None, rot_deg_s2: float | None,
                  rot_decel_deg_s2: float | None) -> Command:
        lim = self.limits()
        ops: list[Op] = []
        for val, cmd, sign, top, what in (
            (trans_mm_s2, Cmd.SETA, 1, lim.trans_accel_top, "accel"),
            (decel_mm_s2, Cmd.SETA, -1, lim.trans_accel_top, "decel"),
            (rot_deg_s2, Cmd.SETRA, 1, lim.rot_accel_top, "rot accel"),
            (rot_decel_deg_s2, Cmd.SETRA, -1, lim.rot_accel_top, "rot decel"),
        ):
            if val is not None:
                ops.append(Send(cmd, sign * max(1, aria_round(self._clip(what, abs(val), top, "per s^2")))))
        return Command("set_accel", tuple(ops))

    def set_max(self, trans_mm_s: float | None, rot_deg_s: float | None) -> Command:
        lim = self.limits()
        trans = rot = None
        ops: list[Op] = []
        if trans_mm_s is not None:
            trans = max(1, aria_round(self._clip("max vel", abs(trans_mm_s), lim.trans_top, "mm/s")))
            ops.append(Send(Cmd.SETV, trans))
        if rot_deg_s is not None:
            rot = max(1, aria_round(self._clip("max rotvel", abs(rot_deg_s), lim.rot_top, "deg/s")))
            ops.append(Send(Cmd.SETRV, rot))
        return Command("set_max", tuple(ops), trans_max=trans, rot_max=rot)

    def head(self, deg: float) -> Command:
        rad = math.radians(deg)
        h = aria_round(math.degrees(math.atan2(math.sin(rad), math.cos(rad))))
        return Command("head", (Release((Cmd.RVEL, Cmd.VEL2, Cmd.ROTATE)), Send(Cmd.HEAD, h)), motion=True)

    def move(self, mm: float) -> Command:
        d = aria_round(self._clip("move", mm, MOVE_LIMIT_MM, "mm"))
        return Command("move", (Release((Cmd.VEL, Cmd.RVEL, Cmd.VEL2, Cmd.ROTATE)), Send(Cmd.MOVE, d)),
                       motion=True)

    def rotate(self, deg_s: float) -> Command:
        w = self._clip("rotate", deg_s, self.limits().rot_max, "deg/s")
        return Command("rotate", (Release((Cmd.RVEL, Cmd.VEL2)), Hold(Cmd.ROTATE, aria_round(w))),
                       motion=True)

    def raw(self, cmd: int, arg: int | str | bytes | None) -> Command:
        return Command("send_raw", (Send(cmd, arg),))


class CommandPath:
    """The one way from a `Command` to the session (see the module docstring)."""

    def __init__(self, pump: SessionPump, intake: StateIntake, warn: RateLimitedWarning,
                 guard: CommandGuard | None = None, protector: CommandLayer | None = None) -> None:
        self._pump = pump
        self._intake = intake
        self._warn = warn
        self.protector = protector
        self.guard = guard if guard is not None else (protector.guard if protector is not None else None)
        self.refused = 0  # motion commands refused (health.refused_commands)
        self._enable_seq = 0  # the state count at the last ENABLE

    def submit(self, command: Command) -> bool:
        """Send `command`: True once it is on its way, False when motion is refused."""
        pump = self._pump
        with pump.cond:
            sess = pump.command_session()
            latest = self._intake.latest
            if command.motion:
                why = self._motion_blocked(latest)
                if why:
                    self.refused += 1
                    self._warn.warn(f"refuse:{why}", f"motion command ignored: {why}")
                    return False
            if self.guard is not None:
                command = self.guard(command, latest)
            now = time.monotonic()
            for op in command.ops:
                op.apply(sess, now)
            if command.motors is not None or command.trans_max is not None or command.rot_max is not None:
                self._note(command)
            pump.commands_given()
            return True

    def on_state(self, st: RobotState) -> None:
        """A new state (lock held, from the intake): the protective layer's command for it, if any,
        goes out like a submitted one (nothing while the link is not up)."""
        protector = self.protector
        if protector is None:
            return
        command = protector.on_state(st)
        if command is None:
            return
        try:
            sess = self._pump.command_session()
        except NotConnected:
            return
        now = time.monotonic()
        for op in command.ops:
            op.apply(sess, now)
        if command.motors is not None:
            self._note(command)
        self._pump.commands_given()

    def _note(self, c: Command) -> None:
        """What the driver keeps of an enable() or set_max() that went out (lock held)."""
        if c.motors is not None:
            self._pump.motors_wanted = c.motors
            self._enable_seq = self._intake.seq
        lim = self._intake.limits
        if lim is not None:
            if c.trans_max is not None:
                lim.trans_max = c.trans_max
            if c.rot_max is not None:
                lim.rot_max = c.rot_max

    def _motion_blocked(self, st: RobotState | None) -> str:
        if st is not None and st.estop_pressed:
            return "the e-stop button is pressed (release it, then enable the motors)"
        hint = self._pump.options.enable_hint
        if self.protector is not None and self.protector.latched:  # a bumper contact
            return f"{self.protector.latch_reason.split(':')[0]}: motors disabled ({hint})"
        if not self._pump.motors_wanted:
            return f"motors are disabled ({hint})"
        # Trust the SIP's motor flag only once it can reflect our last ENABLE (or the connect).
        if (st is not None and not st.motors_enabled
                and st.seq >= max(self._enable_seq, self._intake.connect_seq) + 2):
            return f"motors are disabled on the robot ({hint})"
        return ""
