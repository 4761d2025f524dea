"""cmd/run: a trajectory run on the service's own, already connected Robot, from acceptance to its end.

`RunLifecycle` holds the one run there may be: accepted in a command callback (`accept`),
executed on the service's main thread (`take` + `execute`), cancelled by cmd/cancel, cmd/stop,
cmd/estop, cmd/enable false or the service stopping (`cancel`), and ended in one place
(`_end`), which decides what the motors do once it is over. What a cmd/run turns into is
`prepare_run` (checked before the command is accepted) and `run_trajectory` (the run itself,
through `patrolbot.app.runner.run_tracking`).
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any

from ..driver.robot import Robot
from ..errors import Cancelled, LinkError, PatrolbotError
from ..telemetry.bus import TelemetryBus
from .commands import CommandRejected, Limits, Run, motion_hint
from .watchdog import VelWatchdog

if TYPE_CHECKING:  # the controller is imported when a run is prepared, not with the service
    from controller.laws.base import ControlOutput

    from ..app.plan import RunPlan
    from ..driver.state import RobotState
    from ..params import RobotParams
    from ..telemetry.records import Record

log = logging.getLogger("patrolbot.serve")


class _Forward:
    """A sink handing the run's records to the service's bus; the run closing it closes nothing."""

    def __init__(self, bus: TelemetryBus) -> None:
        self.bus = bus

    def write(self, record: Record) -> None:
        self.bus.write(record)

    def close(self) -> None:
        pass


def prepare_run(cmd: Run, limits: Limits, params: RobotParams) -> RunPlan:
    """The plan of cmd/run, checked before it is accepted: the controller exists and the trajectory
    loads within the service's limits (the robot's, tightened by --max-vel/--max-rotvel).
    Runs on the service's own robot. -> RunPlan; CommandRejected otherwise."""
    from ..app.plan import RunRequest, build_plan
    from ..errors import ConfigError, UsageError

    ex, ey, deg = cmd.initial_error
    request = RunRequest(trajectory=cmd.trajectory, controller=cmd.controller,
                         initial_error=(ex, ey, math.radians(deg)), settle_s=cmd.settle_s,
                         robot_params=params, on_obstacle=cmd.on_obstacle,
                         speed_limits=(limits.max_vel_m_s, limits.max_rotvel_rad_s))
    try:
        return build_plan(request)
    except (ConfigError, UsageError) as exc:
        raise CommandRejected("rejected", f"cmd/run: {exc}") from None


def run_trajectory(robot: Robot, bus: TelemetryBus | None, plan: RunPlan, cancel: threading.Event,
                   viz: Any = None) -> dict[str, Any]:
    """Run `plan` on `robot` until it ends or `cancel` is set; the result dict (run --json shape).

    `viz` is the service's VizTracker (on `bus`): it draws the run's reference path and progress."""
    from ..app.runner import run_tracking

    def on_cycle(k: int, state: RobotState, out: ControlOutput) -> None:  # noqa: ARG001
        if cancel.is_set():
            raise Cancelled("cmd/cancel")  # the loop stops safely and reports the run as cancelled

    result = run_tracking(plan, robot=robot, sinks=lambda rid: [_Forward(bus)] if bus is not None else [],
                          on_cycle=on_cycle, viz=viz if viz is not None else False)
    return result.as_dict()


@dataclass(frozen=True)
class AcceptedRun:
    """An accepted cmd/run, waiting for the main thread: the command and its checked plan."""

    command: Run
    plan: RunPlan


class RunEnd(StrEnum):
    """How a run ended, as far as the motors are concerned."""

    COMPLETED = "completed"  # the reference and the settle time ran out
    CANCELLED = "cancelled"  # cmd/cancel, cmd/stop, cmd/estop, cmd/enable false, the service stopping
    ABORTED = "aborted"  # the run stopped itself: stale state, lost link, stall, refused motion, error
    FAILED = "failed"  # the run raised (a bug, or an interrupt): no result


def run_end(result: dict[str, Any]) -> RunEnd:
    """The RunEnd of a run's result dict (`run --json` shape)."""
    if not result.get("aborted"):
        return RunEnd.COMPLETED
    return RunEnd.CANCELLED if result.get("abort") == "cancelled" else RunEnd.ABORTED


