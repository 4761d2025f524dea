"""Live terminal dashboard over Zenoh: robots by liveliness, pose, errors, velocities, link, loop.

`DashboardModel` holds the latest record per robot and stream (fed by Zenoh callbacks, or
directly in tests) and renders plain text: motors and e-stop, pose (and truth), the tracking
errors with sparklines of their recent history, velocities, the protective layer (why the speed
is limited, the nearest obstacle in the path), battery, link, loop timing, and
the trajectory run with its progress (time, distance, % done). Its header says whether the
Zenoh session reached a peer and, when no robot is seen, what to start. `run_dashboard` redraws
it at a fixed rate, with ANSI on a terminal (fitted to the terminal's size, redrawn at once
on a resize; keys q quit, space pause) or as plain frames for scripts. Works the same on a
live run and a replay.
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

from ..telemetry.records import ROOT
from .obstacle import protection_text
from .teleop import UNITS

STALE_S = 2.0  # data older than this is shown as stale
NO_TOKEN_GRACE_S = 3.0  # a robot without any liveliness token is listed while its data is fresher
RATE_WINDOW_S = 2.0
RATE_STREAMS = ("state/sip", "state/odom", "state/pose")  # what "SIP rate" is measured on, in order

ENTER_ALT = "\x1b[?1049h\x1b[?25l"  # alternate screen, hide cursor
LEAVE_ALT = "\x1b[?25h\x1b[?1049l"
HOME_CLEAR = "\x1b[H"
CLEAR_TO_END = "\x1b[J"
CLEAR_EOL = "\x1b[K"
CLEAR_ALL = "\x1b[2J"
SPARK_N = 60  # error samples per sparkline (6 s at 10 Hz)
SPARK = "▁▂▃▄▅▆▇█"
START_HINT = (
    "  nothing publishes robot state here yet. Start one of:",
    "    patrolbot serve sim://                   the bundled emulator, served (state, cmd/vel, cmd/run)",
    "    patrolbot sim  +  patrolbot serve tcp://127.0.0.1:8101   (patrolbot sim alone publishes only",
    "                                             sim/truth, and only with a --zenoh-* flag)",
    "    patrolbot run sim:// --trajectory fig5 --realtime      a tracking run, live",
    "  on another machine: --zenoh-connect tcp/HOST:7447 here, or --zenoh-config lan on both.",
    "  a `patrolbot replay` publishes under replay/: watch it with --prefix replay.",
)
FLAG_MOTORS, FLAG_ESTOP = 0x0001, 0x0020  # SIP FLAGS bits (patrolbot.protocol.packets.StandardSip)


@dataclass
class RobotView:
    """What the dashboard knows about one robot."""

    robot: str
    tokens: set[str] = field(default_factory=set)  # live liveliness processes (driver, loop, replay...)
    ever_token: bool = False
    latest: dict[str, tuple[float, dict[str, Any]]] = field(default_factory=dict)  # stream -> (rx, payload)
    arrivals: dict[str, deque[float]] = field(default_factory=dict)
    last_rx: float = -math.inf
    samples: int = 0
    history: dict[str, deque[float]] = field(default_factory=dict)  # xe, ye, theta_e: recent values

    def listed(self, now: float) -> bool:
        """Shown when a token is alive, or (never having had one) while its data is fresh."""
        if self.tokens:
            return True
        return not self.ever_token and now - self.last_rx <= NO_TOKEN_GRACE_S

    def rate(self, stream: str, now: float) -> float | None:
        q = self.arrivals.get(stream)
        if not q:
            return None
        recent = [t for t in q if now - t <= RATE_WINDOW_S]
        if len(recent) < 2:
            return 0.0 if not recent else None
        span = max(now - recent[0], recent[-1] - recent[0])
        return (len(recent) - 1) / span if span > 0 else None


class DashboardModel:
    """Thread-safe store of the latest telemetry per robot; `render()` gives one text frame."""

    def __init__(self, prefix: str = ROOT, robot: str | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 zenoh_status: Callable[[], str] | None = None) -> None:
        self.prefix = prefix
        self.robot_filter = None if robot in (None, "all") else robot
        self.clock = clock
        self.zenoh_status = zenoh_status  # one line about the session (peers reached), or None
        self.robots: dict[str, RobotView] = {}
        self.bad_samples = 0
        self._lock = threading.Lock()

    def _view(self, robot: str) -> RobotView:
        v = self.robots.get(robot)
        if v is None:
            v = self.robots[robot] = RobotView(robot)
        return v

    def _split(self, key: str) -> tuple[str, str] | None:
        parts = key.split("/", 2)
        if len(parts) < 3 or parts[0] != self.prefix:
            return None
        if self.robot_filter is not None and parts[1] != self.robot_filter:
            return None
        return parts[1], parts[2]

    def on_sample(self, key: str, data: bytes, now: float | None = None) -> None:
        """A telemetry sample on `<prefix>/<robot>/<stream>`."""
        sp = self._split(key)
        if sp is None:
            return
        robot, stream = sp
        if stream.startswith(("cmd/", "srv/", "alive/")):
            return
        try:
            payload = json.loads(data)
        except ValueError:
            self.bad_samples += 1
            return
        if not isinstance(payload, dict):
            self.bad_samples += 1
            return
        t = self.clock() if now is None else now
        with self._lock:
            v = self._view(robot)
            v.latest[stream] = (t, payload)
            v.last_rx = t
            v.samples += 1
            q = v.arrivals.setdefault(stream, deque(maxlen=64))
            q.append(t)
            if stream == "control/error":
                for k in ("xe", "ye", "theta_e"):
                    val = payload.get(k)
                    if isinstance(val, int | float) and not isinstance(val, bool) and math.isfinite(val):
                        v.history.setdefault(k, deque(maxlen=SPARK_N)).append(float(val))

    def on_liveliness(self, key: str, alive: bool) -> None:
        """A liveliness token `<prefix>/<robot>/alive/<process>` appeared (True) or went (False)."""
        sp = self._split(key)
        if sp is None or not sp[1].startswith("alive/"):
            return
        robot, process = sp[0], sp[1][len("alive/"):]
        with self._lock:
            v = self._view(robot)
            if alive:
                v.tokens.add(process)
                v.ever_token = True
            else:
                v.tokens.discard(process)

    def listed(self, now: float | None = None) -> list[str]:
        """Robot ids currently shown, sorted."""
        t = self.clock() if now is None else now
        with self._lock:
            return sorted(r for r, v in self.robots.items() if v.listed(t))

    # ---- rendering -------------------------------------------------------------------------
    def render(self, now: float | None = None, frame: int = 0, elapsed: float = 0.0) -> list[str]:
        """One frame as lines of text (no ANSI)."""
        t = self.clock() if now is None else now
        zline = None
        if self.zenoh_status is not None:  # outside the lock: it asks the Zenoh runtime, whose
            try:  # callback threads take the lock in on_sample
                zline = "  " + self.zenoh_status()
            except Exception:  # a closing session must not break the frame
                zline = None
        with self._lock:
            shown = [v for _, v in sorted(self.robots.items()) if v.listed(t)]
            lines = [f"patrolbot dashboard  frame {frame}  t=+{elapsed:.2f}s  prefix {self.prefix}  "
                     f"robots: {len(shown)}" + (f"  (only {self.robot_filter})" if self.robot_filter else ""),
                     f"  units: x, y m; θ °; {UNITS}"]
            if zline is not None:
                lines.append(zline)
            if not shown:
                lines.append("  waiting for robots (liveliness tokens on "
                             f"{self.prefix}/{self.robot_filter or '*'}/alive/**) ...")
                lines.extend(START_HINT)
            for v in shown:
                lines.append("")
                lines.extend(_robot_lines(v, t))
        return lines


def _f(value: Any, fmt: str = "+.3f", none: str = "-") -> str:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return none
    return format(value, fmt)


def _yaw(q: dict[str, Any]) -> float | None:
    try:
        x, y, z, w = (float(q[k]) for k in ("x", "y", "z", "w"))
    except (KeyError, TypeError, ValueError):
        return None
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _mm(m: Any) -> str:
    return _f(m * 1000.0, "+.0f") if isinstance(m, int | float) and not isinstance(m, bool) else "-"


def _deg(rad: Any) -> str:
    return _f(math.degrees(rad), "+.1f") if isinstance(rad, int | float) and not isinstance(rad, bool) \
        else "-"


def _age(v: RobotView, stream: str, now: float) -> str:
    rx = v.latest.get(stream)
    if rx is None:
        return ""
    age = now - rx[0]
    return f"  (stale {age:.1f} s)" if age > STALE_S else ""


def _robot_lines(v: RobotView, now: float) -> list[str]:
    get = {s: p for s, (_, p) in v.latest.items()}
    alive = ", ".join(sorted(v.tokens)) or "no liveliness token"
    name = ""
    info = get.get("state/info")
    if info and isinstance(info.get("identity"), dict):
        ident = info["identity"]
        name = " ".join(str(ident[k]) for k in ("name", "robot_class", "class", "subclass")
                        if ident.get(k))
    head = f"== {v.robot}" + (f" ({name})" if name else "") + f"  [alive: {alive}]"
    quiet = now - v.last_rx
    if v.samples == 0:
        head += "  no data yet"
    elif quiet > STALE_S:
        head += f"  no data for {quiet:.1f} s"
    out = [head + " " + "=" * max(0, 78 - len(head))]
    out.append(_robot_state_line(get))
    model = _model_line(info)
    if model:
        out.append(model)
    if not any(s.startswith("state/") for s in get) and "sim/truth" in get:
        out.append("  (only the emulator's sim/truth: start `patrolbot serve tcp://127.0.0.1:8101` for its "
                   "state)")

    odom, pose = get.get("state/odom"), get.get("state/pose")
    if odom and isinstance(odom.get("pose"), dict):
        p = odom["pose"]
        out.append(f"  pose      x {_f(p.get('x'))} m   y {_f(p.get('y'))} m   θ {_deg(p.get('theta'))}°"
                   f"   ({odom.get('pose_source', 'odom')}){_age(v, 'state/odom', now)}")
    elif pose and isinstance(pose.get("pose"), dict):
        pp = pose["pose"].get("position", {})
        yaw = _yaw(pose["pose"].get("orientation", {}))
        out.append(f"  pose      x {_f(pp.get('x'))} m   y {_f(pp.get('y'))} m   θ {_deg(yaw)}°"
                   f"{_age(v, 'state/pose', now)}")
    else:
        out.append("  pose      -")
    truth = get.get("sim/truth")
    if truth:
        out.append(f"  truth     x {_f(truth.get('x'))} m   y {_f(truth.get('y'))} m   "
                   f"θ {_deg(truth.get('theta'))}°{_age(v, 'sim/truth', now)}")
    err = get.get("control/error")
    if err:
        out.append(f"  error     xe {_f(err.get('xe'))} m   ye {_f(err.get('ye'))} m   "
                   f"θe {_deg(err.get('theta_e'))}°{_age(v, 'control/error', now)}")
        out.extend(_spark_lines(v))
    else:
        out.append("  error     - (no controller running)")
    out.extend(_run_lines(get, v, now))
    surf = get.get("control/surfaces")
    if surf:
        out.append(f"  surfaces  s1 {_f(surf.get('s1'), '+.4f')}   s2 {_f(surf.get('s2'), '+.4f')}")
    ref, cmd = get.get("control/reference") or {}, get.get("control/command") or {}
    meas = odom or {}
    # mm/s and °/s, as teleop and the command line (UNITS)
    out.append(f"  v   mm/s  desired {_mm(ref.get('v'))}   commanded {_mm(cmd.get('v'))}   "
               f"measured {_mm(meas.get('v'))}")
    out.append(f"  ω   °/s   desired {_deg(ref.get('omega'))}   commanded {_deg(cmd.get('omega'))}   "
               f"measured {_deg(meas.get('omega'))}")
    out.append(_protect_line(get, v, now))
    bat = get.get("state/battery")
    if bat:
        soc = bat.get("state_of_charge")
        charge = f"   charge {_f(soc, '.0f')} %" if soc is not None else ""
        out.append(f"  battery   {_f(bat.get('voltage'), '.2f')} V{charge}{_age(v, 'state/battery', now)}")
    else:
        out.append("  battery   -")
    out.append(_link_line(v, get.get("state/link"), now))
    tm = get.get("control/timing")
    if tm:
        lat = tm.get("sip_to_command_s")
        out.append(f"  loop      period {_f(_ms(tm.get('period_s')), '.1f')} ms   late {tm.get('late', '-')}"
                   f"   missed {tm.get('missed', '-')}"
                   + (f"   SIP->cmd {_f(_ms(lat), '.1f')} ms" if lat is not None else ""))
    return out


def _model_line(info: Any) -> str:
    """The model (its subclass: the head line has its name), its body and top speeds, and the
    parameter file in force (state/info), within 80 columns."""
    params = info.get("params") if isinstance(info, dict) else None
    if not isinstance(params, dict):
        return ""
    ident, body, fw = (params.get(k) or {} for k in ("identity", "body", "firmware"))
    src = params.get("sources") or {}
    if not ident.get("subclass"):
        return ""
    try:
        size = f"{body['length_mm'] / 1000:.2f} x {body['width_mm'] / 1000:.2f} m"
        tops = f"{fw['trans_vel_max_mm_s'] / 1000:.2f} m/s {fw['rot_vel_max_deg_s']:.0f}°/s"
    except (KeyError, TypeError):
        size = tops = "-"
    file = src.get("file")
    where = file.replace("\\", "/").rsplit("/", 1)[-1] if isinstance(file, str) and file else (
        "generic set" if src.get("generic") else "-")
    return f"  model     {ident['subclass']}, {size}, {tops}, {where}"
def _protect_line(get: dict[str, Any], v: RobotView, now: float) -> str:
    """The protective layer: why the speed is limited, else the nearest echoes in the path (from
    state/link; a log without it: control/command's limit)."""
    link = get.get("state/link") or {}
    prot = link.get("protection") if isinstance(link, dict) else None
    if isinstance(prot, dict):
        return "  protect   " + protection_text(prot) + _age(v, "state/link", now)
    cmd = get.get("control/command") or {}
    if cmd.get("limit") not in (None, "none"):
        return "  protect   " + protection_text({"enabled": cmd.get("limit") != "off", "limit": cmd["limit"],
                                                 "cause": cmd.get("limit_cause"), "wanted_m_s": cmd.get("v"),
                                                 "allowed_m_s": cmd.get("v_sent")})
    return "  protect   -"


def _robot_state_line(get: dict[str, Any]) -> str:
    sip = get.get("state/sip") or {}
    f = sip.get("fields")
    fields = f if isinstance(f, dict) else {}
    flags = fields.get("flags")
    if not isinstance(flags, int) or isinstance(flags, bool):
        return "  robot     motors -   e-stop -"
    motors = "on" if flags & FLAG_MOTORS else "OFF"
    estop = "PRESSED" if flags & FLAG_ESTOP else "released"
    wh = get.get("state/wheels") or {}
    stall = [s for s, k in (("left", "left_stall"), ("right", "right_stall")) if wh.get(k)]
    return (f"  robot     motors {motors}   e-stop {estop}"
            + (f"   STALL {' '.join(stall)}" if stall else ""))


def sparkline(values: list[float] | deque[float], width: int = SPARK_N) -> str:
    """Values as block characters on a scale symmetric about zero (mid block = 0)."""
    vals = list(values)[-width:]
    if not vals:
        return ""
    top = max(abs(x) for x in vals) or 1.0
    n = len(SPARK) - 1
    return "".join(SPARK[max(0, min(n, round((x / top + 1.0) / 2.0 * n)))] for x in vals)


def _spark_lines(v: RobotView) -> list[str]:
    out = []
    for key, label, scale, unit in (("xe", "xe", 1.0, "m"), ("ye", "ye", 1.0, "m"),
                                    ("theta_e", "θe", math.degrees(1.0), "°")):
        hist = v.history.get(key)
        if not hist:
            continue
        peak = max(abs(x) for x in hist) * scale
        out.append(f"    {label:<3} {sparkline(hist):<{SPARK_N}}  |max| {peak:.3f} {unit}")
    return out


def _run_lines(get: dict[str, Any], v: RobotView, now: float) -> list[str]:
    prog = get.get("control/trajectory")
    summary = get.get("control/summary")
    out = []
    if prog:
        pct = prog.get("percent")
        bar_n = 20
        filled = int(round(bar_n * pct / 100.0)) if isinstance(pct, int | float) else 0
        out.append(f"  run       {prog.get('controller') or '?'} on {prog.get('name')}   "
                   f"{_f(prog.get('t'), '.1f')}/{_f(prog.get('duration_s'), '.1f')} s   "
                   f"[{'#' * filled}{'.' * (bar_n - filled)}] {_f(pct, '.0f')} %   "
                   f"distance {_f(prog.get('distance_m'), '.2f')}/{_f(prog.get('length_m'), '.2f')} m   "
                   f"({prog.get('state')}){_age(v, 'control/trajectory', now)}")
    elif get.get("control/error"):
        out.append("  run       a controller is running (no trajectory progress record)")
    else:
        out.append("  run       - (no trajectory run: `patrolbot run`, or cmd/run to a serve)")
    if summary:
        m = summary.get("metrics") if isinstance(summary.get("metrics"), dict) else {}
        status = f"ABORTED: {summary.get('reason')}" if summary.get("aborted") else "completed"
        out.append(f"  last run  {status}   max |xe| {_f(m.get('max_xe_m'), '.3f')} m   max |ye| "
                   f"{_f(m.get('max_ye_m'), '.3f')} m   max |θe| {_f(m.get('max_theta_e_deg'), '.2f')}°")
    return out


def _ms(s: Any) -> float | None:
    return s * 1000.0 if isinstance(s, int | float) and not isinstance(s, bool) else None


def _link_line(v: RobotView, link: dict[str, Any] | None, now: float) -> str:
    c = link.get("counters", {}) if link else {}
    c = c if isinstance(c, dict) else {}
    rate = c.get("sip_rate_hz")
    if rate is None:  # the robot did not say: measure what arrives here
        for s in RATE_STREAMS:
            rate = v.rate(s, now)
            if rate is not None:
                break
    age = c.get("last_sip_age_s")
    if age is None:
        for s in RATE_STREAMS:
            if s in v.latest:
                age = now - v.latest[s][0]
                break
    state = link.get("state", "?") if link else "?"
    return (f"  link      {state}  SIP {_f(rate, '.1f')} Hz  age {_f(age, '.2f')} s  "  # 80 columns
            f"checksum errors {_f(c.get('checksum_errors'), '.0f')}  reconnects "
            f"{_f(c.get('reconnects'), '.0f')}")


# ---- running it -------------------------------------------------------------------------------

DATA_PARTS = ("state/**", "control/**", "sim/**", "log")


class ZenohFeed:
    """Zenoh subscriptions feeding a model: the data parts (DATA_PARTS), liveliness with history."""

    def __init__(self, session: Any, model: DashboardModel) -> None:
        import zenoh

        self.model = model
        self.session = session
        robot = model.robot_filter or "*"
        put = zenoh.SampleKind.PUT

        def on_data(s: Any) -> None:
            model.on_sample(str(s.key_expr), s.payload.to_bytes())

        def on_alive(s: Any) -> None:
            key = str(s.key_expr)
            model.on_liveliness(key, s.kind == put)
            sp = model._split(key)
            if s.kind == put and sp is not None and "state/info" not in model.robots[sp[0]].latest:
                # info is published once at start: ask the driver's queryable for it (late joiner)
                threading.Thread(target=self._ask_info, args=(sp[0],), daemon=True).start()

        # the parts it shows, one subscription each: `<prefix>/<robot>/**` would also cover cmd/**,
        # which the secured profile lets a viewer neither read nor subscribe to (so it would be
        # refused as a whole and the dashboard would show nothing)
        self.subs = [
            *(session.declare_subscriber(f"{model.prefix}/{robot}/{part}", on_data)
              for part in DATA_PARTS),
            session.liveliness().declare_subscriber(f"{model.prefix}/{robot}/alive/**", on_alive,
                                                    history=True),
        ]

    def _ask_info(self, robot: str) -> None:
        key = f"{self.model.prefix}/{robot}/state/info"
        try:
            for reply in self.session.get(key, timeout=2.0):
                if reply.ok is not None:
                    self.model.on_sample(str(reply.ok.key_expr), reply.ok.payload.to_bytes())
        except Exception:  # the session closed meanwhile, or nobody answers: info stays unknown
            pass

    def status(self) -> str:
        """Whether the session reached anyone: peers and routers connected right now."""
        try:
            peers = len(list(self.session.info.peers_zid()))
            routers = len(list(self.session.info.routers_zid()))
        except Exception:
            return "zenoh: session closed"
        if peers or routers:
            parts = [f"{peers} peer{'s' if peers != 1 else ''}"]
            if routers:
                parts.append(f"{routers} router(s)")
            return "zenoh: connected to " + ", ".join(parts)
        return ("zenoh: no peer reached yet (nothing else on this Zenoh network, or the endpoints "
                "differ: see --zenoh-connect / --zenoh-listen)")

    def close(self) -> None:
        for s in self.subs:
            try:
                s.undeclare()
            except Exception:
                pass


def terminal_size(out: Any) -> tuple[int, int] | None:
    """(columns, rows) of the terminal `out` writes to, or None (not a terminal)."""
    try:
        size = os.get_terminal_size(out.fileno())
    except (AttributeError, OSError, ValueError):
        return None
    return size.columns, size.lines


def fit(lines: list[str], size: tuple[int, int] | None) -> list[str]:
    """Cut lines to the terminal's width and the frame to its height (saying what was left out)."""
    if size is None:
        return lines
    cols, rows = max(10, size[0]), max(3, size[1])
    out = [ln if len(ln) < cols else ln[:cols - 2] + "…" for ln in lines]
    if len(out) > rows - 1:
        hidden = len(out) - (rows - 2)
        out = out[:rows - 2] + [f"… {hidden} more lines: enlarge the terminal, or --robot ID"[:cols - 1]]
    return out


class _Keys:
    """q quits, space pauses, from a terminal in cbreak mode (restored on close)."""

    def __init__(self, fd: int | None) -> None:
        self.fd = fd
        self.saved = None
        if fd is not None:
            import termios
            import tty

            try:
                self.saved = termios.tcgetattr(fd)
                tty.setcbreak(fd, termios.TCSANOW)
            except termios.error:
                self.fd = None

    def read(self) -> str:
        if self.fd is None:
            return ""
        try:
            r, _, _ = select.select([self.fd], [], [], 0)
            return os.read(self.fd, 256).decode("utf-8", "replace") if r else ""
        except OSError:
            return ""

    def close(self) -> None:
        if self.fd is not None and self.saved is not None:
            import termios

            try:
                termios.tcsetattr(self.fd, termios.TCSADRAIN, self.saved)
            except termios.error:
                pass


def run_dashboard(model: DashboardModel, out: TextIO | None = None, *, rate: float = 5.0,
                  frames: int | None = None, plain: bool | None = None, wait_s: float = 0.0,
                  stop: threading.Event | None = None, keys_fd: int | None = None) -> int:
    """Redraw `model` at `rate` Hz until `frames` frames were drawn, `stop` is set, `q` or Ctrl-C.

    `plain` (default: when `out` is not a terminal) prints each frame as a block of lines,
    otherwise the alternate screen is redrawn in place, fitted to the terminal's size (at once
    after a resize, SIGWINCH) and restored on exit. `keys_fd` (a terminal) gives q (quit) and
    space (pause). Returns frames drawn.
    """
    out = sys.stdout if out is None else out
    if plain is None:
        plain = not (hasattr(out, "isatty") and out.isatty())
    period = 1.0 / rate
    drawn = 0
    if wait_s > 0:  # --once: let the first samples and liveliness history arrive
        if stop is not None:
            stop.wait(wait_s)
        else:
            time.sleep(wait_s)
    resized = threading.Event()
    old_winch = None
    if not plain and threading.current_thread() is threading.main_thread():
        try:
            old_winch = signal.signal(signal.SIGWINCH, lambda *_: resized.set())
        except (ValueError, AttributeError):
            old_winch = None
    keys = _Keys(None if plain else keys_fd)
    start = anchor = time.monotonic()
    last_size: tuple[int, int] | None = None
    paused = False
    lines: list[str] = []
    if not plain:
        out.write(ENTER_ALT)
    try:
        while frames is None or drawn < frames:
            if stop is not None and stop.is_set():
                break
            pressed = keys.read()
            if "q" in pressed or "Q" in pressed:
                break
            if " " in pressed:
                paused = not paused
            now = time.monotonic()
            if not paused or not lines:
                lines = model.render(frame=drawn + 1, elapsed=now - start)
            if plain:
                out.write("\n".join(lines) + "\n\n")
            else:
                size = terminal_size(out)
                note = ["  PAUSED (space: go on, q: quit)"] if paused else []
                shown = fit(lines[:1] + note + lines[1:], size)
                clear = CLEAR_ALL if size != last_size else ""  # a resize: nothing of the old frame stays
                last_size = size
                out.write(clear + HOME_CLEAR + "".join(ln + CLEAR_EOL + "\n" for ln in shown[:-1])
                          + (shown[-1] + CLEAR_EOL if shown else "") + CLEAR_TO_END)
            out.flush()
            drawn += 1
            if frames is not None and drawn >= frames:
                break
            # fixed-rate schedule: a slow redraw does not push later frames back
            delay = anchor + drawn * period - time.monotonic()
            if delay < -period:
                anchor -= delay  # fell behind by a whole frame: re-anchor rather than bursting
            delay = max(0.0, delay)
            end = time.monotonic() + delay
            while True:  # wait in slices: a resize or a key redraws at once
                left = end - time.monotonic()
                if left <= 0 or resized.is_set():
                    break
                if keys.fd is not None:
                    try:
                        r, _, _ = select.select([keys.fd], [], [], min(left, 0.05))
                    except InterruptedError:
                        r = []
                    if r:
                        break
                elif stop is not None:
                    if stop.wait(min(left, 0.05)):
                        break
                else:
                    time.sleep(min(left, 0.05))
            if resized.is_set():
                resized.clear()
                anchor = time.monotonic() - drawn * period
    finally:
        keys.close()
        if old_winch is not None:
            signal.signal(signal.SIGWINCH, old_winch)
        if not plain:
            out.write(LEAVE_ALT)
            out.flush()
    return drawn


__all__ = ["DashboardModel", "RobotView", "ZenohFeed", "fit", "run_dashboard", "sparkline", "terminal_size"]
