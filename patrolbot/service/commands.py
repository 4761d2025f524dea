"""The `patrolbot/<robot>/cmd/<name>` commands: strict parsing, the velocity limits, dispatch.

Every payload is checked completely before anything reaches the robot (`parse_command`, pure: a
parser per command name). A refusal is a `CommandRejected` (patrolbot.errors) whose `kind` is
"malformed" (not JSON, not an object, unknown key, wrong type, NaN/inf, unknown command) or
"rejected" (well formed but not allowed: out of the robot's limits, wrong state). The velocity
limits are checked here and only here, in SI (`Limits`), and `Limits.to_wire` turns an accepted
velocity into the driver's units. `CommandDispatcher` executes a parsed command by its type (a
handler per type), counts every command received and logs and audits the refusals.
"""

from __future__ import annotations

import json
import math
import re
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from ..app.obstacle import parse_on_obstacle
from ..errors import CommandRejected, LinkError, UsageError

if TYPE_CHECKING:
    from ..driver.robot import Robot

MAX_PAYLOAD = 4096  # bytes; a command is a few dozen
MAX_INITIAL_ERROR_M = 2.0
MAX_SETTLE_S = 30.0
NAME_RE = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")  # bundled names only: no paths from the network


@dataclass(frozen=True)
class Limits:
    """What cmd/vel may ask for, in SI: |v| <= max_vel_m_s (m/s), |w| <= max_rotvel_rad_s (rad/s).

    `vel_mm_s` / `rotvel_deg_s`: the robot-side figures they were made from (`from_robot`);
    None: converted from the SI ones."""

    max_vel_m_s: float
    max_rotvel_rad_s: float
    vel_mm_s: float | None = None
    rotvel_deg_s: float | None = None

    @classmethod
    def from_robot(cls, vel_mm_s: float, rotvel_deg_s: float) -> Limits:
        """The limits of a robot given in the driver's units (mm/s, deg/s)."""
        return cls(vel_mm_s / 1000.0, math.radians(rotvel_deg_s), vel_mm_s, rotvel_deg_s)

    @property
    def wire(self) -> tuple[float, float]:
        """The same limits in the driver's units: (mm/s, deg/s)."""
        vel = self.max_vel_m_s * 1000.0 if self.vel_mm_s is None else self.vel_mm_s
        rot = math.degrees(self.max_rotvel_rad_s) if self.rotvel_deg_s is None else self.rotvel_deg_s
        return vel, rot

    def check_vel(self, v: float, w: float) -> None:
        """Refuse (CommandRejected "rejected") a velocity beyond the limits, naming a likely unit
        mistake (mm/s or deg/s sent where m/s or rad/s belong)."""
        if abs(v) > self.max_vel_m_s:
            hint = (f" (cmd/vel takes m/s: {v:g} mm/s would be {v / 1000:g})"
                    if abs(v) >= 10 and abs(v) / 1000 <= self.max_vel_m_s else "")
            raise CommandRejected("rejected", f"cmd/vel: v {v:g} m/s is beyond the limit "
                                              f"{self.max_vel_m_s:g} m/s{hint}")
        if abs(w) > self.max_rotvel_rad_s:
            hint = (f" (cmd/vel takes rad/s: {w:g} deg/s would be {math.radians(w):.4g})"
                    if math.radians(abs(w)) <= self.max_rotvel_rad_s else "")
            raise CommandRejected("rejected", f"cmd/vel: w {w:g} rad/s is beyond the limit "
                                              f"{self.max_rotvel_rad_s:g} rad/s{hint}")

    def to_wire(self, v: float, w: float) -> tuple[float, float]:
        """A velocity that passed `check_vel`, in the driver's units: (mm/s, deg/s).

        Scaled by the limit (v / max_vel_m_s * vel_mm_s) rather than by 1000 and 180/pi: IEEE
        division and multiplication round monotonically and x / x is exactly 1, so a value
        within the SI limit lands within the robot-side one, to the last bit, and nothing on the
        way to the wire has to check or clamp it again."""
        vel, rot = self.wire
        mm = v / self.max_vel_m_s * vel if self.max_vel_m_s > 0 else 0.0
        deg = w / self.max_rotvel_rad_s * rot if self.max_rotvel_rad_s > 0 else 0.0
        return mm, deg


@dataclass(frozen=True)
class Vel:
    v: float  # m/s
    w: float  # rad/s, + ccw


@dataclass(frozen=True)
class Stop:
    pass


@dataclass(frozen=True)
class EStop:
    pass


@dataclass(frozen=True)
class Enable:
    enable: bool


