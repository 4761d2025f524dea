"""Keyboard teleoperation: the key rules, the dead man, and the two ways to reach a robot.

`TeleopCore` is the whole policy, with no I/O (tested directly and through the real command):

* ↑/w and ↓/s step the speed setpoint, ←/a and →/d the turn rate (+ is counter-clockwise),
  each by its step and clamped to the limits; space zeroes both; `e` sends an e-stop and
  latches (motion keys are ignored until `r`, which re-enables the motors); `q` quits.
  Any other key keeps the current setpoint alive (hold one to cruise).
* Dead man: no key for `deadman_s` (0.5 s) stops the robot and zeroes the setpoint, so a key
  pressed later never resumes an old speed. Losing focus (a terminal's focus-out report) and
  being suspended (SIGTSTP) do the same at once.

Units are the CLI's (`patrolbot drive`) and the dashboard's: mm/s and deg/s (`UNITS`).
`RobotLink` drives a `Robot` directly (serial, tcp, sim://) — the driver holds and re-sends the
setpoint, the firmware watchdog stops the robot if the process dies; `ZenohLink` goes through a
running `patrolbot serve`: it streams cmd/vel ({"v": m/s, "w": rad/s}) at 10 Hz so the service's
own cmd/vel watchdog (0.5 s) and limits apply, and reads the robot's state back from state/*.
Both show the driver's protective layer (`protection_line`): why the speed is limited, else the
nearest obstacle in the path.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..errors import LinkError, UnavailableError

if TYPE_CHECKING:
    from ..driver.robot import Robot

DEADMAN_S = 0.5
VEL_STEP_MM_S = 50.0
ROTVEL_STEP_DEG_S = 10.0
STREAM_PERIOD_S = 0.1  # cmd/vel cadence through serve (its watchdog stops after 0.5 s of silence)


@dataclass(frozen=True)
class Limits:
    """Teleop limits: mm/s and deg/s."""

    vel_mm_s: float
    rotvel_deg_s: float


def effective_limits(robot_vel: float, robot_rot: float, max_vel: float | None,
                     max_rotvel: float | None) -> Limits:
    """The robot's limits, tightened (never raised) by --max-vel / --max-rotvel."""
    vel = robot_vel if max_vel is None else min(robot_vel, max_vel)
    rot = robot_rot if max_rotvel is None else min(robot_rot, max_rotvel)
    return Limits(float(vel), float(rot))


@dataclass
class Status:
    """What the status line shows about the robot (None: not known)."""

    v_mm_s: float | None = None
    w_deg_s: float | None = None
    battery_v: float | None = None
    link: str = "?"
    sip_rate_hz: float | None = None
    motors: bool | None = None
    estop_pressed: bool | None = None
    note: str = ""  # the link's last word (a refusal, no data ...)
    protection: dict[str, Any] | None = None  # the protective layer (ProtectStatus.as_dict()); None: unknown


# ---- the policy ------------------------------------------------------------------------------

MOTION_KEYS = {"up": (1, 0), "w": (1, 0), "down": (-1, 0), "s": (-1, 0),
               "left": (0, 1), "a": (0, 1), "right": (0, -1), "d": (0, -1)}


