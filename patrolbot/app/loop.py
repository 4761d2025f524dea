"""The tracking loop through the driver: one control step per SIP (Ts = 100 ms), safe stop on every exit.

    loop = TrackingLoop(robot, make_law("smc"), load_trajectory("fig5"), LoopConfig(), bus)
    result = loop.run()        # RunResult: metrics (estimated pose), truth_metrics, aborted, reason...

Paced by `robot.next_state()` (in lockstep each call advances the emulator one cycle). The
reference is anchored at the robot's first pose shifted by the initial error; its time is robot
time (UCTIME) since the first state, so lockstep and real time give the same t per SIP.

With `resume_s > 0` a stale state or a lost link stops the robot at once as always, then waits
up to resume_s (wall time) for fresh state; the reference time is shifted by the outage so the
run resumes where it paused (counted in `resumes` / `outage_s`, run marked `degraded`).

The driver's protective layer caps each command near an obstacle; a command towards one cut to
zero, or a bumper, ends the run (AbortKind.OBSTACLE) or, with `obstacle_wait_s`, makes it stop and
wait for the way to clear (app/obstacle.py). What limited the speed goes to control/command, the
`log` stream and the result's `protection`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Any

from controller.ends import hold_speed, on_line
from controller.laws import Law
from controller.laws.base import ControlOutput, State, tracking_errors
from controller.metrics import MetricsAccumulator
from controller.predictor import Predictor
from controller.trajectory import Reference, RefSample

from ..errors import (
    Cancelled,
    ConfigError,
    LinkError,
    LinkLost,
    LinkTimeout,
    NotConnected,
    Terminated,
    UnavailableError,
)
from ..telemetry import adapters as ad
from ..telemetry import records as rec
from ..telemetry.bus import TelemetryBus
from ..telemetry.cycle import CycleRecords
from .deadline import CycleTiming, DeadlineMonitor
from .obstacle import ProtectTally, blocked, cleared
from .timebase import FrameAligner, TimeBase, anchor_reference

if TYPE_CHECKING:
    from ..driver.robot import Robot
    from ..driver.state import RobotState

log = logging.getLogger("patrolbot.app.loop")

POSE_SOURCES = ("sip", "encoder")
COMMAND_MODES = ("vel", "vel2")
LOCKSTEP_WAIT_S = 2.0  # in lockstep the robot's clock stops while we wait: only a dead emulator trips this
ENCODER_PREROLL = 10  # states to wait for the first encoder pose (--pose-source encoder)
REFUSED_LIMIT = 5  # consecutive refused motion commands before the run aborts
STALL_LIMIT = 5  # consecutive SIPs with a wheel-stall bit (0.5 s) before the run aborts
REST_WAIT_S = 2.0  # robot time allowed to come to rest after the stop, before ENABLE 0
RESUME_RAMP_MIN_S = 1.0  # shortest ramp of the reference back to speed after a resume


@dataclass(frozen=True)
class LoopConfig:
    """How the loop runs. initial_error is (xe m, ye m, theta_e rad) in the desired frame."""

    settle_s: float = 5.0
    initial_error: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pose_source: str = "sip"
    command: str = "vel"
    anchor: bool = True  # False: the reference is used in the odometry frame as it is
    stale_s: float = 0.3
    late_s: float = 0.02
    max_dt_factor: float = 2.0  # the law's dt is the robot-time period, at most this many Ts
    resume_s: float = 0.0  # > 0: after a stale state / link loss, wait that long to resume (0: abort)
    # Latency-aware control (controller/predictor.py): "off", "auto" (estimated online, starting
    # from predict_prior_s) or a fixed delay in seconds from a SIP's sample to its command acting.
    predict: str | float = "off"
    predict_prior_s: float = 0.0
    # After the reference has stopped, drive the along-track error to zero (controller/ends.py)
    # instead of the law's creep; the plan turns it on for the corrected SMC only.
    end_hold: bool = False
    # An obstacle in the way (the protective layer stopped a command towards it): None ends the
    # run; S waits up to S seconds of robot time for it to clear, then goes on (`--on-obstacle`).
    obstacle_wait_s: float | None = None

    def check(self) -> None:
        if self.pose_source not in POSE_SOURCES:
            raise ConfigError(f"pose source {self.pose_source!r}: expected sip or encoder")
        if self.command not in COMMAND_MODES:
            raise ConfigError(f"command mode {self.command!r}: expected vel or vel2")
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0):
            raise ConfigError(f"settle time must be >= 0 s, got {self.settle_s}")
        if len(self.initial_error) != 3 or not all(math.isfinite(v) for v in self.initial_error):
            raise ConfigError(f"initial error must be 3 finite numbers, got {self.initial_error}")
        if not self.stale_s > 0:
            raise ConfigError(f"stale timeout must be > 0 s, got {self.stale_s}")
        if not (math.isfinite(self.resume_s) and self.resume_s >= 0):
            raise ConfigError(f"resume time must be >= 0 s, got {self.resume_s}")
        if isinstance(self.predict, str):
            if self.predict not in ("off", "auto"):
                raise ConfigError(f"predict {self.predict!r}: expected off, auto or a delay in seconds")
        elif not (math.isfinite(self.predict) and 0.0 <= self.predict <= 0.4):
            raise ConfigError(f"predict delay must be 0..0.4 s, got {self.predict}")
        w = self.obstacle_wait_s
        if w is not None and not (math.isfinite(w) and w > 0):
            raise ConfigError(f"obstacle wait must be > 0 s or None, got {w}")


class AbortKind(StrEnum):
    """Why a run ended early; code branches on this, `RunResult.reason` is the text for people."""

    STALE = "stale"  # no fresh state within the stale time
    LINK = "link"  # the link was lost (or closed)
    STALLED = "stalled"  # a wheel stayed stalled
    REFUSED = "refused"  # the robot refused motion commands (e-stop, motors off)
    OBSTACLE = "obstacle"  # an obstacle in the way (sonar within the clearance) or a bumper contact
    CANCELLED = "cancelled"  # cancelled on request (the service's cmd/cancel, cmd/stop, ...)
    INTERRUPTED = "interrupted"  # SIGINT / SIGTERM
    ERROR = "error"  # anything else (the law, telemetry, a callback)


@dataclass
class RunResult:
    """Outcome of one run; `as_dict()` is the `patrolbot run --json` object."""

    metrics: dict[str, Any]
    truth_metrics: dict[str, Any] | None
    extended: dict[str, Any]
    aborted: bool
    reason: str | None
    cycles: int
    late: int
    missed: int
    skipped: int
    duration_s: float  # trajectory time covered (s)
    wall_s: float
    controller: str
    trajectory: str
    robot: str
    robot_id: str | None
    lockstep: bool
    pose_source: str
    command: str
    initial_error: tuple[float, float, float]
    settle_s: float
    timing: dict[str, Any]
    interrupted: str | None = None  # "SIGINT" / "SIGTERM"
    log: str | None = None
    anchor: tuple[float, float, float] | None = None  # reference start pose in the odometry frame
    trace: dict[str, list[float]] = field(default_factory=dict, repr=False)  # per-cycle columns
    resumes: int = 0  # outages (stale state / link loss) the run resumed after
    outage_s: float = 0.0  # wall time lost in those outages
    degraded: bool = False  # True when the run resumed at least once
    abort: AbortKind | None = None  # why it aborted (None: it did not)
    resteps: int = 0  # lockstep: SIM_STEPs re-sent for a late or lost cycle (each answered, never run twice)
    predict: dict[str, Any] = field(default_factory=dict)  # the predictor: mode, delay used/estimated
    protection: dict[str, Any] = field(default_factory=dict)  # what the protective layer did (obstacle.py)

    def as_dict(self) -> dict[str, Any]:
        return {
            "metrics": self.metrics, "truth_metrics": self.truth_metrics, "aborted": self.aborted,
            "reason": self.reason, "cycles": self.cycles, "late": self.late, "missed": self.missed,
            "skipped": self.skipped, "duration_s": self.duration_s, "wall_s": self.wall_s,
            "controller": self.controller, "trajectory": self.trajectory, "robot": self.robot,
            "robot_id": self.robot_id, "lockstep": self.lockstep, "pose_source": self.pose_source,
            "command": self.command,
            "initial_error": {"xe_m": self.initial_error[0], "ye_m": self.initial_error[1],
                              "theta_e_deg": math.degrees(self.initial_error[2])},
            "settle_s": self.settle_s, "interrupted": self.interrupted, "timing": self.timing,
            "extended": self.extended, "log": self.log,
            "anchor": None if self.anchor is None else list(self.anchor),
            "resumes": self.resumes, "outage_s": self.outage_s, "degraded": self.degraded,
            "abort": None if self.abort is None else str(self.abort),
            "resteps": self.resteps, "predict": self.predict, "protection": self.protection,
        }


TRACE_KEYS = ("t", "x", "y", "theta", "v", "w", "xd", "yd", "thd", "vd", "wd", "xe", "ye", "the",
              "s1", "s2", "v_cmd", "w_cmd", "tx", "ty", "tth")


class _Abort(Exception):
    """Ends the loop: its kind, and the reason as text."""

    def __init__(self, kind: AbortKind, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind



def _map_pose(st: RobotState) -> tuple[float, float, float] | None:
    """The true pose in the emulator's map (sim/truth's `map`), when the emulator runs in one."""
    t = st.truth
    return (t.x, t.y, t.theta) if t is not None and t.in_map else None

class TrackingLoop:
    """Runs `law` on `robot` (a connected `patrolbot.driver.robot.Robot`) along `reference`.

    `bus` (a TelemetryBus or None) gets the driver and control streams each cycle;
    `on_cycle(k, state, out)` is called after each command (tests and tools; may raise), and on
    each state while the run waits for an obstacle to clear; `on_ready()` once, after the run's
    info record is out and just before its first cycle (a fleet's common start).
    """

    def __init__(self, robot: Robot, law: Law, reference: Reference, config: LoopConfig | None = None,
                 bus: TelemetryBus | None = None, *,
                 on_cycle: Callable[[int, RobotState, ControlOutput], None] | None = None,
                 controller_name: str | None = None, world: Any = None,
                 on_ready: Callable[[], None] | None = None) -> None:
        self.robot = robot
        self.on_ready = on_ready
        self.law = law
        self.reference_in = reference
        self.reference: Reference | None = None
        self.cfg = config or LoopConfig()
        self.cfg.check()
        self.bus = bus
        self.on_cycle = on_cycle
        self.world = world  # a telemetry.mapview.WorldTelemetry: sonar, bumpers, map -> odom each cycle
        self.controller_name: str = controller_name or law.name
        info = robot.info
        self.lockstep = bool(info is not None and info.lockstep)
        params = robot.params
        self.wheel_radius = params.physical.wheel_radius_m if params is not None else 0.095
        self.half_track = params.physical.half_track_m if params is not None else 0.24
        self.ts = reference.ts
        self.monitor = DeadlineMonitor(reference.ts, self.cfg.late_s, wall_deadlines=not self.lockstep)
        self.acc = MetricsAccumulator(reference.ts)
        self.acc_truth = MetricsAccumulator(reference.ts)
        self.timebase = TimeBase()
        self.truth_frame = FrameAligner()
        self.trace: dict[str, list[float]] = {k: [] for k in TRACE_KEYS}
        self.skipped = 0
        self._refused = 0
        self._stalled = 0
        self._wall0_ns = time.time_ns()
        self._mono0 = time.monotonic()
        self._last_t: float | None = None  # host time of the last state used
        self._prev_truth: tuple[float, float, float, float] | None = None
        self._t = 0.0
        self.resumes = 0
        self.outage_s = 0.0
        self._host_shift = 0.0  # robot time removed by resumes, also taken off host times for the monitor
        self._ramp: tuple[float, float] | None = None  # (reference t at the resume, ramp length s)
        self.predictor = Predictor(self.cfg.predict, self.cfg.predict_prior_s)
        self._cycle_records: CycleRecords | None = None  # built on the first cycle with a bus
        self.tally = ProtectTally()

    # ---- the run ---------------------------------------------------------------------------

    def run(self) -> RunResult:
        """Drive the whole trajectory (+ settle); always ends with VEL 0/RVEL 0, and with ENABLE 0
        unless the run completed (then the motors stay as the run found them)."""
        wall0 = time.monotonic()
        kind: AbortKind | None = None
        reason: str | None = None
        interrupted: str | None = None
        try:
            self._publish_info()
            if self.on_ready is not None:
                self.on_ready()
            self._loop()
        except _Abort as exc:
            kind, reason = exc.kind, str(exc)
        except LinkError as exc:
            kind, reason = AbortKind.LINK, f"link: {exc}"
        except Cancelled:
            kind, reason = AbortKind.CANCELLED, "cancelled"
        except KeyboardInterrupt as exc:
            interrupted = "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"
            kind, reason = AbortKind.INTERRUPTED, f"interrupted ({interrupted})"
        except Exception as exc:  # any failure in the law, the telemetry or a callback: stop safely
            log.exception("tracking loop failed")
            kind, reason = AbortKind.ERROR, f"error: {type(exc).__name__}: {exc}"
        finally:
            # no state is coming: do not wait for the robot to come to rest. A run that ended
            # normally leaves the motors as it found them (ARIA does too), so a patrol's next run
            # can start; every abort disables them.
            self._safe_stop(wait_rest=kind not in (AbortKind.STALE, AbortKind.LINK), disable=kind is not None)
        return self._result(kind, reason, interrupted, time.monotonic() - wall0)

    def _loop(self) -> None:
        cfg, robot = self.cfg, self.robot
        st = self._next()
        if cfg.pose_source == "encoder":
            for _ in range(ENCODER_PREROLL):
                if st.enc_pose is not None:
                    break
                st = self._next()
            if st.enc_pose is None:
                raise UnavailableError(
                    f"{robot.robot}: no ENCODER packets, so no encoder pose (use --pose-source sip)")
        pose0 = self._pose(st)
        ref = self.reference_in
        self.reference = ref = anchor_reference(ref, pose0, cfg.initial_error) if cfg.anchor else ref
        self.anchor_pose = ref.start_pose
        if st.truth is not None:
            self.truth_frame.align(pose0, (st.truth.x, st.truth.y, st.truth.theta))
        self.law.reset(st.v, st.w)
        end_t = ref.duration + cfg.settle_s
        k = 0
        while True:
            t_robot = self.timebase(st.robot_time)
            t, scale = self._warped(t_robot)
            self._t = t
            timing = self.monitor.tick(t_robot, st.t - self._host_shift,
                                       robot_clock=getattr(st.sip, "uctime", None) is not None)
            x, y, th = self._pose(st)
            r = ref.sample(t)
            if scale is not None:
                r = self._scaled(r, *scale)
            dt = min(max(timing.period_s, 0.5 * self.ts), cfg.max_dt_factor * self.ts)
            meas = State(x, y, th, st.v, st.w)
            if self.predictor.enabled:
                # the law acts at the state and reference of the moment its command takes effect;
                # the errors reported (metrics, control/error) stay those of the measured state
                pred = self.predictor.predict(meas, t_robot)
                r_eff = ref.sample(t + pred.delay_s) if pred.delay_s > 0 else r
                if scale is not None and pred.delay_s > 0:
                    r_eff = self._scaled(r_eff, *scale)
                out = self._step(pred.state, r_eff, dt, t + pred.delay_s, ref.duration)
                self.predictor.commanded(t_robot, out.v_cmd, out.w_cmd)
            else:
                out = self._step(meas, r, dt, t, ref.duration)
            xe, ye, the = tracking_errors(meas, r)
            out = dataclasses.replace(out, xe=xe, ye=ye, theta_e=the)
            self._command(out)
            prot = getattr(self.robot, "protection", None)  # a Robot; test doubles may not have it
            if self.lockstep and t < end_t - 1e-9 and not self._stall_limit(st):
                # the robot runs its next cycle while this one is accounted and published (the
                # loop goes on: no command of this cycle follows, and the bytes are the same)
                self._step_ahead()
            latency = time.monotonic() - st.t
            self.monitor.latency(latency)
            self.acc.add(r.t, out.xe, out.ye, out.theta_e, out, r)
            truth = self._truth(st, r)
            self._record(st, r, out, (x, y, th), truth)
            self._publish(st, r, out, (x, y, th), truth, timing, latency, prot)
            note = self.tally.add(prot, t)
            if note is not None:
                self._log("INFO" if prot is not None and prot.limit == "slow" else "WARNING", note)
            if self.on_cycle is not None:
                self.on_cycle(k, st, out)
            # A wheel that stays stalled is blocked (an obstacle): driving on only winds the law up.
            self._stalled = self._stalled + 1 if (st.stall_left or st.stall_right) else 0
            if self._stalled >= STALL_LIMIT:  # (as _stall_limit foresaw)
                side = "left" if st.stall_left else "right"
                raise _Abort(AbortKind.STALLED, f"wheel stalled ({side}) for {STALL_LIMIT} SIPs")
            k += 1
            if t >= end_t - 1e-9:
                return
            st = self._obstacle(prot, k, out) if blocked(prot) else self._next()

    # ---- pieces ----------------------------------------------------------------------------

    def _step(self, st: State, r: RefSample, dt: float, t_acts: float, duration: float) -> ControlOutput:
        """The law's command for the state and reference of the moment it acts; once the
        reference has stopped by then, the end hold's (controller/ends.py): its speed instead of
        the law's creep, the law's turn rate on the final pose's line (no lateral term at rest),
        the law's integrator following the speed sent."""
        if not self.cfg.end_hold or t_acts < duration - 1e-9:
            return self.law.step(st, r, dt)
        out = self.law.step(on_line(st, r), r, dt)
        v = hold_speed(st, r)
        self.law.reset(v, out.w_cmd)
        L, R, w = self.half_track, self.wheel_radius, out.w_cmd
        return dataclasses.replace(out, v_cmd=v, wheel_r=(v + L * w) / R, wheel_l=(v - L * w) / R)

    def _stall_limit(self, st: RobotState) -> bool:
        """This cycle's state ends the run as stalled (checked at the end of the cycle)."""
        return (st.stall_left or st.stall_right) and self._stalled + 1 >= STALL_LIMIT

    def _step_ahead(self) -> None:
        step = getattr(self.robot, "step_ahead", None)  # a Robot; test doubles may not have it
        if step is not None:
            step()

    def _next(self) -> RobotState:
        """The next fresh state; _Abort when none arrives within the stale time."""
        stale = self.cfg.stale_s
        while True:
            now = time.monotonic()
            if self.lockstep:
                timeout = LOCKSTEP_WAIT_S
            else:
                base = self._last_t if self._last_t is not None else now
                timeout = max(0.001, base + stale - now)
            try:
                st = self.robot.next_state(timeout=timeout)
            except LinkTimeout:
                waited = time.monotonic() - (self._last_t or now)
                why = f"stale: no SIP for {waited:.2f} s (limit {stale:g} s)"
                if self.cfg.resume_s > 0:
                    return self._outage(AbortKind.STALE, why)
                raise _Abort(AbortKind.STALE, why) from None
            except LinkError as exc:
                if self.cfg.resume_s > 0:
                    return self._outage(AbortKind.LINK, f"link: {exc}")
                raise
            age = time.monotonic() - st.t
            if st.stale or (not self.lockstep and age > stale):
                self.skipped += 1  # never drive on stale data; a fresher SIP may be queued behind it
                continue
            self._last_t = st.t
            return st

    def _outage(self, kind: AbortKind, why: str) -> RobotState:
        """Stop now, wait up to resume_s for a fresh state, re-arm and rebase; _Abort on timeout."""
        cfg, robot = self.cfg, self.robot
        t_last = self._last_t if self._last_t is not None else time.monotonic()
        log.warning("%s: stopped, waiting up to %g s to resume", why, cfg.resume_s)
        try:
            robot.stop()  # never drive on stale data, even while waiting
        except Exception as exc:  # link gone: the firmware stops on the dropped connection/watchdog
            log.warning("stop command not sent: %s", exc)
        deadline = time.monotonic() + cfg.resume_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise _Abort(kind, f"{why}; no fresh state within {cfg.resume_s:g} s (resume)")
            try:
                st = robot.next_state(timeout=min(left, 0.5))
            except LinkTimeout:
                continue  # silent, or reconnecting (the driver backs off): keep waiting
            except NotConnected as exc:
                raise _Abort(kind, f"{why}; {exc}") from None  # closed: no way back on this link
            except LinkLost as exc:
                if not robot.auto_reconnect:
                    raise _Abort(kind, f"{why}; {exc}") from None
                continue  # the driver is reconnecting
            if st.stale or (not self.lockstep and time.monotonic() - st.t > cfg.stale_s):
                self.skipped += 1
                continue
            break
        if not st.motors_enabled:  # a fresh OPEN leaves the motors disabled
            robot.enable(True)
        self.outage_s += st.t - t_last
        self._last_t = st.t
        log.warning("resumed after %.2f s (%d)", st.t - t_last, self.resumes + 1)
        self._rebase(st)
        self.resumes += 1
        return st

    def _obstacle(self, prot: Any, k: int, out: ControlOutput) -> RobotState:
        """The way is blocked: end the run, or stop and wait (obstacle_wait_s) for it to clear; the
        first fresh state once it has, the run's time shifted by the wait. `on_cycle` is called on
        each state of the wait (cycle k, the stop as a zero output), so a caller may cancel it."""
        wait = self.cfg.obstacle_wait_s
        if prot.latched or wait is None:
            raise _Abort(AbortKind.OBSTACLE, prot.cause)
        direction = 1 if prot.wanted_m_s > 0 else -1
        why = prot.cause
        self._log("WARNING", f"{why}: stopped, waiting up to {wait:g} s for the way to clear")
        self.robot.stop()
        still = dataclasses.replace(out, v_cmd=0.0, w_cmd=0.0, wheel_l=0.0, wheel_r=0.0)
        st = self._next()
        t0 = st.robot_time
        while True:
            if self.on_cycle is not None:
                self.on_cycle(k, st, still)
            status = self.robot.protection
            if status.latched:
                raise _Abort(AbortKind.OBSTACLE, status.cause)
            if cleared(status, direction):
                break
            if st.robot_time - t0 >= wait:
                raise _Abort(AbortKind.OBSTACLE, f"{why}; the way did not clear within {wait:g} s")
            st = self._next()
        self.tally.waits += 1
        self.tally.waited_s += st.robot_time - t0
        self._log("INFO", f"the way is clear after {st.robot_time - t0:.1f} s: going on")
        self._rebase(st)
        return st

    def _rebase(self, st: RobotState) -> None:
        """Go on from `st` after a pause (an outage, an obstacle): the run's time shifted so the
        reference resumes where it paused, eased back to speed; the law and predictor restarted."""
        cfg = self.cfg
        if self.timebase.t0 is not None:  # (before the first state there is nothing to shift)
            shift = self.timebase(st.robot_time) - (self._t + self.ts)  # resume one Ts after the pause
            self.timebase.t0 += shift
            self._host_shift += shift
            # The robot restarts from rest: ease the reference back up to speed instead of a step.
            # The ramp starts at the pause (the robot stopped about where the last state put it),
            # so the first sample after the resume is only just past the last one.
            ref = self.reference or self.reference_in
            r = ref.sample(self._t)
            a_max = getattr(ref.limits, "a_max", 0.0) or 0.25
            self._ramp = (self._t, max(RESUME_RAMP_MIN_S, 2.0 * abs(r.v) / a_max))
        self.law.reset(st.v, st.w)  # the integrator restarts from the measured velocities
        # the commands in flight were replaced by the stop: the predictor starts again from what
        # it had learnt of the delay
        self.predictor = Predictor(cfg.predict, self.predictor.delay_s or cfg.predict_prior_s)
        self._prev_truth = None
        self._stalled = self._refused = 0

    def _warped(self, t: float) -> tuple[float, tuple[float, float] | None]:
        """Reference time after a resume: its rate eases 0 -> 1 over the ramp (None: no scaling)."""
        if self._ramp is None:
            return t, None
        t_r, length = self._ramp
        u = t - t_r
        if u >= length:  # ramp done: the reference runs length/2 behind, fold that into the time base
            self._ramp = None
            self.timebase.t0 = (self.timebase.t0 or 0.0) + length / 2
            self._host_shift += length / 2
            return t - length / 2, None
        x = max(u, 0.0) / length  # smoothstep rate s = 3x^2 - 2x^3: no acceleration step at either end
        return t_r + length * (x ** 3 - x ** 4 / 2), (3 * x * x - 2 * x ** 3, (6 * x - 6 * x * x) / length)

    @staticmethod
    def _scaled(r: RefSample, s: float, ds: float) -> RefSample:
        """The sample of the time-warped reference: rates times s, accelerations by the chain rule."""
        return dataclasses.replace(r, v=r.v * s, w=r.w * s, dv=r.dv * s * s + r.v * ds,
                                   dw=r.dw * s * s + r.w * ds)

    def _pose(self, st: RobotState) -> tuple[float, float, float]:
        if self.cfg.pose_source == "encoder" and st.enc_pose is not None:
            return st.enc_pose.x, st.enc_pose.y, st.enc_pose.theta
        return st.x, st.y, st.theta

    def _command(self, out: ControlOutput) -> None:
        if self.cfg.command == "vel2":
            ok = self.robot.wheel_speeds(out.wheel_r, out.wheel_l)
        else:
            ok = self.robot.vel_rotvel(out.v_cmd * 1000.0, math.degrees(out.w_cmd))
        self._refused = 0 if ok else self._refused + 1
        if self._refused >= REFUSED_LIMIT:
            st = self.robot.latest
            why = ("e-stop pressed" if st is not None and st.estop_pressed else "motors disabled")
            raise _Abort(AbortKind.REFUSED, f"robot refused motion commands ({why})")

    def _truth(self, st: RobotState, r: RefSample) -> tuple[float, float, float, float, float] | None:
        """Ground truth in the loop's frame (x, y, theta, v, w), added to the truth metrics."""
        if st.truth is None:
            return None
        if not self.truth_frame.aligned:
            self.truth_frame.align(self._pose(st), (st.truth.x, st.truth.y, st.truth.theta))
        x, y, th = self.truth_frame((st.truth.x, st.truth.y, st.truth.theta))
        v = w = 0.0
        if self._prev_truth is not None:
            px, py, pth, pt = self._prev_truth
            dt = r.t - pt
            if dt > 1e-6:
                v = (math.cos(pth) * (x - px) + math.sin(pth) * (y - py)) / dt
                w = math.remainder(th - pth, 2 * math.pi) / dt
        self._prev_truth = (x, y, th, r.t)
        self.acc_truth.add_pose(r.t, x, y, th, r)
        return x, y, th, v, w

    def _record(self, st: RobotState, r: RefSample, out: ControlOutput, pose: tuple[float, float, float],
                truth: tuple[float, float, float, float, float] | None) -> None:
        tr = self.trace
        nan = math.nan
        row = (r.t, pose[0], pose[1], pose[2], st.v, st.w, r.x, r.y, r.theta, r.v, r.w, out.xe, out.ye,
               out.theta_e, out.s1, out.s2, out.v_cmd, out.w_cmd,
               truth[0] if truth else nan, truth[1] if truth else nan, truth[2] if truth else nan)
        for key, val in zip(TRACE_KEYS, row):
            tr[key].append(float(val))

    def _stamp(self, st: RobotState, t: float) -> int:
        """One timestamp per cycle: virtual time in lockstep, the SIP's host arrival otherwise."""
        if self.lockstep:
            return self._wall0_ns + int(round(t * 1e9))
        return self._wall0_ns + int(round((st.t - self._mono0) * 1e9))

    def _publish(self, st: RobotState, r: RefSample, out: ControlOutput, pose: tuple[float, float, float],
                 truth: tuple[float, float, float, float, float] | None, timing: CycleTiming,
                 latency: float, prot: Any = None) -> None:
        bus = self.bus
        if bus is None:
            return
        t_ns = self._stamp(st, r.t)
        health = self.robot.health
        if self._cycle_records is None:
            self._cycle_records = CycleRecords(bus.robot_id)
        recs = self._cycle_records.build(
            t_ns, st, pose, self.cfg.pose_source, health, r, out, wheel_radius=self.wheel_radius,
            period_s=timing.period_s, late=self.monitor.late, missed=self.monitor.missed,
            sip_to_command_s=latency, truth=truth, truth_map=_map_pose(st), protection=prot)
        if recs is not None:
            if self.world is not None:
                recs += self.world.state(t_ns, st, pose)
            bus.write_many(recs)  # the cycle's records as one batch
            return
        # a NaN or infinity somewhere: the builders refuse (and count) just the payloads holding it
        items = ad.state_payloads(st, t_ns, self.cfg.pose_source, pose)
        items += ad.link_payload(health, t_ns, None if prot is None else prot.as_dict())
        items += ad.control_payloads(
            t_ns, r, out, wheel_radius=self.wheel_radius, period_s=timing.period_s,
            late=self.monitor.late, missed=self.monitor.missed, sip_to_command_s=latency, protection=prot)
        if truth is not None:
            items += ad.truth_payload(t_ns, st.robot_time, (truth[0], truth[1], truth[2]), truth[3], truth[4],
                                      _map_pose(st))
        ad.publish_all(bus, items, t_ns)
        if self.world is not None:
            bus.write_many(self.world.state(t_ns, st, pose))

    def _log(self, level: str, message: str) -> None:
        """A line for the run's log: Python logging, and a `log` record when there is telemetry."""
        log.log(getattr(logging, level), "%s", message)
        if self.bus is not None:
            t = time.time_ns()
            self.bus.publish("log", rec.log(t, level, message, name="patrolbot.run"), t)

    def _publish_info(self) -> None:
        info = self.robot.info
        if self.bus is None or info is None:
            return
        t_ns = time.time_ns()
        ad.publish_all(self.bus, ad.info_payload(info, t_ns), t_ns)
        if self.world is not None:
            self.bus.write_many(self.world.start(t_ns))  # the map, once

    def _safe_stop(self, wait_rest: bool, disable: bool = True) -> None:
        """VEL 0 / RVEL 0 now, wait (bounded) for rest while the link works, then ENABLE 0 if
        `disable`."""
        robot = self.robot
        try:
            robot.stop()
        except Exception as exc:  # link gone: the firmware watchdog stops the robot
            log.warning("stop command not sent: %s", exc)
            return
        if wait_rest:
            try:
                t_stop = None
                while True:
                    st = robot.next_state(timeout=LOCKSTEP_WAIT_S if self.lockstep else self.cfg.stale_s)
                    t_stop = st.robot_time if t_stop is None else t_stop
                    if abs(st.v) < 0.002 and abs(st.w) < 0.005 or st.robot_time - t_stop > REST_WAIT_S:
                        break
            except (LinkError, KeyboardInterrupt):  # a second Ctrl-C skips the wait, not the disable
                disable = True
        if not disable:
            return
        try:
            robot.enable(False)
        except Exception as exc:
            log.warning("ENABLE 0 not sent: %s", exc)

    def _result(self, kind: AbortKind | None, reason: str | None, interrupted: str | None,
                wall: float) -> RunResult:
        info = self.robot.info
        has_truth = len(self.acc_truth) > 0
        ref = self.reference or self.reference_in
        stats = self.monitor.stats()
        return RunResult(
            metrics=self.acc.result(), truth_metrics=self.acc_truth.result() if has_truth else None,
            extended=self.acc.extended() if len(self.acc) else {}, aborted=kind is not None, reason=reason,
            cycles=len(self.acc), late=self.monitor.late, missed=self.monitor.missed,
            skipped=self.skipped, duration_s=self._t, wall_s=wall, controller=self.controller_name,
            trajectory=ref.name, robot=self.robot.robot,
            robot_id=None if info is None else info.robot_id, lockstep=self.lockstep,
            pose_source=self.cfg.pose_source, command=self.cfg.command,
            initial_error=self.cfg.initial_error, settle_s=self.cfg.settle_s, timing=stats,
            interrupted=interrupted, anchor=getattr(self, "anchor_pose", None), trace=self.trace,
            resumes=self.resumes, outage_s=self.outage_s, degraded=self.resumes > 0, abort=kind,
            resteps=self.robot.health.resteps, predict=self.predictor.describe(),
            protection=self.tally.summary(),
        )