class RunLifecycle:
    """The service's trajectory run, one at a time. `accept` and `cancel` are called with `lock`
    held (the command dispatcher holds it); `take` and `execute` take it themselves."""

    def __init__(self, lock: threading.RLock, watchdog: VelWatchdog,
                 log_fn: Callable[[str, str], None], *, enabled: bool = True) -> None:
        """`log_fn(level, message)` is the service's log; `enabled=False` refuses every cmd/run."""
        self.enabled = enabled
        self.results: list[dict[str, Any]] = []  # of the runs that have ended, oldest first
        self._lock = lock
        self._watchdog = watchdog
        self._log = log_fn
        self._request: AcceptedRun | None = None
        self._running = False
        self._cancel = threading.Event()

    @property
    def active(self) -> bool:
        """A run is waiting for the main thread or running."""
        return self._running or self._request is not None

    @property
    def running(self) -> bool:
        return self._running

    def accept(self, cmd: Run, robot: Robot, limits: Limits) -> None:
        """Check cmd/run (CommandRejected when it must not start), stop the robot, queue the run."""
        if not self.enabled:
            raise CommandRejected("rejected", "cmd/run: trajectory runs are turned off in this service")
        if self.active:
            raise CommandRejected("rejected", "cmd/run: a trajectory run is already active")
        st = robot.latest
        if st is not None and (st.estop_pressed or not st.motors_enabled):
            raise CommandRejected("rejected", f"cmd/run: {motion_hint(robot)}")
        assert robot.params is not None, "a connected robot has its parameters"
        plan = prepare_run(cmd, limits, robot.params)
        robot.stop()  # the run starts from rest, not from a streamed velocity
        self._watchdog.disarm()
        self._cancel.clear()
        self._request = AcceptedRun(cmd, plan)

    def cancel(self, why: str) -> None:
        """End the run waiting or running (logged with `why`); nothing when there is none."""
        if self.active:
            self._request = None
            self._cancel.set()
            self._log("INFO", f"trajectory run cancelled ({why})")

    def stop(self) -> None:
        """The service is stopping: a run running ends at its next cycle, none starts."""
        self._cancel.set()

    def take(self) -> AcceptedRun | None:
        """The run accepted since the last look, if any (the main thread then executes it)."""
        with self._lock:
            request, self._request = self._request, None
            return request

    def execute(self, request: AcceptedRun, robot: Robot, bus: TelemetryBus | None, viz: Any) -> None:
        """Run `request` on `robot` to its end; its result goes to `results` and the log."""
        cmd = request.command
        with self._lock:
            if self._cancel.is_set():
                return
            self._running = True
        self._log("INFO", f"trajectory run: {cmd.trajectory} with {cmd.controller}, initial error "
                          f"{list(cmd.initial_error)}")
        result: dict[str, Any]
        end = RunEnd.FAILED  # until the run returns (an interrupt raising through here, too)
        try:
            result = run_trajectory(robot, bus, request.plan, self._cancel, viz=viz)
            end = run_end(result)
        except PatrolbotError as exc:
            result = {"aborted": True, "reason": str(exc)}
        except Exception as exc:  # a bug in a run must not end the service
            log.exception("trajectory run failed")
            result = {"aborted": True, "reason": f"{type(exc).__name__}: {exc}"}
        finally:
            with self._lock:
                self._running = False
                self._watchdog.disarm()
            self._end(robot, end)
        result.setdefault("trajectory", cmd.trajectory)
        result.setdefault("controller", cmd.controller)
        self.results.append(result)
        # a run that completed, or that its user ended (cmd/cancel, stop, estop, enable false), ended
        # as asked: INFO; one that stopped itself (stale state, lost link, e-stop button...): WARNING
        level = "WARNING" if end in (RunEnd.ABORTED, RunEnd.FAILED) else "INFO"
        self._log(level, f"trajectory run finished: {_run_summary(result)}")

    def _end(self, robot: Robot, end: RunEnd) -> None:
        """What the motors do once a run is over, by how it ended: the one place that decides it.

        Every end stops the robot (once more after the loop's safe stop, so that no velocity of the
        run stays held). A completed run leaves the motors as it found them, enabled, so that the
        next cmd/run of a patrol starts without cmd/enable (as an ARIA client's do); a cancelled,
        aborted or failed one disables them (ENABLE 0), as the loop's safe stop did already unless
        the link was gone."""
        try:
            robot.stop()
            if end is not RunEnd.COMPLETED:
                robot.enable(False)
        except LinkError:
            pass


def _run_summary(result: dict[str, Any]) -> str:
    m = result.get("metrics") or {}
    parts = [f"{result.get('trajectory')} / {result.get('controller')}"]
    if result.get("aborted"):
        parts.append(f"aborted: {result.get('reason')}")
    for k in ("max_xe_m", "max_ye_m", "max_theta_e_deg"):
        if isinstance(m.get(k), int | float):
            parts.append(f"{k} {m[k]:.3f}")
    return ", ".join(parts)