class TeleopCore:
    """Setpoint, dead man and latches. `key()` and `tick()` return the actions to carry out:
    ("vel", v, w) / ("stop",) / ("estop",) / ("enable",) / ("quit",)."""

    def __init__(self, limits: Limits, vel_step: float = VEL_STEP_MM_S, rot_step: float = ROTVEL_STEP_DEG_S,
                 deadman_s: float = DEADMAN_S) -> None:
        self.limits = limits
        self.vel_step = vel_step
        self.rot_step = rot_step
        self.deadman_s = deadman_s
        self.v = 0.0
        self.w = 0.0
        self.last_key: float | None = None
        self.estopped = False
        self.stopped_by: str = "waiting for a key"  # why the robot is at rest ("" while driving)
        self.quit = False

    def _zero(self, why: str) -> list[tuple]:
        self.v = self.w = 0.0
        self.stopped_by = why
        return [("stop",)]

    def key(self, k: str, now: float) -> list[tuple]:
        """One key (a character, or up/down/left/right, focus-in/focus-out)."""
        if k == "focus-out":
            self.last_key = None
            return self._zero("terminal lost focus: stopped")
        if k == "focus-in":
            return []
        self.last_key = now
        if k in ("q", "Q", "ctrl-c"):
            self.quit = True
            return self._zero("quit") + [("quit",)]
        if k in ("e", "E"):
            self.estopped = True
            self.v = self.w = 0.0
            self.stopped_by = "E-STOP sent (r: re-enable motors and go on)"
            return [("estop",)]
        if k in ("r", "R"):
            if self.estopped:
                self.estopped = False
                self.stopped_by = "motors re-enabled"
                return [("enable",)]
            return [("enable",)]
        if k == " ":
            return self._zero("space: stopped")
        step = MOTION_KEYS.get(k)
        if step is None:
            return [] if self.estopped else [("vel", self.v, self.w)]  # keep-alive
        if self.estopped:
            return []
        lim = self.limits
        self.v = max(-lim.vel_mm_s, min(lim.vel_mm_s, self.v + step[0] * self.vel_step))
        self.w = max(-lim.rotvel_deg_s, min(lim.rotvel_deg_s, self.w + step[1] * self.rot_step))
        self.stopped_by = "" if (self.v or self.w) else "setpoint zero"
        return [("vel", self.v, self.w)]

    def tick(self, now: float) -> list[tuple]:
        """The dead man: stop once when no key came for deadman_s."""
        if self.last_key is not None and now - self.last_key >= self.deadman_s:
            self.last_key = None
            if self.v or self.w or not self.stopped_by:
                return self._zero(f"dead man: no key for {self.deadman_s:g} s, stopped")
        return []

    def suspend(self, why: str) -> list[tuple]:
        """The process is being suspended (or lost its terminal): stop now."""
        self.last_key = None
        return self._zero(why)

    @property
    def driving(self) -> bool:
        return self.last_key is not None and (self.v != 0.0 or self.w != 0.0)


# ---- key decoding ------------------------------------------------------------------------------

_CSI = {"A": "up", "B": "down", "C": "right", "D": "left", "I": "focus-in", "O": "focus-out"}


class KeyDecoder:
    """Bytes from a terminal in cbreak mode -> key names (arrow keys in both cursor modes,
    focus reports `ESC [ I` / `ESC [ O`); an incomplete escape sequence waits for more bytes."""

    def __init__(self) -> None:
        self._buf = b""

    def feed(self, data: bytes) -> list[str]:
        buf = self._buf + data
        out: list[str] = []
        i = 0
        while i < len(buf):
            c = buf[i]
            if c == 0x1B:
                if i + 1 >= len(buf):
                    break  # wait: maybe the start of a sequence
                if buf[i + 1] in (0x5B, 0x4F):  # '[' or 'O'
                    j = i + 2
                    while j < len(buf) and (0x30 <= buf[j] <= 0x3F):  # parameter bytes
                        j += 1
                    if j >= len(buf):
                        break
                    out.append(_CSI.get(chr(buf[j]), "unknown"))
                    i = j + 1
                    continue
                out.append("esc")
                i += 1
                continue
            if c == 0x03:
                out.append("ctrl-c")
            elif c < 0x80:
                out.append(chr(c))
            else:
                out.append("unknown")
            i += 1
        self._buf = buf[i:]
        return out

    def flush(self) -> list[str]:
        """A lone ESC that no sequence followed."""
        if self._buf == b"\x1b":
            self._buf = b""
            return ["esc"]
        return []


# ---- links -------------------------------------------------------------------------------------

