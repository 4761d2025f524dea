"""A run plan: everything one tracking run needs, read and checked once, before a robot is opened.

    plan = plan_run("sim://case-b", "fig5", initial_error=(0.3, 0.3, 0.0))   # a Python call
    plan = build_plan(RunRequest(robot="tcp://127.0.0.1:8101", trajectory="circle"))
    result = run_tracking(plan)

`RunRequest` is what was asked (names, paths, numbers: what `patrolbot run`'s flags, a serve
`cmd/run` payload or a caller give); `build_plan(request)` is the one place that turns it into a
`RunPlan`: the robot string parsed, the robot parameters, trajectory, gains and scenario loaded,
the loop's and the driver's settings built and checked (ConfigError / UsageError, nothing opened).
The dry run, the real run, `patrolbot demo`, the sweep, the benchmarks and the service's cmd/run
all run a plan; nothing after it re-reads a file or re-parses the robot string.

Which robot the trajectory is checked against, before anything is opened: the parameter set the
request names (`--robot-params`, the service's connected robot); else on sim:// the emulated model
(`?model=`, else the scenario's `robot_model`, else the PatrolBot), which is the file the driver
will pick by subclass. A real robot's model is not known until it reports its subclass, and a
guess would both refuse what a faster robot can do and pass what a slower one cannot: the plan
then checks the trajectory against its own limits only (`RunPlan.params` None). In every case
`at_connect` checks it again against the connected robot's parameters and CONFIG before the first
command, so a trajectory beyond the robot is refused with its model's limits and nothing moves.

To add a setting: a field on `RunRequest` (with its default), its check and resolved value in
`build_plan`, a field on `RunPlan`, and the line in each front end that fills it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from controller.gains import LAW_GAINS, Gains
from controller.laws import LAW_NAMES, law_gains
from controller.trajectory import Reference, RobotLimits, check_fits, load_trajectory
from sim_server.scenario import Scenario, load_scenario, with_start
from sim_server.world import scenario_map, start_pose

from ..driver.options import RobotOptions
from ..errors import ConfigError, UsageError
from ..params import DEFAULT_MODEL, RobotParams, load_robot_params
from ..paths import resolve_config
from ..transport import RobotAddress, parse_robot
from ..world import WorldMap, load_map
from . import simlink
from .loop import LoopConfig
from .obstacle import parse_on_obstacle
from .preflight import Bounds, check_path, check_reference

# The request fields only an in-process emulator (sim://) can honour, and the flag that sets each:
# the one place that says so, for the command line and the Python call alike.
SIM_ONLY: dict[str, str] = {"scenario": "--scenario", "sim_overrides": "--set", "start": "--start"}
DEFAULT_PARAMS = DEFAULT_MODEL  # the emulated model on sim:// when neither ?model= nor the scenario names one


@dataclass(frozen=True)
class RunRequest:
    """What a tracking run is asked to do, as given (nothing read or checked yet); see build_plan.

    Units are SI: initial_error is (xe m, ye m, theta_e RADIANS) in the desired frame, times are
    seconds, speed_limits (v m/s, w rad/s)."""

    robot: str | None = None  # a robot string; None: the run goes on a Robot given to run_tracking
    trajectory: str | os.PathLike[str] | Reference = "fig5"  # a name, a YAML path, or a Reference
    controller: str = "smc"  # smc | smc-paper | smc-paper-surface | kanayama
    gains: str | Path | Gains | None = None  # None: the law's file under configs/controllers/
    initial_error: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pose_source: str = "sip"  # sip | encoder
    command: str = "vel"  # vel (VEL + RVEL) | vel2 (wheel speeds from (30))
    settle_s: float = 5.0  # tracked after the reference ends (at rest there)
    anchor: bool = True  # False: the reference as it is, in the odometry frame
    realtime: bool | None = None  # None: lockstep on sim://, real time elsewhere; False: ask for lockstep
    predict: str | float | None = None  # "off", "auto" or a delay in s; None: the law's default
    scenario: str | None = None  # sim:// only: the emulator scenario (the same as sim://SCENARIO)
    sim_overrides: Sequence[str] = ()  # sim:// only: `--set`-style a.b=v scenario overrides
    robot_params: str | Path | RobotParams | None = None  # None: from the robot's subclass
    robot_id: str | None = None
    baud: int | None = None
    connect_timeout_s: float = 10.0
    link_timeout_s: float = 0.5
    stale_s: float = 0.3  # abort (or pause, with resume_s) when no SIP comes for that long
    late_s: float = 0.02
    resume_s: float = 0.0  # > 0: after a stale state / link loss, reconnect and resume within that long
    log_path: str | os.PathLike[str] | None = None  # an MCAP log of the run
    attachments: Sequence[str | os.PathLike[str]] = ()  # more files to attach to the log
    bounds: Bounds | None = None  # plausibility bounds of the trajectory (None: not checked)
    speed_limits: tuple[float, float] | None = None  # tighter than the robot's, for the trajectory
    # the map the robot is in: a name under configs/maps/ or a .map path; on sim:// the emulator
    # runs in it (instead of the scenario's world.map); None: the scenario's map, or none
    map: str | os.PathLike[str] | None = None
    start: tuple[float, float, float] | None = None  # sim:// only: x m, y m, heading RADIANS in the map
    protect: bool | None = None  # the protective layer: None = the robot file's (on); False = off
    clearance_m: float | None = None  # the layer's stop distance; None = the robot file's (0.25 m)
    on_obstacle: str = "abort"  # an obstacle in the way: "abort" the run, or "wait:S" seconds for it
    # where a real robot stands in `map` (x m, y m, heading RADIANS): with it, the planned path is
    # checked against the map before anything moves (on sim:// the emulator's start is known)
    map_pose: tuple[float, float, float] | None = None


@dataclass(frozen=True, eq=False)
class RunPlan:
    """One tracking run, resolved and checked: what `run_tracking(plan)` executes.

    address and options say how the robot is opened (unused when run_tracking is given a Robot);
    params is the parameter set the plan was checked against: the one the request named (handed to
    the driver), the emulated model's on sim:// (the driver picks the same file by subclass), or
    None for a robot whose model is learnt at connect (`at_connect`)."""

    address: RobotAddress | None  # parsed once (sim://SCENARIO when a scenario was asked for)
    options: RobotOptions  # the driver's settings: lockstep, reconnect, timeouts, the loaded scenario
    scenario: Scenario | None  # sim:// only: loaded once, overrides applied, handed to the emulator
    world_map: WorldMap | None  # the map (RunRequest.map, or on sim:// the scenario's), loaded once
    params: RobotParams | None
    reference: Reference
    trajectory_source: Path | None  # the file it came from (None: given as a Reference)
    controller: str
    gains: Gains  # loaded and checked; the law is built from them once the robot is connected
    loop: LoopConfig  # settle, initial error, pose source, command mode, anchor, stale, resume, predictor
    realtime: bool | None  # as asked (see RunRequest.realtime)
    predict: str | float | None  # as asked (None: the law's default, from the robot's file)
    speed_limits: tuple[float, float] | None  # as asked (v m/s, w rad/s), tighter than the robot's
    bounds: Bounds | None
    log_path: Path | None
    files: tuple[Path, ...]  # the configuration files the run reads (the log's attachments)
    # where a real robot stood in `map` at the start (RunRequest.map_pose, checked): the run's map -> odom
    map_pose: tuple[float, float, float] | None = None

    @property
    def is_sim(self) -> bool:
        """The robot is an in-process emulator (sim://)."""
        return self.address is not None and self.address.scheme == simlink.SIM_SCHEME.name

    @property
    def lockstep(self) -> bool:
        """Lockstep is asked for (granted only by an emulator that allows it)."""
        return self.is_sim if self.realtime is None else not self.realtime


def plan_run(robot: str | None = None, trajectory: str | os.PathLike[str] | Reference = "fig5",
             **fields: Any) -> RunPlan:
    """`build_plan(RunRequest(robot, trajectory, **fields))`: the plan of a Python call."""
    return build_plan(RunRequest(robot, trajectory, **fields))


def build_plan(req: RunRequest) -> RunPlan:
    """Check `req` and read what it names, once: ConfigError / UsageError before anything opens."""
    if req.controller not in LAW_NAMES:
        raise ConfigError(f"unknown controller {req.controller!r}: known are {', '.join(LAW_NAMES)}")
    address = _address(req)
    files: list[Path] = []
    is_sim = address is not None and address.scheme == simlink.SIM_SCHEME.name
    scenario, emulated = _sim_scenario(req, address) if address is not None and is_sim else (None, None)
    if isinstance(req.robot_params, RobotParams):
        params: RobotParams | None = req.robot_params
    elif req.robot_params:
        params = load_robot_params(req.robot_params)
    else:
        params = emulated  # None: a robot's own model, learnt at connect
    ie = (float(req.initial_error[0]), float(req.initial_error[1]), float(req.initial_error[2]))
    mode, prior = predict_mode(req.controller, req.predict, params)
    loop = LoopConfig(settle_s=req.settle_s, initial_error=ie, pose_source=req.pose_source,
                      command=req.command, anchor=req.anchor, stale_s=req.stale_s, late_s=req.late_s,
                      resume_s=req.resume_s, predict=mode, predict_prior_s=prior,
                      end_hold=req.controller == "smc",  # the paper's variants and Kanayama: as printed
                      obstacle_wait_s=parse_on_obstacle(req.on_obstacle))
    loop.check()
    limits = _limits(params, req.speed_limits)
    if isinstance(req.trajectory, Reference):
        ref, source = req.trajectory, None
        if limits is not None:
            check_fits(ref, limits, ref.name)
    else:
        ref = load_trajectory(req.trajectory, robot_limits=limits, robot_check=limits is not None)
        source = resolve_config("trajectories", req.trajectory)
        files.append(source)
    if req.bounds is not None:
        check_reference(ref, str(source or ref.name), req.bounds)
    gains = law_gains(req.controller, req.gains, ref.ts)
    if req.gains is None or isinstance(req.gains, str | os.PathLike):
        files.append(resolve_config("controllers", req.gains or LAW_GAINS[req.controller][1]))
    transport_options: dict[str, object] = {}
    world_map, map_file = _world_map(req.map)
    if scenario is not None:
        if scenario.source:
            files.append(Path(scenario.source))
        if req.start is not None:
            scenario = with_start(scenario, _start_deg(req.start))
        if world_map is None:
            map_file = scenario.map_path()
            world_map = scenario_map(scenario)
        else:  # the map asked for replaces the scenario's (so the plan's scenario says which it is)
            scenario = replace(scenario, world=replace(scenario.world, map=str(map_file)))
        transport_options["scenario"] = scenario
        if world_map is not None:
            transport_options["world_map"] = world_map
    if map_file is not None:
        files.append(map_file)
    if params is not None and not isinstance(req.robot_params, RobotParams) and params.sources.get("file"):
        files.append(Path(params.sources["file"]))
    map_pose = _map_pose_of(req, scenario, world_map)
    if map_pose is not None and world_map is not None:
        # on sim:// the body the emulator moves; else the robot's, when the plan knows its model
        # (a model learnt at connect is checked then, `at_connect`)
        body = emulated if emulated is not None else params
        if body is not None:
            _check_path(ref, loop, world_map, map_pose, body, req.protect, req.clearance_m,
                        str(source or ref.name))
    files += [Path(a) for a in req.attachments or ()]
    lockstep = is_sim if req.realtime is None else not req.realtime
    options = _robot_options(req, params, lockstep, transport_options)
    return RunPlan(address=address, options=options, scenario=scenario, world_map=world_map,
                   params=params, reference=ref,
                   trajectory_source=source, controller=req.controller, gains=gains, loop=loop,
                   realtime=req.realtime, predict=req.predict, speed_limits=req.speed_limits,
                   bounds=req.bounds, log_path=None if req.log_path is None else Path(req.log_path),
                   files=tuple(dict.fromkeys(files)),
                   map_pose=None if req.map_pose is None else _map_pose(req.map_pose))


def _sim_scenario(req: RunRequest, address: RobotAddress) -> tuple[Scenario, RobotParams]:
    """sim://: the scenario (checked against the emulated model's physical data) and the emulated
    model's parameters: `?model=`, else the scenario's `robot_model`, else the PatrolBot."""
    model = simlink.sim_query(address.raw).get("model")
    emulated = load_robot_params(model) if model else None
    scenario = load_scenario(address.target or "nominal", list(req.sim_overrides or ()) or None,
                             emulated.physical if emulated is not None else None)
    if emulated is None:
        emulated = load_robot_params(scenario.robot_model or DEFAULT_PARAMS)
    return scenario, emulated


def at_connect(plan: RunPlan, params: RobotParams, config: object = None) -> LoopConfig:
    """What a plan takes from the robot it was opened on, before the first command: the reference
    checked against that robot's limits (its parameter set, with its CONFIG's current maxima and
    ramps: ConfigError naming its model), and when the plan did not know the model, the predictor's
    default from the robot's own file and, in a map, the planned path against its body
    (PathBlocked). -> the loop settings to run with."""
    limits = _limits(params, plan.speed_limits, config)
    assert limits is not None
    where = str(plan.trajectory_source or plan.reference.name)
    check_fits(plan.reference, limits, where)
    if plan.params is not None:
        return plan.loop
    if plan.world_map is not None and plan.map_pose is not None:
        _check_path(plan.reference, plan.loop, plan.world_map, plan.map_pose, params, plan.options.protect,
                    plan.options.protect_clearance_m, where)
    mode, prior = predict_mode(plan.controller, plan.predict, params)
    return replace(plan.loop, predict=mode, predict_prior_s=prior)


def predict_mode(controller: str, predict: str | float | None,
                 params: RobotParams | None) -> tuple[str | float, float]:
    """(mode, prior delay s) for the loop: see RunRequest.predict. None: for smc the robot's
    client.control_delay_ms (null, or a model not known yet: auto), off for the other laws."""
    delay_ms = params.client.control_delay_ms if params is not None else None
    prior = 0.0 if delay_ms is None else delay_ms / 1000.0
    if predict is None:
        if controller != "smc":
            return "off", prior
        return ("auto" if delay_ms is None else prior), prior
    if isinstance(predict, str) and predict not in ("off", "auto"):
        raise ConfigError(f"predict {predict!r}: expected off, auto or a delay in seconds")
    return predict, prior


def _address(req: RunRequest) -> RobotAddress | None:
    """The robot string parsed (the one time it is), with the sim://-only fields checked."""
    asked = [name for name in SIM_ONLY if getattr(req, name)]
    address = None
    if req.robot is not None:
        simlink.register()  # sim:// works from a source checkout too, without the installed entry point
        address = parse_robot(str(req.robot), req.baud)
    if address is None or address.scheme != simlink.SIM_SCHEME.name:
        if asked:
            given = "a robot given to the run" if req.robot is None else repr(req.robot)
            raise UsageError(f"{SIM_ONLY[asked[0]]} needs a sim:// robot, not {given}")
        return address
    if req.scenario:
        address = simlink.with_scenario(address, req.scenario)
    return address


def _world_map(name: str | os.PathLike[str] | None) -> tuple[WorldMap | None, Path | None]:
    """The map RunRequest.map names, read once (ConfigError naming the file and line), and its file."""
    if name is None:
        return None, None
    path = resolve_config("maps", name, (".map",))
    return load_map(path), path


def _map_pose_of(req: RunRequest, scenario: Scenario | None,
                 world_map: WorldMap | None) -> tuple[float, float, float] | None:
    """Where the robot stands in the map at the start (x m, y m, heading rad): the emulator's start
    on sim://, RunRequest.map_pose for a real robot; None without a map or a pose."""
    if world_map is None:
        return None
    if req.map_pose is not None and scenario is not None:
        raise UsageError("--map-pose is for a real robot; on sim:// the emulator starts where --start "
                         "(or the map's RobotHome) says")
    if scenario is not None:
        x, y, deg = start_pose(scenario, world_map)
        return x, y, math.radians(deg)
    return None if req.map_pose is None else _map_pose(req.map_pose)


def _check_path(ref: Reference, loop: LoopConfig, world_map: WorldMap, pose: tuple[float, float, float],
                params: RobotParams, protect: bool | None, clearance_m: float | None, where: str) -> None:
    """The planned path, placed at the robot's pose in the map (plus the initial error) and swept by
    its body, must keep the protective clearance from the map (PathBlocked, exit 78); nothing to
    check with the protection off."""
    if not (params.protection.enabled if protect is None else protect):
        return
    clearance = params.protection.clearance_m if clearance_m is None else clearance_m
    check_path(ref, world_map, pose, params.body.polygon_m, clearance, initial_error=loop.initial_error,
               anchor=loop.anchor, where=where)


def _map_pose(pose: tuple[float, float, float]) -> tuple[float, float, float]:
    if len(pose) != 3 or not all(isinstance(v, int | float) and math.isfinite(v) for v in pose):
        raise ConfigError(f"map pose must be three finite numbers (x m, y m, heading rad), got {pose!r}")
    return float(pose[0]), float(pose[1]), float(pose[2])


def _start_deg(start: tuple[float, float, float]) -> tuple[float, float, float]:
    """RunRequest.start (m, m, rad) checked, as a scenario's world.start (m, m, deg)."""
    if len(start) != 3 or not all(isinstance(v, int | float) and math.isfinite(v) for v in start):
        raise ConfigError(f"start must be three finite numbers (x m, y m, heading rad), got {start!r}")
    return float(start[0]), float(start[1]), math.degrees(float(start[2]))


def _limits(params: RobotParams | None, speed_limits: tuple[float, float] | None,
            config: object = None) -> RobotLimits | None:
    """The limits a trajectory must keep: the robot's (with its CONFIG's, when given), tightened by
    speed_limits (v m/s, w rad/s); None when neither is known (a model learnt at connect)."""
    if speed_limits is not None:
        v, w = speed_limits
        if not all(isinstance(x, int | float) and math.isfinite(x) and x > 0 for x in (v, w)):
            raise ConfigError(f"speed limits must be positive numbers (m/s, rad/s), got {speed_limits}")
    if params is None:
        if speed_limits is None:
            return None
        return RobotLimits(v_max=speed_limits[0], w_max=speed_limits[1], a_max=math.inf,
                           alpha_max=math.inf)
    base = RobotLimits.from_params(params, config)
    if speed_limits is None:
        return base
    return replace(base, v_max=min(base.v_max, speed_limits[0]), w_max=min(base.w_max, speed_limits[1]))


def _robot_options(req: RunRequest, params: RobotParams | None, lockstep: bool,
                   transport_options: dict[str, object]) -> RobotOptions:
    """How run_tracking opens the robot (checked now: ConfigError naming the setting)."""
    # Resuming needs the driver to reconnect after a link loss; short backoff steps so a link that
    # comes back is found well inside resume_s.
    reconnect: dict[str, Any] = {}
    if req.resume_s > 0:
        reconnect = {"auto_reconnect": True, "reconnect_initial_s": 0.2,
                     "reconnect_max_s": min(1.0, max(0.2, req.resume_s / 4))}
    # the baud is in the parsed address already (`Robot` takes the address as it is)
    options = RobotOptions(
        params=params if req.robot_params is not None else None,
        pose_source=req.pose_source, lockstep=lockstep, link_timeout_s=req.link_timeout_s,
        connect_timeout_s=req.connect_timeout_s, tcp_connect_timeout_s=min(3.0, req.connect_timeout_s),
        robot_id=req.robot_id, transport_options=transport_options, protect=req.protect,
        protect_clearance_m=req.clearance_m, **reconnect)
    options.check()
    return options


__all__ = ["DEFAULT_PARAMS", "SIM_ONLY", "RunPlan", "RunRequest", "at_connect", "build_plan", "plan_run",
           "predict_mode"]
