"""`sim://[SCENARIO][?model=SUBCLASS]`: an emulator started in-process on 127.0.0.1, reached over a
real TCP socket, or over a pseudo-terminal opened as a serial port when the scenario paces a serial line
(`wire.pace: true`, e.g. sim://serial-9600): the driver then runs the serial handshake (WMS2,
HOSTBAUD to 38400) on a real pyserial port, and the emulator paces the bytes at the line's baud
(in lockstep the line time counts in virtual time; docs/emulator-timing.md).

A transport scheme like any other, registered from here (the application layer) through the
`patrolbot.transports` entry point and `register()`, so the driver never imports the emulator.
The endpoint owns the emulator: started at `Robot.connect()`, kept across reconnects, stopped at
`Robot.close()`. Lockstep and SIMSTAT are on by default.

The emulated robot is the model `?model=` names (a subclass such as p3dx-sh), else the
scenario's `robot_model`, else the PatrolBot. Transport options (`Robot(...,
transport_options={...})`): `scenario` (a loaded `Scenario`, used instead of loading the one the
address names: a run plan loads it once), `overrides` (`--set`-style `a.b=v` scenario keys),
`robot_params` (the emulated robot's parameter file or model, instead of `?model=`), `seed`, `speed`,
`world_map` (a loaded `WorldMap` the robot lives in, instead of the scenario's world.map) and `start`
(x m, y m, heading deg in that map, instead of its RobotHome).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from urllib.parse import parse_qs

from sim_server.scenario import Scenario, load_scenario, with_start
from sim_server.server import EmulatorServer

from ..errors import UnavailableError, UsageError
from ..params import DEFAULT_MODEL, load_robot_params
from ..transport import Endpoint, RobotAddress, TcpTransport, TransportScheme, register_transport
from ..transport.base import Transport
from ..transport.serialport import SerialTransport
from ..world import WorldMap

OPTIONS = ("scenario", "overrides", "robot_params", "seed", "speed", "world_map", "start")
QUERY_KEYS = ("model",)


class SimEndpoint(Endpoint):
    """Owns an in-process `EmulatorServer` (lockstep allowed) and connects to its TCP port."""

    reopen_after_stale_close = True
    lockstep_default = True
    sim_stat_default = True
    sim_truth_default = True  # full-precision truth for the metrics (SIMSTAT has whole degrees)
    in_process = True  # the emulator's thread shares our GIL: no lockstep busy-polling

    def __init__(self, address: RobotAddress, options: Mapping[str, object]) -> None:
        super().__init__(address)
        unknown = sorted(set(options) - set(OPTIONS))
        if unknown:
            raise UsageError(f"robot {address.raw!r}: unknown sim:// option(s) {', '.join(unknown)} "
                             f"(known: {', '.join(OPTIONS)})")
        overrides = options.get("overrides")
        if overrides is not None and not (isinstance(overrides, list | tuple)
                                          and all(isinstance(o, str) for o in overrides)):
            raise UsageError(f"robot {address.raw!r}: sim:// overrides must be a list of KEY=VALUE strings")
        scenario = options.get("scenario")
        if scenario is not None and not isinstance(scenario, Scenario):
            raise UsageError(f"robot {address.raw!r}: the sim:// scenario option must be a loaded Scenario")
        if scenario is not None and overrides:
            raise UsageError(f"robot {address.raw!r}: sim:// overrides go into the scenario given, "
                             "not beside it")
        self.scenario: Scenario | None = scenario
        self.scenario_name = address.target or "nominal"
        self.overrides: list[str] | None = list(overrides) if overrides else None
        model = sim_query(address.raw).get("model")
        if model is not None and options.get("robot_params"):
            raise UsageError(f"robot {address.raw!r}: give the model either as ?model= or as the "
                             f"robot_params option, not both")
        # None: the scenario's robot_model, else the PatrolBot (decided at start, with the scenario)
        self.robot_params: str | None = model or (str(options["robot_params"]) if options.get("robot_params")
                                                  else None)
        world_map = options.get("world_map")
        if world_map is not None and not isinstance(world_map, WorldMap):
            raise UsageError(f"robot {address.raw!r}: the sim:// world_map option must be a loaded WorldMap")
        self.world_map: WorldMap | None = world_map
        self.start_pose = _start(options.get("start"), address)
        self.seed = int(_number(options.get("seed", 0), "seed", address))
        self.speed = _number(options.get("speed", 1.0), "speed", address)
        self.server: EmulatorServer | None = None
        self._host, self._port = "", 0
        self._pty: str | None = None  # the pseudo-terminal of a paced serial line
        self._baud = address.baud

    @property
    def serial(self) -> bool:
        return self._pty is not None

    @property
    def baud(self) -> int:
        return self._baud

    def start(self) -> None:
        """Start the emulator (ConfigError for a bad scenario, UnavailableError if it cannot bind)."""
        self.close()
        params = load_robot_params(self.robot_params) if self.robot_params else None
        scenario = self.scenario or load_scenario(self.scenario_name, self.overrides,
                                                  params.physical if params else None)
        if params is None:
            params = load_robot_params(scenario.robot_model or DEFAULT_MODEL)
        scenario = with_start(scenario, self.start_pose)
        pty = scenario.wire.pace
        server = EmulatorServer(params, scenario, host="127.0.0.1", port=0, robots=1, pty=pty,
                                speed=self.speed, allow_lockstep=True, seed=self.seed,
                                world_map=self.world_map)
        server.start()
        self.server = server
        if pty:
            self._pty = str(server.endpoints[0]["pty"])
            self._baud = scenario.wire.baud
            self.reopen_after_stale_close = False  # a serial line has no connection to end
            self.label = f"{self.address.raw} (pty {self._pty})"
            return
        for ep in server.endpoints:
            if "tcp" in ep:
                host, _, port = str(ep["tcp"]).rpartition(":")
                self._host, self._port = host, int(port)
                self.label = f"{self.address.raw} (tcp://{ep['tcp']})"
                return
        self.close()
        raise UnavailableError("in-process emulator started without a TCP endpoint")

    def open(self, connect_timeout: float) -> Transport:
        if self.server is None:
            raise UnavailableError(f"{self.address.raw}: the emulator is not running")
        if self._pty is not None:
            return SerialTransport(self._pty, self._baud)
        return TcpTransport(self._host, self._port, connect_timeout=connect_timeout)

    def close(self) -> None:
        self._pty = None
        server, self.server = self.server, None
        if server is not None:
            server.stop()


def _start(value: object, address: RobotAddress) -> tuple[float, float, float] | None:
    if value is None:
        return None
    if not (isinstance(value, list | tuple) and len(value) == 3
            and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                    for v in value)):
        raise UsageError(f"robot {address.raw!r}: the sim:// start option must be (x m, y m, heading deg), "
                         f"got {value!r}")
    return float(value[0]), float(value[1]), float(value[2])


def _number(value: object, name: str, address: RobotAddress) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise UsageError(f"robot {address.raw!r}: sim:// option {name} must be a number, got {value!r}")
    return float(value)


def emulator_map(robot: object) -> WorldMap | None:
    """The map of the in-process emulator a `Robot` is connected to (sim:// with --map or a scenario's
    world.map); None for any other robot. Its ground truth is then the robot's pose in that map."""
    endpoint = getattr(robot, "endpoint", None)
    server = getattr(endpoint, "server", None) if isinstance(endpoint, SimEndpoint) else None
    world = getattr(server, "world", None)
    return None if world is None else world.map