class RobotLink:
    """A connected `patrolbot.driver.robot.Robot` (the driver re-sends the held setpoint itself)."""

    kind = "direct"

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.name = robot.info.robot_id if robot.info else str(robot.robot)
        self.model = robot.info.model if robot.info else ""  # "Pioneer 3-DX (p3dx-sh)"
        self.note = ""

    def limits(self) -> tuple[float, float]:
        lim = self.robot.limits
        return lim.trans_max, lim.rot_max

    def act(self, action: tuple) -> None:
        r = self.robot
        try:
            if action[0] == "vel":
                if not r.vel_rotvel(action[1], action[2]):
                    st = r.latest
                    prot = r.protection
                    self.note = ("refused: e-stop button pressed" if st is not None and st.estop_pressed
                                 else f"refused: {prot.cause.split(':')[0]}, motors disabled (r to enable)"
                                 if prot.latched else "refused: motors disabled (r to enable)")
                else:
                    self.note = ""
            elif action[0] == "stop":
                r.stop()
            elif action[0] == "estop":
                r.estop()
            elif action[0] == "enable":
                r.enable(True)
        except LinkError as exc:
            self.note = f"link: {exc}"

    def poll(self) -> None:
        """Take the queued states (the status reads robot.latest)."""
        for _ in range(100):
            try:
                self.robot.next_state(timeout=0.0)
            except LinkError:
                return

    def status(self) -> Status:
        st = self.robot.latest
        h = self.robot.health
        s = Status(link=h.state, sip_rate_hz=h.sip_rate_hz, note=self.note)
        if h.state == "connected" and self.note.startswith("link:"):
            self.note = s.note = ""
        if st is not None and time.monotonic() - st.t < 1.0:  # never show an old state as current
            s.v_mm_s, s.w_deg_s = st.v * 1000.0, math.degrees(st.w)
            s.battery_v = st.battery_real_v or st.battery_v
            s.motors, s.estop_pressed = st.motors_enabled, st.estop_pressed
            s.protection = self.robot.protection.as_dict()
        return s

    def periodic(self, core: TeleopCore, now: float) -> None:  # noqa: ARG002 - the driver holds it
        return

    def close(self) -> None:
        try:
            self.robot.stop()
        except LinkError:
            pass
        self.robot.close()  # VEL 0, RVEL 0, ENABLE 0, CLOSE


