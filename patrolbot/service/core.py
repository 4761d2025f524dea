"""`RobotService`: the driver as a long-running service over Zenoh (what `patrolbot serve` runs).

The main thread reads one state per SIP and publishes it (`publisher`); Zenoh callbacks hand
commands to the dispatcher (`commands`: parse, check, execute; the `Robot` is thread-safe); a
small thread stops the robot when the cmd/vel stream stops (`watchdog`); a trajectory run
(`runs`) takes over the main thread until it ends or is cancelled. This module connects the
robot (with backoff), starts the telemetry, runs the main loop and shuts everything down.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..driver.link import Backoff
from ..driver.protect import ProtectStatus
from ..driver.robot import MotionLimits, Robot, RobotInfo
from ..errors import LinkError, NotConnected, UnavailableError
from ..sdnotify import Notifier
from ..telemetry import records as rec
from ..telemetry.bus import TelemetryBus
from .commands import Ack, CommandCounters, CommandDispatcher, Limits
from .publisher import Publisher, log_metadata
from .runs import RunLifecycle
from .watchdog import VelWatchdog

if TYPE_CHECKING:  # imported where it is opened: a service without a log never loads it
    from ..telemetry.mcap_log import McapLogger

log = logging.getLogger("patrolbot.serve")

STATE_WAIT_S = 0.25  # the main loop wakes at least this often (stop requests, run requests)


@dataclass(frozen=True)
class ServiceOptions:
    """Knobs of `patrolbot serve` (CLI flags)."""

    cmd_timeout_s: float = 0.5  # stop when cmd/vel has been silent this long; 0 disables
    max_vel_mm_s: float | None = None  # a tighter limit than the robot's own
    max_rotvel_deg_s: float | None = None
    reconnect_initial_s: float = 0.5
    reconnect_max_s: float = 5.0
    status_interval_s: float = 1.0


def robot_limits(limits: MotionLimits, options: ServiceOptions) -> Limits:
    """What a command may ask for: the robot's current maxima, tightened by options."""
    vel, rot = limits.trans_max, limits.rot_max
    if options.max_vel_mm_s is not None:
        vel = min(vel, options.max_vel_mm_s)
    if options.max_rotvel_deg_s is not None:
        rot = min(rot, options.max_rotvel_deg_s)
    return Limits.from_robot(vel, rot)


def world_telemetry(robot_id: str, robot: Robot) -> Any:
    """The service's sonar, bumper and map records: the map of an in-process emulator running in one
    (serve sim:// --map), the map pose from an emulator's truth in its map (in_map); sonar and
    bumpers for any robot."""
    from ..app.simlink import emulator_map
    from ..telemetry.mapview import MapLocator, WorldTelemetry

    return WorldTelemetry(robot_id, robot.params, emulator_map(robot), MapLocator(truth=True))