@dataclass(frozen=True)
class Run:
    trajectory: str
    controller: str
    initial_error: tuple[float, float, float]  # x m, y m, theta deg (reference frame)
    settle_s: float = 5.0  # tracked at rest after the reference ends
    on_obstacle: str = "abort"  # an obstacle in the way: "abort", or "wait:S" seconds for it to clear


@dataclass(frozen=True)
class Cancel:
    pass


Command = Vel | Stop | EStop | Enable | Run | Cancel


def _malformed(reason: str) -> CommandRejected:
    return CommandRejected("malformed", reason)


def _no_constants(name: str) -> Any:
    raise ValueError(f"{name} is not a number")


def decode_payload(payload: bytes | None) -> dict[str, Any]:
    """Bytes -> a JSON object; empty means `{}`. NaN/Infinity and non-objects are malformed."""
    if payload is None or not payload.strip():
        return {}
    if len(payload) > MAX_PAYLOAD:
        raise _malformed(f"payload of {len(payload)} bytes (at most {MAX_PAYLOAD})")
    try:
        text = payload.decode("utf-8")
        data = json.loads(text, parse_constant=_no_constants)
    except UnicodeDecodeError:
        raise _malformed("payload is not UTF-8 text") from None
    except ValueError as exc:
        raise _malformed(f"payload is not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise _malformed(f"payload must be a JSON object, got {type(data).__name__}")
    return data


def _keys(data: dict[str, Any], allowed: tuple[str, ...], name: str) -> None:
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        hint = f"; expected {', '.join(allowed)}" if allowed else "; expected {}"
        raise _malformed(f"cmd/{name}: unknown key(s) {', '.join(unknown)}{hint}")


def _number(data: dict[str, Any], key: str, name: str, default: float | None = None) -> float:
    if key not in data:
        if default is None:
            raise _malformed(f"cmd/{name}: missing {key!r}")
        return default
    return _as_float(data[key], repr(key), name)


def _as_float(value: Any, label: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _malformed(f"cmd/{name}: {label} must be a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):  # 1e999 parses to inf
        raise _malformed(f"cmd/{name}: {label} is not finite")
    return value


def _name(data: dict[str, Any], key: str, name: str, default: str | None = None) -> str:
    value = data.get(key, default)
    if value is None:
        raise _malformed(f"cmd/{name}: missing {key!r}")
    if not isinstance(value, str):
        raise _malformed(f"cmd/{name}: {key!r} must be a string, got {type(value).__name__}")
    if not NAME_RE.match(value):
        raise CommandRejected("rejected", f"cmd/{name}: {key} {value!r} is not a bundled name "
                                          "(lower-case letters, digits, '-' and '_'; no paths)")
    return value


def _parse_vel(data: dict[str, Any], limits: Limits) -> Vel:
    _keys(data, ("v", "w"), "vel")
    if not data:
        raise _malformed("cmd/vel: give at least one of 'v' (m/s) and 'w' (rad/s)")
    v, w = _number(data, "v", "vel", 0.0), _number(data, "w", "vel", 0.0)
    limits.check_vel(v, w)
    return Vel(v, w)


def _parse_enable(data: dict[str, Any], limits: Limits) -> Enable:  # noqa: ARG001
    _keys(data, ("enable",), "enable")
    if "enable" not in data:
        raise _malformed("cmd/enable: missing 'enable' (true or false)")
    if not isinstance(data["enable"], bool):
        raise _malformed(f"cmd/enable: 'enable' must be true or false, got {data['enable']!r}")
    return Enable(data["enable"])


def _parse_run(data: dict[str, Any], limits: Limits) -> Run:  # noqa: ARG001
    name = "run"
    _keys(data, ("trajectory", "controller", "initial_error", "settle_s", "on_obstacle"), name)
    traj = _name(data, "trajectory", name)
    ctrl = _name(data, "controller", name, "smc")
    raw = data.get("initial_error", [0.0, 0.0, 0.0])
    if not isinstance(raw, list) or len(raw) != 3:
        raise _malformed("cmd/run: 'initial_error' must be [x m, y m, theta deg]")
    err = tuple(_as_float(e, f"initial_error[{i}]", name) for i, e in enumerate(raw))
    if max(abs(err[0]), abs(err[1])) > MAX_INITIAL_ERROR_M or abs(err[2]) > 180.0:
        raise CommandRejected("rejected", f"cmd/run: initial_error {list(err)} out of range "
                                          f"(|x|, |y| <= {MAX_INITIAL_ERROR_M:g} m, |theta| <= 180 deg)")
    settle = _number(data, "settle_s", name, 5.0)
    if not 0.0 <= settle <= MAX_SETTLE_S:
        raise CommandRejected("rejected",
                              f"cmd/run: settle_s {settle:g} out of range (0..{MAX_SETTLE_S:g} s)")
    on_obstacle = data.get("on_obstacle", "abort")
    if not isinstance(on_obstacle, str):
        raise _malformed(f"cmd/run: 'on_obstacle' must be a string (\"abort\" or \"wait:S\"), got "
                         f"{type(on_obstacle).__name__}")
    try:
        parse_on_obstacle(on_obstacle)
    except UsageError as exc:
        raise CommandRejected("rejected", f"cmd/run: {exc}") from None
    return Run(traj, ctrl, (err[0], err[1], err[2]), settle, on_obstacle)


def _bare(name: str, make: Callable[[], Command]) -> Callable[[dict[str, Any], Limits], Command]:
    """The parser of a command without arguments: `{}` (or an empty payload) only."""

    def parse(data: dict[str, Any], limits: Limits) -> Command:  # noqa: ARG001
        _keys(data, (), name)
        return make()

    return parse


PARSERS: dict[str, Callable[[dict[str, Any], Limits], Command]] = {
    "vel": _parse_vel, "stop": _bare("stop", Stop), "estop": _bare("estop", EStop),
    "enable": _parse_enable, "run": _parse_run, "cancel": _bare("cancel", Cancel),
}
COMMANDS = tuple(PARSERS)


def parse_command(name: str, payload: bytes | None, limits: Limits) -> Command:
    """Validate one command; raise CommandRejected with the reason if it must not be executed."""
    parser = PARSERS.get(name)
    if parser is None:
        raise _malformed(f"unknown command cmd/{name} (known: {', '.join(COMMANDS)})")
    try:
        data = decode_payload(payload)
    except CommandRejected as exc:
        raise _malformed(f"cmd/{name}: {exc.reason}") from None
    return parser(data, limits)


ENABLE_HINT = 'send cmd/enable {"enable": true}'  # the service's advice (the driver's enable_hint)


def motion_hint(robot: Robot) -> str:
    """Why the robot takes no motion command, and what to do about it."""
    st = robot.latest
    if st is not None and st.estop_pressed:
        return "the e-stop button is pressed; release it, then cmd/enable"
    prot = getattr(robot, "protection", None)
    if prot is not None and prot.latched:  # the protective layer disabled them on a bumper contact
        return f"{prot.cause.split(':')[0]}: motors disabled; {ENABLE_HINT}"
    return f"motors disabled; {ENABLE_HINT}"


# ---- dispatch ---------------------------------------------------------------------------------

@dataclass
class CommandCounters:
    """What happened to the commands received (published in state/link counters as cmd_*)."""

    received: int = 0
    accepted: int = 0
    rejected: int = 0  # well formed, not allowed (limits, state)
    malformed: int = 0  # not JSON, wrong types, unknown keys, NaN, unknown command
    watchdog_stops: int = 0
    by_command: dict[str, int] = field(default_factory=dict)

    def as_counters(self) -> dict[str, float]:
        return {"cmd_received": self.received, "cmd_accepted": self.accepted,
                "cmd_rejected": self.rejected, "cmd_malformed": self.malformed,
                "cmd_watchdog_stops": self.watchdog_stops}


@dataclass(frozen=True)
class Ack:
    """A command's outcome: the JSON a query gets back."""

    command: str
    ok: bool
    reason: str | None = None
    kind: str | None = None  # "malformed" | "rejected" when not ok

    def to_json(self) -> bytes:
        return json.dumps({"command": self.command, "ok": self.ok, "reason": self.reason,
                           "kind": self.kind}).encode()


class RunControl(Protocol):
    """What the dispatcher needs of the run lifecycle (`runs.RunLifecycle`)."""

    @property
    def active(self) -> bool: ...
    def accept(self, cmd: Run, robot: Robot, limits: Limits) -> None: ...
    def cancel(self, why: str) -> None: ...


class StreamWatch(Protocol):
    """What the dispatcher needs of the cmd/vel watchdog (`watchdog.VelWatchdog`)."""

    def fed(self, moving: bool) -> None: ...
    def disarm(self) -> None: ...


class Outputs(Protocol):
    """Where the dispatcher logs and audits (`publisher.Publisher`)."""

    def log(self, level: str, message: str, key: str | None = None) -> None: ...
    def audit(self, robot_id: str, stream: str, name: str, body: Any, accepted: bool,
              reason: str | None) -> None: ...


class CommandDispatcher:
    """Parses and executes the commands received, one at a time under the service's `lock`.

    `robot()` is the robot being served (None between a lost link given up on and the reopen);
    `limits` is set once connected; until then, and once `stopping()`, every command is refused."""

    def __init__(self, lock: threading.RLock, robot: Callable[[], Robot | None],
                 stopping: Callable[[], bool], runs: RunControl, watchdog: StreamWatch,
                 outputs: Outputs) -> None:
        self.counters = CommandCounters()
        self.limits: Limits | None = None
        self.robot_id = ""
        self._lock = lock
        self._robot = robot
        self._stopping = stopping
        self._runs = runs
        self._watchdog = watchdog
        self._out = outputs
        self._handlers: dict[type[Any], Callable[[Robot, Any], None]] = {
            Vel: self._vel, Stop: self._stop, EStop: self._estop, Enable: self._enable,
            Run: self._run, Cancel: self._cancel,
        }

    def handle(self, name: str, payload: bytes) -> Ack:
        """Validate and execute command `name`; count it; log and audit a refusal."""
        with self._lock:
            self._count(name)
            try:
                robot = self._robot()
                if self.limits is None or robot is None or self._stopping():
                    raise CommandRejected("rejected", "the service is not serving a robot")
                cmd = parse_command(name, payload, self.limits)
                self._execute(robot, cmd)
            except CommandRejected as r:
                return self._refused(name, r.kind, r.reason, payload)
            self.counters.accepted += 1
            if name != "vel":  # streamed velocities would flood the log otherwise
                self._out.log("INFO", f"cmd/{name} executed", key=f"ok:{name}")
            self._audit(name, payload, True, None)
            return Ack(name, True)

    def reject(self, name: str, kind: str, reason: str, payload: bytes = b"") -> Ack:
        """Count, log and audit a `name` command refused before it could be parsed."""
        with self._lock:
            self._count(name)
            return self._refused(name, kind, reason, payload)

    def _count(self, name: str) -> None:
        self.counters.received += 1
        self.counters.by_command[name] = self.counters.by_command.get(name, 0) + 1

    def _refused(self, name: str, kind: str, reason: str, payload: bytes) -> Ack:
        if kind == "malformed":
            self.counters.malformed += 1
        else:
            self.counters.rejected += 1
        self._out.log("WARNING", f"command refused ({kind}): {reason}", key=f"{name}:{kind}")
        self._audit(name, payload, False, reason)
        return Ack(name, False, reason, kind)

    def _audit(self, name: str, payload: bytes, accepted: bool, reason: str | None) -> None:
        try:
            body: Any = decode_payload(payload)
        except CommandRejected:
            body = payload[:1024].decode("utf-8", "replace")
        stream = f"cmd/{name}" if name in PARSERS else "cmd/unknown"
        self._out.audit(self.robot_id, stream, name, body, accepted, reason)

    def _execute(self, robot: Robot, cmd: Command) -> None:
        try:
            self._handlers[type(cmd)](robot, cmd)
        except LinkError as exc:
            raise CommandRejected("rejected", f"not connected to the robot: {exc}") from None
        except ValueError as exc:
            raise CommandRejected("rejected", str(exc)) from None

    # ---- one handler per command type --------------------------------------------------------

    def _vel(self, robot: Robot, cmd: Vel) -> None:
        if self._runs.active:
            raise CommandRejected("rejected", "cmd/vel: a trajectory run is active "
                                              "(send cmd/cancel or cmd/stop first)")
        assert self.limits is not None  # handle() refuses every command before they are known
        mm, deg = self.limits.to_wire(cmd.v, cmd.w)
        if not robot.vel_rotvel(mm, deg):
            raise CommandRejected("rejected", f"cmd/vel: the robot refused motion ({motion_hint(robot)})")
        self._watchdog.fed(moving=mm != 0 or deg != 0)

    def _stop(self, robot: Robot, cmd: Stop) -> None:  # noqa: ARG002
        self._runs.cancel("cmd/stop")
        robot.stop()
        self._watchdog.disarm()

    def _estop(self, robot: Robot, cmd: EStop) -> None:  # noqa: ARG002
        self._runs.cancel("cmd/estop")
        robot.estop()
        self._watchdog.disarm()

    def _enable(self, robot: Robot, cmd: Enable) -> None:
        if not cmd.enable:
            self._runs.cancel("cmd/enable false")
            robot.stop()
            self._watchdog.disarm()
        robot.enable(cmd.enable)

    def _run(self, robot: Robot, cmd: Run) -> None:
        assert self.limits is not None
        self._runs.accept(cmd, robot, self.limits)

    def _cancel(self, robot: Robot, cmd: Cancel) -> None:  # noqa: ARG002
        self._runs.cancel("cmd/cancel")