def sim_query(robot: str) -> dict[str, str]:
    """The `?key=value` options of a sim:// string (UsageError for an unknown, empty or repeated one)."""
    _, sep, query = robot.split("://", 1)[1].partition("?")
    if not sep:
        return {}
    items = parse_qs(query, keep_blank_values=True)
    for key, values in items.items():
        if key not in QUERY_KEYS:
            raise UsageError(f"robot {robot!r}: unknown sim:// option {key!r} "
                             f"(known: {', '.join(QUERY_KEYS)})")
        if len(values) != 1 or not values[0].strip():
            raise UsageError(f"robot {robot!r}: sim:// option {key} needs one value, e.g. ?{key}=p3dx-sh")
    return {key: values[0].strip() for key, values in items.items()}


def parse_sim(robot: str, baud: int | None = None) -> RobotAddress:  # noqa: ARG001 - no baud on TCP
    """sim://, sim://SCENARIO (a name under configs/sim/ or a path), either with ?model=SUBCLASS."""
    sim_query(robot)  # refuses a bad option now, at parse time
    scenario = robot.split("://", 1)[1].partition("?")[0]
    return RobotAddress("sim", robot, kind="tcp", target=_target(scenario))


def with_scenario(address: RobotAddress, scenario: str) -> RobotAddress:
    """The sim:// address of `scenario` (a name under configs/sim/ or a path): what sim://SCENARIO
    would parse to, for `--scenario NAME` given beside a plain sim://."""
    _, sep, query = address.raw.partition("?")
    return replace(address, raw="sim://" + scenario + sep + query, target=_target(scenario))


def _target(scenario: str) -> str:
    """The scenario part of a sim:// string: a trailing slash dropped, an absolute path kept whole
    (sim:///home/me/lab.yaml is the file /home/me/lab.yaml)."""
    return scenario.rstrip("/")


def sim_endpoint(address: RobotAddress, options: Mapping[str, object]) -> SimEndpoint:
    return SimEndpoint(address, options)


SIM_SCHEME = TransportScheme("sim", parse_sim, sim_endpoint,
                             "sim://[SCENARIO][?model=SUBCLASS]: an emulator started in-process, in lockstep")


def register() -> None:
    """Register sim:// explicitly (the entry point does it too, when the package is installed)."""
    register_transport(SIM_SCHEME, replace=True)