class RobotService:
    """One robot served on `patrolbot/<robot>/...`. `serve()` blocks; `request_stop()` ends it."""

    def __init__(self, open_robot: Callable[[], Robot], options: ServiceOptions | None = None, *,
                 zenoh_session: Callable[[], Any] | None = None, log_path: str | None = None,
                 robot_id: str | None = None, notifier: Notifier | None = None,
                 trajectory_runs: bool = True, extra_sinks: list[Any] | None = None,
                 extensions: Sequence[Callable[[RobotService], Any]] = (),
                 on_ready: Callable[[RobotService], None] | None = None) -> None:
        """`open_robot()` returns a connected Robot (UnavailableError if it cannot);
        `zenoh_session()` opens the session (or returns None: no Zenoh); `trajectory_runs=False`
        refuses cmd/run; `extra_sinks` get every record too (e.g. the Foxglove live view). Each of
        `extensions` is called as `ext(service)` once the session and the bus exist (before the
        first record), may add sinks to `service.bus`, and returns None or an object whose
        `close()` runs first at shutdown (e.g. the ROS 2 node). `on_ready(service)` is called
        once, when the service is first connected and serving (`patrolbot serve`'s ready line)."""
        self.options = options or ServiceOptions()
        self._open_robot = open_robot
        self._open_zenoh = zenoh_session
        self.log_path = log_path
        self.robot_id = robot_id
        self.notifier = notifier
        self.extra_sinks = list(extra_sinks or [])
        self.viz: Any = None  # the VizTracker drawing the 3D scene into the telemetry
        self.robot: Robot | None = None
        self.session: Any = None  # a zenoh.Session (zenoh is imported only where it is opened)
        self.ready = threading.Event()  # set once connected and serving
        self.extensions: list[Any] = []
        self._extension_factories = list(extensions)
        self._on_ready = on_ready
        self._stop = threading.Event()
        self._lock = threading.RLock()  # commands vs watchdog vs run hand-over
        self._entities: list[Any] = []
        self._last_status = 0.0
        self._lost_logged = False
        self._protect_changes = 0
        self.publisher = Publisher()
        self.watchdog = VelWatchdog(self.options.cmd_timeout_s, self._lock, lambda: self._rob.stop(),
                                    self._watchdog_stopped)
        self.lifecycle = RunLifecycle(self._lock, self.watchdog, self.publisher.log,
                                      enabled=trajectory_runs)
        self.dispatcher = CommandDispatcher(self._lock, lambda: self.robot, self._stop.is_set,
                                            self.lifecycle, self.watchdog, self.publisher)

    # ---- what the service is serving -----------------------------------------------------------

    @property
    def bus(self) -> TelemetryBus | None:
        return self.publisher.bus

    @property
    def mcap(self) -> McapLogger | None:
        return self.publisher.mcap

    @property
    def counters(self) -> CommandCounters:
        return self.dispatcher.counters

    @property
    def limits(self) -> Limits | None:
        """What cmd/vel may ask for (known once connected)."""
        return self.dispatcher.limits

    @property
    def runs(self) -> list[dict[str, Any]]:
        """Results of the trajectory runs that have ended, oldest first."""
        return self.lifecycle.results

    @property
    def trajectory_runs(self) -> bool:
        return self.lifecycle.enabled

    @property
    def _rob(self) -> Robot:
        """The robot being served (NotConnected between a loss given up on and the reopen)."""
        robot = self.robot
        if robot is None:
            raise NotConnected("the service is not serving a robot")
        return robot

    @property
    def _info(self) -> RobotInfo:
        info = self._rob.info
        assert info is not None, "a connected robot has its info"
        return info

    @property
    def _bus(self) -> TelemetryBus:
        bus = self.bus
        assert bus is not None, "telemetry is started before anything publishes"
        return bus

    @property
    def _rid(self) -> str:
        assert self.robot_id is not None, "the robot id is known once connected"
        return self.robot_id

    # ---- lifecycle ---------------------------------------------------------------------------

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def request_stop(self) -> None:
        self._stop.set()
        self.lifecycle.stop()

    def serve(self) -> int:
        """Connect (retrying with backoff), serve until `request_stop()` or KeyboardInterrupt, clean up."""
        try:
            if not self._connect_with_backoff():
                return 0
            self._start()
            self.watchdog.start(self._stop)
            self.publisher.log("INFO", f"serving {self.robot_id} ({self._rob.robot}); commands on "
                                       f"{rec.topic(self._rid, 'cmd/*')}")
            self.ready.set()
            if self.notifier is not None:
                self.notifier.ready(self._status_text())
            if self._on_ready is not None:
                self._on_ready(self)
            while not self._stop.is_set():
                self._main_step()
        finally:
            self.shutdown()
        return 0

    def _backoff(self) -> Backoff:
        o = self.options
        return Backoff(o.reconnect_initial_s, max(o.reconnect_max_s, o.reconnect_initial_s))

    def _connect_with_backoff(self) -> bool:
        backoff = self._backoff()
        while not self._stop.is_set():
            try:
                self.robot = self._open_robot()
                return True
            except UnavailableError as exc:
                delay = backoff.next()
                log.warning("robot not available (%s); retrying in %.1f s", exc, delay)
                if self.notifier is not None:
                    self.notifier.status(f"waiting for the robot: {exc}")
            if self._stop.wait(delay):
                return False
        return False

    def shutdown(self) -> None:
        """No more commands; end a run; stop, ENABLE 0, CLOSE; finish the MCAP; close Zenoh."""
        self._stop.set()
        self.lifecycle.stop()
        if self.notifier is not None:
            self.notifier.stopping()
        for ent in self._entities:
            try:
                ent.undeclare()
            except Exception:
                pass
        self._entities.clear()
        for ext in self.extensions:
            try:
                ext.close()
            except Exception as exc:
                log.warning("closing %s: %s", type(ext).__name__, exc)
        self.watchdog.join(1.0)
        robot, self.robot = self.robot, None
        if robot is not None:
            try:
                robot.close()
            except Exception as exc:
                log.warning("closing the robot: %s", exc)
        if self.bus is not None:
            self.publisher.log("INFO", "serve stopped: robot stopped, motors disabled, link closed")
            self.bus.close()
        session, self.session = self.session, None
        if session is not None:
            try:
                session.close()
            except Exception as exc:
                log.warning("closing the zenoh session: %s", exc)

    # ---- start-up, once connected ------------------------------------------------------------

    def _start(self) -> None:
        """Each step in order; one that raises ends serve before it serves (shutdown cleans up)."""
        for step in (self._identify, self._open_session, self._serve_on_zenoh, self._open_log,
                     self._add_sinks):
            step()
        self._publish_info()
        self.publisher.map()

    def _identify(self) -> None:
        """The robot id, the limits commands are held to, the bus."""
        if self.robot_id is None:
            self.robot_id = self._info.robot_id
        self.dispatcher.robot_id = self.robot_id
        self.dispatcher.limits = robot_limits(self._rob.limits, self.options)
        self.publisher.bus = TelemetryBus(self._rid)
        self.publisher.world = world_telemetry(self._rid, self._rob)

    def _open_session(self) -> None:
        if self._open_zenoh is not None:
            self.session = self._open_zenoh()

    def _serve_on_zenoh(self) -> None:
        """Publish on the session (the driver's liveliness token with it) and take commands."""
        if self.session is None:
            log.warning("no Zenoh session: state is not published and no commands can arrive")
            return
        from ..telemetry.zenoh_sink import ZenohSink

        self._bus.add_sink(ZenohSink(None, self._rid, "driver", session=self.session))
        base = rec.topic(self._rid, "cmd/**")
        self._entities.append(self.session.declare_subscriber(base, self._on_sample))
        self._entities.append(self.session.declare_queryable(base, self._on_query))

    def _open_log(self) -> None:
        if self.log_path is None:
            return
        from ..telemetry.mcap_log import McapLogger

        self.publisher.mcap = McapLogger(self.log_path,
                                         metadata=log_metadata(self._info, self._rid, self._service_params()))
        self._bus.add_sink(self.publisher.mcap)

    def _add_sinks(self) -> None:
        """The extra sinks, the extensions (their sinks), then the 3D scene on top of them all."""
        for sink in self.extra_sinks:
            self._bus.add_sink(sink)
        for factory in self._extension_factories:
            ext = factory(self)
            if ext is not None:
                self.extensions.append(ext)
        from ..telemetry.viz import attach_viz

        self.viz = attach_viz(self._bus)

    def _service_params(self) -> dict[str, float]:
        """The service's own parameters, in state/info and the log's metadata."""
        limits = self.limits
        vel, rot = limits.wire if limits is not None else (0.0, 0.0)
        return {"cmd_timeout_s": self.options.cmd_timeout_s, "max_vel_mm_s": vel, "max_rotvel_deg_s": rot}

    def _publish_info(self) -> None:
        self.publisher.info(self._info, self._rid, self._service_params())

    # ---- the main thread ---------------------------------------------------------------------

    def _main_step(self) -> None:
        request = self.lifecycle.take()
        if request is not None:
            self.lifecycle.execute(request, self._rob, self._bus, self.viz)
            return
        now = time.monotonic()
        try:
            st = self._rob.next_state(timeout=STATE_WAIT_S)
        except LinkError as exc:
            self._no_state(exc, now)
            return
        if self._lost_logged:
            self._lost_logged = False
            self.publisher.log("INFO", "link to the robot is back "
                                       f"(reconnects: {self._rob.health.reconnects})")
        prot = self._rob.protection
        self.publisher.state(st, self._rob.health, self.counters.as_counters(), prot.as_dict())
        self._protection_log(prot)
        self._housekeeping(time.monotonic())

    def _protection_log(self, prot: ProtectStatus) -> None:
        """A `log` line when the protective layer's limit changed (at most one a second per kind)."""
        if prot.changes == self._protect_changes:
            return
        self._protect_changes = prot.changes
        what = {"slow": ("INFO", "speed limited"), "stop": ("WARNING", "stopped"),
                "bumper": ("WARNING", "bumper")}.get(prot.limit)
        if what is not None:
            self.publisher.log(what[0], f"{what[1]}: {prot.cause}", key=f"protect:{prot.limit}")

    def _no_state(self, exc: LinkError, now: float) -> None:
        with self._lock:
            self.watchdog.disarm()  # a stream from before the loss must not resume by itself
        if not self._lost_logged and not self._stop.is_set():
            self._lost_logged = True
            self.publisher.log("WARNING", f"no state from the robot: {exc}; reconnecting")
        if self._rob.health.state == "closed" and not self._stop.is_set():
            self._reopen()
        self.publisher.link(self._rob.health, self.counters.as_counters(), now)
        self._housekeeping(now)

    def _reopen(self) -> None:
        """The driver gave up on its link: a fresh Robot, with backoff (the service keeps serving)."""
        old = self.robot
        try:
            if old is not None:
                old.close()
        except Exception:
            pass
        backoff = self._backoff()
        while not self._stop.is_set():
            try:
                robot = self._open_robot()
            except UnavailableError as exc:
                log.info("reconnect failed: %s", exc)
                if self._stop.wait(backoff.next()):
                    return
                self._housekeeping(time.monotonic())
                continue
            with self._lock:
                self.robot = robot
            self._publish_info()
            return

    def _housekeeping(self, now: float) -> None:
        if self.notifier is not None:
            self.notifier.watchdog(now)
            if now - self._last_status >= self.options.status_interval_s:
                self._last_status = now
                self.notifier.status(self._status_text())

    def _status_text(self) -> str:
        h = self._rob.health if self.robot is not None else None
        st = self._rob.latest if self.robot is not None else None
        c = self.counters
        parts = [f"{h.state if h else 'closed'} {self.robot_id}"]
        if h is not None:
            parts.append(f"{h.sip_rate_hz:.1f} Hz")
        if st is not None:
            parts.append(f"batt {st.battery_v:.1f} V")
        parts.append(f"cmds {c.accepted} ok, {c.rejected + c.malformed} refused")
        if self.lifecycle.running:
            parts.append("trajectory run active")
        return ", ".join(parts)

    def _watchdog_stopped(self) -> None:
        self.counters.watchdog_stops += 1
        self.publisher.log("WARNING", f"cmd/vel stream silent for {self.options.cmd_timeout_s:g} s: "
                                      "robot stopped", key="watchdog")

    # ---- commands ----------------------------------------------------------------------------

    def _on_sample(self, sample: Any) -> None:
        self.handle(str(sample.key_expr), sample.payload.to_bytes())

    def _on_query(self, query: Any) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        ack = self.handle(str(query.key_expr), payload)
        try:
            if ack.ok:
                query.reply(query.key_expr, ack.to_json())
            else:
                query.reply_err(ack.to_json())
        except Exception as exc:  # the querier may be gone; never kill the zenoh thread
            log.debug("reply to %s failed: %s", query.key_expr, exc)

    def command_name(self, key: str) -> str:
        prefix = rec.topic(self.robot_id or "", "cmd/")
        return key[len(prefix):] if key.startswith(prefix) else key

    def handle(self, key: str, payload: bytes) -> Ack:
        """Validate and execute one command received on `key`; count it; log and audit refusals."""
        return self.dispatcher.handle(self.command_name(key), payload)

    def reject(self, name: str, kind: str, reason: str, payload: bytes = b"") -> Ack:
        """Count, log and audit a `name` command refused before it could be parsed (e.g. a ROS 2
        sample that is not valid CDR); `kind` is "malformed" or "rejected"."""
        return self.dispatcher.reject(name, kind, reason, payload)