class ZenohLink:
    """Through a running `patrolbot serve` for robot `robot_id` on `session`."""

    kind = "zenoh"

    def __init__(self, session: Any, robot_id: str, *, root: str = "patrolbot", info_timeout_s: float = 3.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.session = session
        self.name = robot_id
        self.base = f"{root}/{robot_id}"
        self.clock = clock
        self.note = ""
        self._lock = threading.Lock()
        self._latest: dict[str, tuple[float, dict[str, Any]]] = {}
        self._last_sent = -math.inf
        self.info = self._query_info(info_timeout_s)
        ident = (self.info.get("params") or {}).get("identity") or {}
        named = ident.get("name") and ident.get("subclass")
        self.model = f"{ident['name']} ({ident['subclass']})" if named else ""
        self._subs = [session.declare_subscriber(f"{self.base}/{s}", self._on_sample)
                      for s in ("state/odom", "state/battery", "state/link", "state/sip", "log")]

    def _query_info(self, timeout: float) -> dict[str, Any]:
        key = f"{self.base}/state/info"
        try:
            for reply in self.session.get(key, timeout=timeout):
                if reply.ok is not None:
                    return json.loads(reply.ok.payload.to_bytes())
        except Exception as exc:  # a closed or misconfigured session
            raise UnavailableError(f"zenoh query {key} failed: {exc}") from None
        raise UnavailableError(f"no patrolbot serve answers for robot {self.name!r} on Zenoh ({key}); start "
                               f"one, e.g. `patrolbot serve sim://` or `patrolbot serve tcp://127.0.0.1:8101`")

    def limits(self) -> tuple[float, float]:
        params = self.info.get("params") or {}
        svc = params.get("service") or {}
        fw = params.get("firmware") or {}
        vel = svc.get("max_vel_mm_s") or fw.get("trans_vel_max_mm_s")
        rot = svc.get("max_rotvel_deg_s") or fw.get("rot_vel_max_deg_s")
        if not vel or not rot:
            raise UnavailableError(f"{self.base}/state/info carries no speed limits")
        return float(vel), float(rot)

    def _on_sample(self, sample: Any) -> None:
        stream = str(sample.key_expr)[len(self.base) + 1:]
        try:
            payload = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        with self._lock:
            self._latest[stream] = (self.clock(), payload)
            if stream == "log" and isinstance(payload, dict) and payload.get("level", 0) >= 3:
                self.note = str(payload.get("message", ""))[:120]

    def _ask(self, name: str, payload: dict[str, Any]) -> None:
        key = f"{self.base}/cmd/{name}"
        try:
            replies = list(self.session.get(key, payload=json.dumps(payload).encode(), timeout=1.0))
        except Exception as exc:
            self.note = f"cmd/{name}: {exc}"
            return
        if not replies:
            self.note = f"cmd/{name}: no reply from serve"
        elif replies[0].err is not None:
            try:
                reason = json.loads(replies[0].err.payload.to_bytes()).get("reason")
                self.note = reason or f"cmd/{name} refused"
            except ValueError:
                self.note = f"cmd/{name} refused"

    def _vel(self, v_mm_s: float, w_deg_s: float) -> None:
        body = json.dumps({"v": v_mm_s / 1000.0, "w": math.radians(w_deg_s)}).encode()
        self.session.put(f"{self.base}/cmd/vel", body)
        self._last_sent = self.clock()

    def act(self, action: tuple) -> None:
        if action[0] == "vel":
            self._vel(action[1], action[2])
        elif action[0] == "stop":
            self._ask("stop", {})
        elif action[0] == "estop":
            self._ask("estop", {})
        elif action[0] == "enable":
            self._ask("enable", {"enable": True})

    def periodic(self, core: TeleopCore, now: float) -> None:
        """Keep cmd/vel streaming while driving (serve stops the robot 0.5 s after it ends)."""
        if core.driving and now - self._last_sent >= STREAM_PERIOD_S:
            self._vel(core.v, core.w)

    def poll(self) -> None:
        return

    def status(self) -> Status:
        now = self.clock()
        with self._lock:
            latest = dict(self._latest)
            note = self.note
        s = Status(note=note)

        def get(stream: str) -> dict[str, Any] | None:
            item = latest.get(stream)
            return None if item is None or now - item[0] > 2.0 else item[1]

        odom, bat, link, sip = get("state/odom"), get("state/battery"), get("state/link"), get("state/sip")
        if odom:
            s.v_mm_s, s.w_deg_s = odom["v"] * 1000.0, math.degrees(odom["omega"])
        if bat:
            s.battery_v = bat.get("voltage")
        if link:
            s.link = f"serve: {link.get('state', '?')}"
            s.sip_rate_hz = (link.get("counters") or {}).get("sip_rate_hz")
            prot = link.get("protection")
            s.protection = prot if isinstance(prot, dict) else None
        else:
            s.link = "serve: no state for 2 s" if latest else "serve: no state yet"
        if sip:
            flags = (sip.get("fields") or {}).get("flags")
            if isinstance(flags, int):
                s.motors, s.estop_pressed = bool(flags & 0x0001), bool(flags & 0x0020)
        return s

    def close(self) -> None:
        self._ask("stop", {})
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:
                pass


UNITS = "v mm/s, ω °/s (+ω turns left), as on the command line"  # the dashboard's too
STATUS_LINES = 6  # what status_lines returns, always: a redraw moves the cursor up a fixed count


def status_lines(core: TeleopCore, st: Status, width: int) -> list[str]:
    """The status, STATUS_LINES lines each within `width` (an 80-column terminal shows all of it):
    commanded and measured v and ω; motors, e-stop, battery and link; the dead man and why the
    robot is at rest; the protective layer; the link's last message over two lines."""

    def f(x: float | None, fmt: str) -> str:
        return "-" if x is None else format(x, fmt)

    motors = "-" if st.motors is None else ("on" if st.motors else "OFF")
    estop = "-" if st.estop_pressed is None else ("PRESSED" if st.estop_pressed else "released")
    rate = f" {st.sip_rate_hz:.1f} Hz" if st.sip_rate_hz is not None else ""
    state = (f"driving; hold a key (dead man {core.deadman_s:g} s)" if core.driving or not core.stopped_by
             else core.stopped_by)
    note = st.note or "-"
    cols = max(20, width - 1)
    lines = [f"command   v {core.v:+5.0f} mm/s  ω {core.w:+4.0f} °/s    "
             f"measured  v {f(st.v_mm_s, '+5.0f')} mm/s  ω {f(st.w_deg_s, '+4.0f')} °/s",
             f"motors {motors}  e-stop button {estop}  batt {f(st.battery_v, '.1f')} V  link {st.link}{rate}",
             f"state     {state}",
             protection_line(st, width)]
    msg = f"message   {note}"
    lines += [msg[:cols], msg[cols:2 * cols]]
    return [line if len(line) <= cols else line[:cols - 1] + "…" for line in lines]


def protection_line(st: Status, width: int) -> str:
    """The protective layer's line: why the speed is limited (an obstacle, a bumper), else the
    nearest echoes in the path ahead and behind."""
    from .obstacle import protection_text

    return ("protect   " + protection_text(st.protection, max(10, width - 11)))[:max(10, width - 1)]

