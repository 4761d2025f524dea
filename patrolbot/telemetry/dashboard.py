"""Live terminal dashboard over Zenoh: robots by liveliness, pose, errors, velocities, link, loop.

`DashboardModel` holds the latest record per robot and stream (fed by Zenoh callbacks, or
directly in tests) and renders plain text; `run_dashboard` redraws it at a fixed rate, with
ANSI on a terminal or as plain frames for scripts. Works the same on a live run and a replay.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

from .records import ROOT

STALE_S = 2.0  # data older than this is shown as stale
NO_TOKEN_GRACE_S = 3.0  # a robot without any liveliness token is listed while its data is fresher
RATE_WINDOW_S = 2.0
RATE_STREAMS = ("state/sip", "state/odom", "state/pose")  # what "SIP rate" is measured on, in order

ENTER_ALT = "\x1b[?1049h\x1b[?25l"  # alternate screen, hide cursor
LEAVE_ALT = "\x1b[?25h\x1b[?1049l"
HOME_CLEAR = "\x1b[H"
CLEAR_TO_END = "\x1b[J"
CLEAR_EOL = "\x1b[K"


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
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.prefix = prefix
        self.robot_filter = None if robot in (None, "all") else robot
        self.clock = clock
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
        with self._lock:
            shown = [v for _, v in sorted(self.robots.items()) if v.listed(t)]
            lines = [f"patrolbot dashboard  frame {frame}  t=+{elapsed:.2f}s  prefix {self.prefix}  "
                     f"robots: {len(shown)}" + (f"  (only {self.robot_filter})" if self.robot_filter else "")]
            if not shown:
                lines.append("  waiting for robots (liveliness tokens on "
                             f"{self.prefix}/{self.robot_filter or '*'}/alive/**) ...")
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
    else:
        out.append("  error     - (no controller running)")
    surf = get.get("control/surfaces")
    if surf:
        out.append(f"  surfaces  s1 {_f(surf.get('s1'), '+.4f')}   s2 {_f(surf.get('s2'), '+.4f')}")
    ref, cmd = get.get("control/reference") or {}, get.get("control/command") or {}
    meas = odom or {}
    out.append(f"  v   m/s   desired {_f(ref.get('v'))}   commanded {_f(cmd.get('v'))}   "
               f"measured {_f(meas.get('v'))}")
    out.append(f"  ω   °/s   desired {_deg(ref.get('omega'))}   commanded {_deg(cmd.get('omega'))}   "
               f"measured {_deg(meas.get('omega'))}")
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
    return (f"  link      {state}   SIP {_f(rate, '.1f')} Hz   age {_f(age, '.2f')} s   "
            f"checksum errors {_f(c.get('checksum_errors'), '.0f')}   reconnects "
            f"{_f(c.get('reconnects'), '.0f')}")


# ---- running it -------------------------------------------------------------------------------

class ZenohFeed:
    """Zenoh subscriptions feeding a model: data under `<prefix>/**`, liveliness with history."""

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

        self.subs = [
            session.declare_subscriber(f"{model.prefix}/{robot}/**", on_data),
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

    def close(self) -> None:
        for s in self.subs:
            try:
                s.undeclare()
            except Exception:
                pass


def run_dashboard(model: DashboardModel, out: TextIO | None = None, *, rate: float = 5.0,
                  frames: int | None = None, plain: bool | None = None, wait_s: float = 0.0,
                  stop: threading.Event | None = None) -> int:
    """Redraw `model` at `rate` Hz until `frames` frames were drawn, `stop` is set or Ctrl-C.

    `plain` (default: when `out` is not a terminal) prints each frame as a block of lines,
    otherwise the alternate screen is redrawn in place and restored on exit. Returns frames drawn.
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
    start = anchor = time.monotonic()
    if not plain:
        out.write(ENTER_ALT)
    try:
        while frames is None or drawn < frames:
            if stop is not None and stop.is_set():
                break
            now = time.monotonic()
            lines = model.render(frame=drawn + 1, elapsed=now - start)
            if plain:
                out.write("\n".join(lines) + "\n\n")
            else:
                out.write(HOME_CLEAR + "".join(ln + CLEAR_EOL + "\n" for ln in lines) + CLEAR_TO_END)
            out.flush()
            drawn += 1
            if frames is not None and drawn >= frames:
                break
            # fixed-rate schedule: a slow redraw does not push later frames back
            delay = anchor + drawn * period - time.monotonic()
            if delay < -period:
                anchor -= delay  # fell behind by a whole frame: re-anchor rather than bursting
            delay = max(0.0, delay)
            if stop is not None:
                stop.wait(delay)
            else:
                time.sleep(delay)
    finally:
        if not plain:
            out.write(LEAVE_ALT)
            out.flush()
    return drawn


__all__ = ["DashboardModel", "RobotView", "ZenohFeed", "run_dashboard"]
