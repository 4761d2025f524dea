"""`Robot`: one I/O thread runs a `ClientSession` over a transport; the caller gets one state per SIP.

    with Robot("tcp://127.0.0.1:8101") as robot:
        for state in robot.states(timeout=1.0):
            robot.vel_rotvel(300, 0)          # thread-safe; held and re-sent as ARIA does

Commands issued between two `next_state()` calls apply to the next cycle (in lockstep the
SIM_STEP for that cycle is sent after them). `close()` always stops, disables and CLOSEs.

This class is the facade; the work is done by its parts, which share one lock:
`SessionPump` (pump.py: the session on its transport, its events), `LinkIO` (link_io.py: the I/O
thread, the reader lease, connect and close), `StateIntake` (intake.py: packets to states),
`CommandBuilder` and `CommandPath` (commands.py: user units to wire commands, and the one way
every command takes to the session), `Protector` (protect.py: the protective layer on that way),
over `RobotOptions`, `CyclePairer` and `LinkSupervisor`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

from ..params import RobotParams
from ..transport import Endpoint, RobotAddress, open_endpoint, parse_robot
from .commands import CommandBuilder, CommandPath
from .identity import MotionLimits, RobotInfo
from .intake import StateIntake
from .link import LinkState
from .link_io import LinkIO
from .logs import RateLimitedWarning
from .options import RobotOptions, effective
from .protect import Protector, ProtectStatus
from .pump import SessionPump
from .state import LinkHealth, RobotState

__all__ = ["MotionLimits", "Robot", "RobotInfo"]


class Robot:
    """A connected PatrolBot (or any ARCOS server). See the module docstring for the pattern."""

    def __init__(self, robot: str | RobotAddress, options: RobotOptions | None = None,
                 **kwargs: Any) -> None:
        """`robot`: a robot string or a parsed `RobotAddress` (with `baud` given, its text is parsed
        again with that baud). `options` and/or keywords of `RobotOptions` (keywords win)."""
        opts = replace(options or RobotOptions(), **kwargs)
        opts.check()
        self.options = opts
        if isinstance(robot, RobotAddress):
            self.robot = robot.raw
            self.address = robot if opts.baud is None else parse_robot(robot.raw, opts.baud)
        else:
            self.robot = robot
            self.address = parse_robot(robot, opts.baud)
        self.endpoint: Endpoint = open_endpoint(self.address, opts.transport_options)
        eff = effective(opts, self.endpoint)
        cond = threading.Condition(threading.RLock())
        warn = RateLimitedWarning()
        self._lock = cond
        self._intake = StateIntake(cond, self.robot, opts, sim_stat=eff.sim_stat, sim_truth=eff.sim_truth,
                                   warn=warn)
        self._pump = SessionPump(cond, self.robot, self.address, self.endpoint, opts, eff, self._intake)
        self._io = LinkIO(self._pump, self._intake)
        self._build = CommandBuilder(self.robot, cond, self._intake, warn)
        self._protect = Protector(self._intake, opts, warn)
        self._path = CommandPath(self._pump, self._intake, warn, protector=self._protect)
        self._intake.on_state = self._path.on_state
        self._send = self._path.submit

    # ---- what the robot is ------------------------------------------------------------------------

    @property
    def info(self) -> RobotInfo | None:
        """Identity and configuration, once connected (None before)."""
        return self._intake.info

    @property
    def params(self) -> RobotParams | None:
        """The parameter set in use: the fixed one, or the one chosen for the robot's subclass."""
        return self._intake.params

    @property
    def latest(self) -> RobotState | None:
        """The newest state (marked `stale` once the link is lost), None before the first."""
        return self._intake.latest

    @property
    def limits(self) -> MotionLimits:
        """A copy of the limits in force (NotConnected before the first connect)."""
        with self._lock:
            return replace(self._build.limits())

    @property
    def protection(self) -> ProtectStatus:
        """What the protective layer decided last: the limit on the speed and its cause, the nearest
        echoes in the path ahead and behind, a bumper latch (driver/protect.py)."""
        with self._lock:
            return self._protect.status()

    @property
    def connected(self) -> bool:
        return self._pump.link.state == LinkState.CONNECTED

    @property
    def health(self) -> LinkHealth:
        with self._lock:
            now = time.monotonic()
            intake, pump = self._intake, self._pump
            sess = pump.session
            packets, checksum_errors, dropped, resteps, duplicates = pump.counters()
            return LinkHealth(
                state=str(pump.link.state), sip_rate_hz=intake.rate.rate(now),
                last_sip_age_s=None if intake.last_sip_t is None else now - intake.last_sip_t,
                sips=intake.pairer.sips, packets=packets, checksum_errors=checksum_errors,
                dropped_bytes=dropped, reconnects=pump.link.reconnects, refused_commands=self._path.refused,
                clipped_commands=self._build.clipped, missed_states=intake.missed,
                baud=sess.baud if sess else None, resteps=resteps, duplicate_cycles=duplicates,
            )

    # options read by the layers above (the loop, the service)
    @property
    def pose_source(self) -> str:
        return self.options.pose_source

    @property
    def link_timeout_s(self) -> float:
        return self.options.link_timeout_s

    @property
    def auto_reconnect(self) -> bool:
        return self.options.auto_reconnect

    # ---- lifecycle ---------------------------------------------------------------------------------

    def __enter__(self) -> Robot:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def connect(self) -> RobotInfo:
        """Open the link and run the handshake; UnavailableError / ConfigError on failure."""
        if not self._io.running:
            self._intake.prepare()  # the parameter sets: YAML here, never in the I/O thread
        self._io.connect(self.options.connect_timeout_s)
        assert self._intake.info is not None
        self._io.call_locked(self._protect.prepare)  # its set-up here, not in a run's first cycle
        return self._intake.info

    def close(self) -> None:
        """Stop (VEL 0, RVEL 0), ENABLE 0, CLOSE 1, then release the link. Safe to call twice."""
        self._io.close()

    # ---- states ------------------------------------------------------------------------------------

    def next_state(self, timeout: float = 1.0) -> RobotState:
        """The next state, exactly once per SIP.

        LinkLost once when the link went down, NotConnected when closed, LinkTimeout when no
        SIP arrives within `timeout` (also while reconnecting)."""
        return self._io.next_state(timeout)

    def states(self, timeout: float = 1.0) -> Iterator[RobotState]:
        """Iterate over states until the link is lost or closed (raises LinkError then)."""
        while True:
            yield self._io.next_state(timeout)

    def step_ahead(self) -> bool:
        """Lockstep: send the next SIM_STEP, with the commands held for it, now rather than at the
        next `next_state()`, so the robot computes its next cycle while the caller finishes this
        one (metrics, telemetry). The same bytes in the same order, only earlier; commands given
        after it go with the step after. False (nothing sent) unless in caller-driven lockstep
        with no step outstanding."""
        return self._io.step_ahead()

    # ---- commands: each is built (units, clipping) and submitted on the one command path -----------
    # True once sent; False when a motion command is refused (motors off, e-stop pressed);
    # NotConnected while the link is down (nothing is queued).

    def vel(self, mm_s: float) -> bool:
        """Translational velocity (VEL, mm/s), held and re-sent."""
        return self._send(self._build.vel(mm_s))

    def rotvel(self, deg_s: float) -> bool:
        """Rotational velocity (RVEL, deg/s, + ccw), held and re-sent."""
        return self._send(self._build.rotvel(deg_s))

    def vel_rotvel(self, mm_s: float, deg_s: float) -> bool:
        """VEL and RVEL together (same cycle)."""
        return self._send(self._build.vel_rotvel(mm_s, deg_s))

    def vel2(self, left_mm_s: float, right_mm_s: float) -> bool:
        """Per-wheel velocities (VEL2, in Vel2Divisor units: 20 mm/s on patrolbot-sh)."""
        return self._send(self._build.vel2(left_mm_s, right_mm_s))

    def wheel_speeds(self, omega_r: float, omega_l: float) -> bool:
        """Wheel angular speeds (rad/s) -> VEL2 with v = R omega (the paper's (30) read backwards)."""
        return self._send(self._build.wheel_speeds(omega_r, omega_l))

    def stop(self) -> bool:
        """VEL 0 + RVEL 0 at once (ARIA's stop), then held; motors stay enabled."""
        return self._send(self._build.stop())

    def estop(self) -> bool:
        """Emergency stop at maximum deceleration (ESTOP); held setpoints become 0."""
        return self._send(self._build.estop())

    def enable(self, on: bool = True) -> bool:
        """Motor power on/off (ENABLE 1/0)."""
        return self._send(self._build.enable(on))

    def set_accel(self, trans_mm_s2: float | None = None, decel_mm_s2: float | None = None,
                  rot_deg_s2: float | None = None, rot_decel_deg_s2: float | None = None) -> bool:
        """SETA +accel / -decel, SETRA +accel / -decel, clipped to the firmware's tops."""
        return self._send(self._build.set_accel(trans_mm_s2, decel_mm_s2, rot_deg_s2, rot_decel_deg_s2))

    def set_max(self, trans_mm_s: float | None = None, rot_deg_s: float | None = None) -> bool:
        """SETV / SETRV: current maximum speeds (clipped to the tops); later commands clip to these."""
        return self._send(self._build.set_max(trans_mm_s, rot_deg_s))

    def head(self, deg: float) -> bool:
        """Turn to an absolute heading (HEAD, degrees in the firmware's odometry frame, + ccw)."""
        return self._send(self._build.head(deg))

    def move(self, mm: float) -> bool:
        """Drive a distance (MOVE, mm, + forward) at up to the SETV speed; PULSE keeps the link alive."""
        return self._send(self._build.move(mm))

    def rotate(self, deg_s: float) -> bool:
        """Rotational velocity via ROTATE (ArCommands: a duplicate of RVEL), held and re-sent."""
        return self._send(self._build.rotate(deg_s))

    def send_raw(self, cmd: int, arg: int | str | bytes | None = None) -> bool:
        """Any other ARCOS command, one-shot (e.g. SONAR 0)."""
        return self._send(self._build.raw(cmd, arg))
