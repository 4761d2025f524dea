"""The protective layer: what a command may do, given what the robot's sonar and bumpers report.

`Protector` sits in the command path (`CommandPath`, commands.py) and sees two things:

* every command (`guard(command, latest)`): the forward (or backward) speed it asks for is capped
  by the nearest sonar echo in the body's path in that direction (`patrolbot.world.nearest_in_path`
  as a `PathWatch`, set up once with the robot's transducer layout and body polygon from its
  parameter file); a MOVE's distance is cut
  to stop at the clearance; `enable(True)` ends a bumper latch;
* every new state (`on_state(state)`), because a held setpoint is re-sent by the session, not by the
  caller: the cap is worked out again from the new readings, and when the speed allowed for the
  setpoint in force changes, the command to send (the setpoint at its new cap, or a stop) is
  returned. A bumper that closes stops the robot and disables the motors (ENABLE 0) until the
  motors are enabled again.

The cap for a gap d (m, from the body's outline to the echo): 0 within the clearance; within
`slow_from_m` at most `slow_speed_m_s * sqrt((d - clearance) / (slow_from - clearance))`, a profile
that brakes evenly to a stop at the clearance (ARIA's forward limiter ramps linearly between the
same three settings, which reaches the stop distance only asymptotically); everywhere at most
the speed that can still stop at the clearance at the robot's deceleration after `reaction_s`.
A command the cap does not bind goes out unchanged (the same object): without an echo nothing
changes. Readings carry over between SIPs (a real ring fires in sequence), shortened by the
distance driven since, and are dropped when older than `reading_max_age_s` or after a turn of more
than half a beam.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from ..params import Protection, RobotParams
from ..protocol.commands import Cmd, decode_vel2, two_bytes_value
from ..world import Body, PathObstacle, PathWatch, SonarLayout
from .commands import Command, Hold, Send
from .logs import RateLimitedWarning, log
from .state import RobotState

if TYPE_CHECKING:
    from .intake import StateIntake
    from .options import RobotOptions

LIMITS = ("none", "slow", "stop", "bumper", "off")  # ProtectStatus.limit, least to most severe
STOP_BELOW_M_S = 0.01  # a cap below this is a stop (the approach would otherwise never end)
TURN_DROP_RAD = math.radians(15.0)  # a reading older than a turn of half a beam no longer points there
_TRANSLATING = frozenset(("vel", "vel_rotvel", "vel2", "move"))
_SETPOINTS = frozenset((Cmd.VEL, Cmd.VEL2, Cmd.MOVE))
_ENDING = frozenset(("stop", "estop"))


def speed_cap(gap_m: float, p: Protection, decel_m_s2: float) -> float:
    """The fastest speed (m/s) allowed towards an obstacle `gap_m` away (see the module docstring)."""
    left = gap_m - p.clearance_m
    if left <= 0.0:
        return 0.0
    a_tau = decel_m_s2 * p.reaction_s
    cap = -a_tau + math.sqrt(a_tau * a_tau + 2.0 * decel_m_s2 * left)
    room = p.slow_from_m - p.clearance_m
    if left < room:
        cap = min(cap, p.slow_speed_m_s * math.sqrt(left / room))
    return 0.0 if cap < STOP_BELOW_M_S else cap


def obstacle_text(gap: PathObstacle, direction: int) -> str:
    """'obstacle 0.24 m ahead (sonar 3, 4)'."""
    where = "ahead" if direction > 0 else "behind"
    return f"obstacle {gap.distance_m:.2f} m {where} (sonar {', '.join(str(i) for i in gap.sonar)})"


@dataclass(frozen=True)
class ProtectStatus:
    """What the layer decided last. `limit`: what limited the last motion command (none, slow,
    stop, bumper; off when the layer is off); `cause` names it ('obstacle 0.24 m ahead (sonar 3,
    4)'); `ahead`/`behind`: the nearest echo in the body's path each way; `wanted_m_s` and
    `allowed_m_s`: the forward speed asked for and the one that went out (for a MOVE its distance,
    m); `latched`: the motors are off after a bumper contact until enabled; `changes` counts the
    changes of `limit`."""

    enabled: bool
    limit: str = "none"
    cause: str = ""
    ahead: PathObstacle | None = None
    behind: PathObstacle | None = None
    wanted_m_s: float = 0.0
    allowed_m_s: float = 0.0
    latched: bool = False
    clearance_m: float = 0.25
    changes: int = 0

    def nearest(self) -> tuple[PathObstacle, int] | None:
        """The nearer of the echoes ahead and behind, with its direction (+1 ahead, -1 behind)."""
        a, b = self.ahead, self.behind
        if a is None and b is None:
            return None
        if b is None or (a is not None and a.distance_m <= b.distance_m):
            return a, 1  # type: ignore[return-value]
        return b, -1

    def as_dict(self) -> dict[str, object]:
        """The JSON form (state/link's `protection`); a missing echo leaves its key out."""
        out: dict[str, object] = {"enabled": self.enabled, "limit": self.limit, "cause": self.cause,
                                  "latched": self.latched, "clearance_m": self.clearance_m,
                                  "wanted_m_s": self.wanted_m_s, "allowed_m_s": self.allowed_m_s}
        for key, gap in (("ahead", self.ahead), ("behind", self.behind)):
            if gap is not None:
                out[f"{key}_m"] = gap.distance_m
                out[f"{key}_sonar"] = list(gap.sonar)
        return out


class _Want:
    """The translating setpoint in force: as asked, as sent, on which session (one per command: a
    slotted class, cheaper to make than a dataclass)."""

    __slots__ = ("asked", "cmd", "connect", "sent")

    def __init__(self, cmd: int, asked: int, sent: int, connect: int) -> None:
        self.cmd = cmd  # Cmd.VEL, Cmd.VEL2 or Cmd.MOVE
        self.asked = asked
        self.sent = sent
        self.connect = connect  # StateIntake.connects when it was asked (a reconnect forgets it)


class Protector:
    """The layer for one `Robot` (see the module docstring). Called with the robot's lock held."""

    def __init__(self, intake: StateIntake, options: RobotOptions, warn: RateLimitedWarning) -> None:
        self._intake = intake
        self._options = options
        self._warn = warn
        self._params: RobotParams | None = None  # what it is set up for
        self.settings = Protection()
        self.enabled = options.protect is not False
        self._watch: PathWatch | None = None
        self._skip: frozenset[int] = frozenset()
        self._max_range = 5.0
        self._decel = 0.6
        self._div = 20
        self._front_bits = self._rear_bits = 0  # the fitted bumper segments' bits
        # transducer -> (range m, host time, distance driven, heading) when it was read
        self._readings: dict[int, tuple[float, float, float, float]] = {}
        self._travel = 0.0
        self._last_xy: tuple[float, float] | None = None
        self._ahead: PathObstacle | None = None
        self._behind: PathObstacle | None = None
        self._cap_fwd = self._cap_back = math.inf
        self._free = True  # no echo in the path either way, no bumper pressed (the caps are infinite)
        self._pressed = 0  # bumper bits closed now
        self._acked = 0  # bumper bits already acted on (a latch, or pressed at an enable)
        self._latch = ""  # why the motors are off, while latched
        self._want: _Want | None = None
        self._limit = "none" if self.enabled else "off"
        self._cause = "" if self.enabled else "protection off"
        self._wanted = self._allowed = 0.0
        self._changes = 0
        self._status: tuple[tuple[object, ...], ProtectStatus] | None = None  # status()'s last

    # ---- what it is set up with ----------------------------------------------------------------

    def _setup(self, params: RobotParams) -> None:
        """The robot's parameter set is known (or changed): its body, sonar, bumpers and settings."""
        opt = self._options
        p = params.protection
        if opt.protect_clearance_m is not None:
            gap = opt.protect_clearance_m
            p = replace(p, clearance_m=gap, slow_from_m=max(p.slow_from_m, gap + 0.05))
        self.settings = p
        self._params = params
        self.enabled = p.enabled if opt.protect is None else opt.protect
        units = params.sonar.units
        layout = SonarLayout.from_degrees([(x / 1000.0, y / 1000.0, th) for x, y, th in units])
        self._skip = frozenset(params.sonar.absent)
        self._max_range = params.sonar.max_range_mm / 1000.0
        self._watch = PathWatch(layout, Body.from_points(params.body.polygon_m), p.side_margin_m,
                                self._max_range)
        client, rings = params.client, params.bumpers
        self._div = client.vel2_divisor
        self._front_bits = sum(1 << (9 + i) for i in range(client.front_bumpers)) if rings.front_ring else 0
        self._rear_bits = sum(1 << (1 + i) for i in range(client.rear_bumpers)) if rings.rear_ring else 0
        info = self._intake.info
        cfg = info.config if info is not None else None
        decel = (cfg.trans_decel if cfg is not None and cfg.trans_decel > 0
                 else params.firmware.trans_decel_mm_s2)
        self._decel = decel / 1000.0
        if not self.enabled:
            self._set_limit("off", "protection off")
            who = self._intake.info.robot if self._intake.info else "the robot"
            log.warning("protection is off for %s: its sonar does not slow it down near obstacles and a "
                        "bumper does not stop it", who)
        elif self._limit == "off":
            self._set_limit("none", "")

    def prepare(self) -> None:
        """Set up for the robot's parameter set now that the handshake has named it (the end of
        connect, with the link's lock held), not at the first state after: the path tables and
        the rest are built before a run's first cycle, not inside it."""
        self._ready()

    def _ready(self) -> bool:
        params = self._intake.params
        if params is not None and params is not self._params:
            self._setup(params)
        return self.enabled and self._params is not None

    # ---- the status ----------------------------------------------------------------------------

    @property
    def latched(self) -> bool:
        return bool(self._latch)

    @property
    def latch_reason(self) -> str:
        return self._latch

    def status(self) -> ProtectStatus:
        # asked every cycle and mostly unchanged: the last one again while its fields are equal (it
        # is frozen), so the loop and the telemetry build nothing for a robot in open space
        fields = (self.enabled, self._limit, self._cause, self._ahead, self._behind, self._wanted,
                  self._allowed, bool(self._latch), self.settings.clearance_m, self._changes)
        last = self._status
        if last is None or last[0] != fields:
            last = self._status = (fields, ProtectStatus(*fields))
        return last[1]

    def _set_limit(self, limit: str, cause: str) -> None:
        if limit != self._limit:
            self._changes += 1
            if limit == "stop":
                self._warn.warn("protect:stop", f"stopped: {cause}")
            elif limit == "slow":
                log.info("speed limited: %s", cause)
            elif limit == "none" and self._limit in ("slow", "stop"):
                log.info("speed no longer limited")
        self._limit, self._cause = limit, cause

    # ---- commands ------------------------------------------------------------------------------

    def guard(self, command: Command, latest: RobotState | None) -> Command:  # noqa: ARG002
        """The command that goes out instead of `command` (the same object when nothing binds)."""
        name = command.name
        if name not in _TRANSLATING:
            if name in _ENDING:
                self._want = None
                self._wanted = self._allowed = 0.0
                if not self._latch and self._limit in ("slow", "stop"):
                    self._set_limit("none", "")
            elif command.motors is True:
                self._unlatch()
            return command
        if not self._ready():
            return command
        if self._free and not self._latch:  # nothing in the way either way: note it, change nothing
            for op in command.ops:
                if isinstance(op, Hold | Send) and op.cmd in _SETPOINTS and isinstance(op[1], int):
                    value: int = op[1]
                    self._want = _Want(op.cmd, value, value, self._intake.connects)
                    self._wanted = self._allowed = (value / 1000.0 if op.cmd != Cmd.VEL2
                                                    else sum(decode_vel2(value, self._div)) / 2000.0)
                    if self._limit != "none":
                        self._set_limit("none", "")
            return command
        ops = list(command.ops)
        changed = False
        for k, op in enumerate(ops):
            if isinstance(op, Hold) and op.cmd in (Cmd.VEL, Cmd.VEL2):
                sent = self._ask(op.cmd, op.value)
                if sent != op.value:
                    ops[k], changed = op._replace(value=sent), True
            elif isinstance(op, Send) and op.cmd == Cmd.MOVE and isinstance(op.arg, int):
                sent = self._ask(op.cmd, op.arg)
                if sent != op.arg:
                    ops[k], changed = op._replace(arg=sent), True
        return command._replace(ops=tuple(ops)) if changed else command

    def _ask(self, cmd: int, asked: int) -> int:
        """A translating setpoint asked for: it is the one in force now; the value it goes out with."""
        want = self._want = _Want(cmd, asked, asked, self._intake.connects)
        want.sent = self._limited(want)
        return want.sent

    def _unlatch(self) -> None:
        """enable(True): the motors may run again; the bumpers pressed now are taken as known."""
        if self._latch:
            log.info("bumper latch released by enable")
        self._latch = ""
        self._acked = self._pressed
        if self._limit == "bumper":
            self._set_limit("none", "")

    def _limited(self, want: _Want) -> int:
        """The value `want` may go out with now (the limit it is under goes to the status)."""
        if want.cmd == Cmd.VEL:
            v = want.asked / 1000.0
            cap = self._cap_fwd if v > 0 else self._cap_back
            allowed = max(-cap, min(cap, v))
            out = int(math.copysign(math.floor(abs(allowed) * 1000.0), v)) if allowed != v else want.asked
            self._note(v, out / 1000.0, 1 if v > 0 else -1)
            return out
        if want.cmd == Cmd.VEL2:
            left, right = decode_vel2(want.asked, self._div)
            lu, ru = left // self._div, right // self._div
            v = (left + right) / 2000.0
            cap = self._cap_fwd if v > 0 else self._cap_back
            if abs(v) <= cap:
                self._note(v, v, 1 if v > 0 else -1)
                return want.asked
            cap_units = cap * 1000.0 / self._div
            mean = (lu + ru) / 2.0
            shift = math.ceil(mean - cap_units - 1e-9) if v > 0 else -math.ceil(-mean - cap_units - 1e-9)
            lu, ru = max(-127, min(127, lu - shift)), max(-127, min(127, ru - shift))
            self._note(v, (lu + ru) * self._div / 2000.0, 1 if v > 0 else -1)
            return two_bytes_value(lu, ru)
        # MOVE: the distance, cut to end at the clearance
        d = want.asked / 1000.0
        gap = self._ahead if d > 0 else self._behind
        room = math.inf if gap is None else max(0.0, gap.distance_m - self.settings.clearance_m)
        if abs(d) <= room:
            self._note(d, d, 1 if d > 0 else -1)
            return want.asked
        out = int(math.copysign(math.floor(room * 1000.0), d))
        self._note(d, out / 1000.0, 1 if d > 0 else -1)
        return out

    def _note(self, wanted: float, allowed: float, direction: int) -> None:
        """Record what limited a motion (limit and cause for the status)."""
        self._wanted, self._allowed = wanted, allowed
        if self._latch:
            self._set_limit("bumper", self._latch)
            return
        if allowed == wanted or wanted == 0.0:
            self._set_limit("none", "")
            return
        ring = "front" if direction > 0 else "rear"
        gap = self._ahead if direction > 0 else self._behind
        pressed = self._pressed & (self._front_bits if direction > 0 else self._rear_bits)
        if pressed and (gap is None or gap.distance_m > self.settings.clearance_m):
            cause = f"{ring} bumper pressed"
        else:
            cause = obstacle_text(gap, direction) if gap is not None else f"{ring} bumper pressed"
        self._set_limit("stop" if allowed == 0.0 else "slow", cause)

    # ---- states --------------------------------------------------------------------------------

    def on_state(self, st: RobotState) -> Command | None:
        """A new state: the caps again, a bumper latch; the command to send now, if any."""
        if not self._ready():
            return None
        self._sense(st)
        pressed = st.stall_bumpers & (self._front_bits | self._rear_bits)
        self._pressed = pressed
        self._acked &= pressed  # a segment let go may latch again
        fresh = pressed & ~self._acked
        if pressed & self._front_bits:
            self._cap_fwd = 0.0
        if pressed & self._rear_bits:
            self._cap_back = 0.0
        # nothing in the way either way: guard() takes its short path
        self._free = not pressed and self._ahead is None and self._behind is None
        if fresh and self.settings.bumpers:
            return self._bump(fresh)
        want = self._want
        if want is None:
            return None
        if want.connect != self._intake.connects:  # a new session holds nothing of the old one
            self._want = None
            return None
        if want.cmd == Cmd.MOVE:
            cap = self._cap_fwd if want.asked > 0 else self._cap_back
            if cap == 0.0 and st.v * want.asked > 0 and abs(st.v) > 0.005:
                self._note(want.asked / 1000.0, 0.0, 1 if want.asked > 0 else -1)
                self._want = None
                return _stop("protect")
            return None
        sent = self._limited(want)
        if sent == want.sent:
            return None
        want.sent = sent
        return Command("protect", (Hold(want.cmd, sent),))

    def _bump(self, fresh: int) -> Command:
        """A bumper closed: stop now, motors off until enable(True)."""
        self._acked |= fresh
        front = [i for i in range(7) if fresh & (1 << (9 + i))]
        rear = [i for i in range(7) if fresh & (1 << (1 + i))]
        parts = []
        if front:
            parts.append(f"front bumper {', '.join(map(str, front))}")
        if rear:
            parts.append(f"rear bumper {', '.join(map(str, rear))}")
        self._latch = f"{' and '.join(parts)} pressed: motors disabled (enable them to go on)"
        self._want = None
        self._wanted = self._allowed = 0.0
        self._set_limit("bumper", self._latch)
        log.warning("%s", self._latch)
        command = _stop("protect_bumper")
        return command._replace(ops=(*command.ops, Send(Cmd.ENABLE, 0)), motors=False)

    def _sense(self, st: RobotState) -> None:
        """Fold this SIP's sonar readings in; the nearest echoes in the path and the caps."""
        xy = (st.x, st.y)
        if self._last_xy is not None:
            self._travel += math.hypot(xy[0] - self._last_xy[0], xy[1] - self._last_xy[1])
        self._last_xy = xy
        table = self._readings
        for i, r in st.sonar.items():
            if r > 0.0 and i not in self._skip:
                table[i] = (r, st.t, self._travel, st.theta_cont)
        if not table:
            self._ahead = self._behind = None
            self._cap_fwd = self._cap_back = math.inf
            return
        p = self.settings
        now, travel, heading = st.t, self._travel, st.theta_cont
        use: dict[int, float] = {}
        for i, (r, t, s, h) in list(table.items()):
            if now - t > p.reading_max_age_s or abs(heading - h) > TURN_DROP_RAD:
                del table[i]
                continue
            use[i] = r if r >= self._max_range else max(r - (travel - s), 0.0)
        watch = self._watch
        assert watch is not None
        if use and min(use.values()) < self._max_range - 1e-9:
            self._ahead, self._behind = watch.both(use)  # patrolbot.world.nearest_in_path, set up once
        else:
            self._ahead = self._behind = None
        self._cap_fwd = math.inf if self._ahead is None else speed_cap(self._ahead.distance_m, p, self._decel)
        self._cap_back = (math.inf if self._behind is None
                          else speed_cap(self._behind.distance_m, p, self._decel))
        # (the bumpers may set a cap of 0 after this, in on_state)


def _stop(name: str) -> Command:
    """VEL 0 and RVEL 0 at once (as `Robot.stop()`)."""
    return Command(name, (Hold(Cmd.VEL, 0, force=True), Hold(Cmd.RVEL, 0, force=True)))
