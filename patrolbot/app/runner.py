"""`run_tracking(plan)`: one tracking run end to end (connect, telemetry, loop, metrics, close).

Used by `patrolbot run`, `patrolbot demo`, the service's cmd/run, the sweep, the tests and the
benchmarks; the plan (patrolbot/app/plan.py) says what to run, the keywords what to tell.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from controller.gains import gains_as_dict
from controller.laws import Law, LawParams, make_law
from controller.laws.base import ControlOutput

from ..driver.robot import Robot
from ..errors import UsageError
from ..params import RobotParams
from ..telemetry import records as rec
from ..telemetry.adapters import config_dict, versions
from ..telemetry.bus import Sink, TelemetryBus
from ..telemetry.mcap_log import McapLogger
from . import simlink
from .loop import RunResult, TrackingLoop
from .plan import RunPlan, at_connect

if TYPE_CHECKING:
    from ..driver.state import RobotState

log = logging.getLogger("patrolbot.app.runner")

SUMMARY_STREAM = "control/summary"  # the final result, also stored as MCAP metadata "result"


def run_tracking(
    plan: RunPlan,
    *,
    robot: Robot | None = None,
    sinks: Callable[[str], list[Sink | None]] | None = None,
    on_cycle: Callable[[int, RobotState, ControlOutput], None] | None = None,
    on_connected: Callable[[Robot], None] | None = None,
    on_ready: Callable[[Robot], None] | None = None,
    viz: Any = True,
) -> RunResult:
    """Run `plan` (see patrolbot.app.plan); returns the RunResult (`.as_dict()` = run --json).

    robot: None = open `plan.address` with `plan.options` here and close it at the end; or a
        `Robot` (connected here if needed, left open) to run on instead.
    sinks(robot_id) -> [sink, ...]: extra telemetry sinks (e.g. a ZenohSink), closed here.
    on_cycle(k, state, out): called each cycle after the command; on_connected(robot) once, right
        after the connection; on_ready(robot) once everything is set up (law, sinks, the run's
        info record), just before the first cycle: a fleet's common start, so that no robot's
        set-up falls in another's run.
    viz: True = the 3D scene records (telemetry.viz) go into the telemetry with the rest; False =
        none; a VizTracker = tell that one (already on the caller's bus) about this run.
    The plan was checked when it was built; opening the log or the robot may still raise
    UnavailableError/IOFailure before the run starts. Once it has started, every failure ends as
    `aborted=True` with a `reason` (robot stopped and disabled). A plan's MCAP log holds its
    metadata (identity, params, CONFIG, versions, trajectory, gains, result) and the YAML files
    used as attachments, and is finished even on SIGINT/SIGTERM.
    """
    owns = robot is None
    if robot is not None:
        rob = robot
    elif plan.address is None:
        raise UsageError("this run plan names no robot: give run_tracking a Robot to run on")
    else:
        simlink.register()
        rob = Robot(plan.address, plan.options)
    ref, cfg = plan.reference, plan.loop
    logger = None
    bus = None
    result: RunResult | None = None
    t_start = time.monotonic()
    try:
        if plan.log_path is not None:
            logger = McapLogger(plan.log_path, attachments=[f for f in plan.files if f.is_file()])
        if owns or not rob.connected:
            rob.connect()
        if on_connected is not None:
            on_connected(rob)
        info = rob.info
        assert info is not None  # connected
        params = rob.params or plan.params
        assert params is not None  # a connected robot has its parameter set
        # before the first command: the trajectory within this robot's limits (ConfigError naming its
        # model: nothing has moved), and the loop's predictor default from its file
        cfg = at_connect(plan, params, info.config)
        # built once, here: the connected robot's constants, its current speed limits and ramps from CONFIG
        law = make_law(plan.controller, plan.gains, LawParams.from_robot(params, info.config), ts=ref.ts)
        if logger is not None:
            _write_metadata(logger, rob, params, plan, law)
        sink_list: list[Sink] = [logger] if logger is not None else []
        if sinks is not None:
            sink_list += [s for s in sinks(info.robot_id) if s is not None]
        if sink_list:
            bus = TelemetryBus(info.robot_id, sink_list)
        loop = TrackingLoop(rob, law, ref, cfg, bus, on_cycle=on_cycle, controller_name=plan.controller,
                            world=_world_telemetry(bus, rob, params, plan),
                            on_ready=None if on_ready is None else (lambda: on_ready(rob)))
        tracker = _viz_tracker(bus, viz)
        if tracker is not None:
            tracker.begin_run(lambda: loop.reference, plan.controller, cfg.settle_s)
        result = loop.run()
        if tracker is not None:
            tracker.end_run(result.as_dict())
        result.wall_s = time.monotonic() - t_start
        if logger is not None:
            result.log = str(logger.path)
        if bus is not None:
            _publish_summary(bus, result)
        if logger is not None:
            logger.add_metadata("result", result.as_dict())
        return result
    finally:
        if owns:
            rob.close()
        if bus is not None:
            bus.close()
        elif logger is not None:
            logger.close()


def _world_telemetry(bus: TelemetryBus | None, rob: Robot, params: RobotParams, plan: RunPlan) -> Any:
    """The run's sonar, bumper and map records (telemetry.mapview): the map is the plan's (on sim://
    the emulator's); the map pose the emulator's ground truth when it runs in a map (in_map), or
    the plan's map_pose, where a real robot was put (--map-pose), for its first state."""
    if bus is None:
        return None
    from ..telemetry.mapview import MapLocator, WorldTelemetry

    worldmap = plan.world_map if plan.world_map is not None else simlink.emulator_map(rob)
    return WorldTelemetry(bus.robot_id, params, worldmap, MapLocator(truth=True, start=plan.map_pose))


def _viz_tracker(bus: TelemetryBus | None, viz: Any) -> Any:
    """The VizTracker that draws this run's scene (None without telemetry or with viz=False)."""
    if bus is None or viz is False or viz is None:
        return None
    if viz is True:
        from ..telemetry.viz import attach_viz

        return attach_viz(bus)
    return viz


def _write_metadata(logger: McapLogger, rob: Robot, params: RobotParams, plan: RunPlan, law: Law) -> None:
    ref, cfg, traj_src = plan.reference, plan.loop, plan.trajectory_source
    info = rob.info
    assert info is not None
    logger.add_metadata("identity", {
        "robot": info.robot, "robot_id": info.robot_id, "name": info.name, "robot_class": info.robot_class,
        "subclass": info.subclass, "serial": info.serial, "lockstep": info.lockstep, "baud": info.baud,
        "ticks_mm": info.ticks_mm})
    logger.add_metadata("params", dataclasses.asdict(params))
    logger.add_metadata("config", config_dict(info.config) or {})
    logger.add_metadata("versions", versions())
    logger.add_metadata("trajectory", {
        "name": ref.name, "label": ref.label, "kind": ref.kind, "source": str(traj_src or ""),
        "duration_s": ref.duration, "length_m": ref.length, "ts": ref.ts,
        "limits": dataclasses.asdict(ref.limits)})
    logger.add_metadata("controller", {"name": plan.controller, "law": type(law).__name__})
    logger.add_metadata("gains", gains_as_dict(law.g))
    ie = cfg.initial_error
    logger.add_metadata("run", {
        "pose_source": cfg.pose_source, "command": cfg.command, "settle_s": cfg.settle_s,
        "initial_error": {"xe_m": ie[0], "ye_m": ie[1], "theta_e_deg": math.degrees(ie[2])},
        "anchor": cfg.anchor, "realtime": not info.lockstep, "realtime_requested": plan.realtime,
        "stale_s": cfg.stale_s})


def _publish_summary(bus: TelemetryBus, result: RunResult) -> None:
    bus.publish(SUMMARY_STREAM, rec.run_summary(time.time_ns(), result.as_dict()))
