"""EmulatorServer: N independent emulated robots, each on its own TCP port or pty, one thread each.

Every robot runs one parameter set (one model); a fleet may mix models, one set per robot.
"""

from __future__ import annotations

import dataclasses
import errno
import logging
import time
from collections.abc import Sequence

from patrolbot.errors import UnavailableError, UsageError
from patrolbot.params import RobotParams
from patrolbot.world import World, WorldMap, fast

from . import fast_plant
from .emulator import RobotEmulator
from .faults import link_factory_for
from .listeners import Endpoint, LinkFactory, PtyEndpoint, RobotThread, TcpEndpoint
from .world import scenario_map

log = logging.getLogger(__name__)

LARGE_FLEET = 16  # robots in a map from which the numpy sonar is worth a warning (the `fast` extra)
MAX_ROBOTS = 128  # one thread each; high enough that the fleet benchmark finds its own limit first


def robot_identity(params: RobotParams, index: int, robots: int) -> tuple[str, RobotParams]:
    """Robot *index* (1-based) of a fleet of `robots` is `emu000i` with serial `EMU000i`
    (docs/architecture.md); a robot alone keeps its model's serial."""
    serial = params.identity.serial if robots == 1 else f"EMU{index:04d}"
    p = dataclasses.replace(params, identity=dataclasses.replace(params.identity, serial=serial))
    return serial.lower(), p


class EmulatorServer:
    """Start/stop a set of robots. Use as a context manager; `endpoints` after start()."""

    def __init__(
        self,
        params: RobotParams | Sequence[RobotParams],
        scenario=None,
        host: str = "127.0.0.1",
        port: int = 8101,
        robots: int = 1,
        pty: bool = False,
        speed: float = 1.0,
        allow_lockstep: bool = False,
        seed: int = 0,
        *,
        link_factory: LinkFactory | None = None,
        preempt_idle_s: float | None = None,
        stale_s: float = 60.0,
        lockstep_spin_s: float = 0.0,
        world_map: WorldMap | None = None,
        first_robot: int = 1,
        fleet_size: int | None = None,
    ) -> None:
        """`world_map`: the map every robot lives in (default: the one the scenario's world.map names;
        none: no map), indexed once here and shared by the fleet. `first_robot`, `fleet_size`: this
        server runs robots first_robot .. first_robot + robots - 1 of a fleet of fleet_size (one
        process of `patrolbot sim --processes`): their ids, serials and seeds are those robots'."""
        if not 1 <= robots <= MAX_ROBOTS:
            raise UsageError(f"--robots must be 1..{MAX_ROBOTS}, got {robots}")
        if not speed > 0:
            raise UsageError(f"--speed must be > 0, got {speed}")
        if not 0 <= port <= 65535 or (port and port + robots - 1 > 65535):
            raise UsageError(f"--port {port}: out of range for {robots} robot(s)")
        self.first_robot = first_robot
        self.fleet_size = fleet_size if fleet_size is not None else first_robot - 1 + robots
        if first_robot < 1 or self.fleet_size < first_robot - 1 + robots:
            raise UsageError(f"robots {first_robot}..{first_robot + robots - 1} of a fleet of "
                             f"{self.fleet_size}")
        models = [params] if isinstance(params, RobotParams) else list(params)
        if len(models) not in (1, robots):
            raise UsageError(f"--model: {len(models)} models for {robots} robots (give one model, or one "
                             f"per robot)")
        # robot i (1-based) runs models[i - 1]; one model serves them all
        self.models: list[RobotParams] = models * robots if len(models) == 1 else models
        self.params = self.models[0]
        self.scenario = scenario
        self.host, self.port, self.robots, self.pty = host, port, robots, pty
        self.speed, self.allow_lockstep, self.seed = speed, allow_lockstep, seed
        # Link faults of the scenario (sim_server/faults.py); a plain Link when there are none.
        self.link_factory = link_factory or link_factory_for(scenario)
        # A silent client is replaced by a waiting one after the watchdog time by default.
        self.preempt_idle_s = (
            preempt_idle_s if preempt_idle_s is not None else self.params.firmware.watchdog_ms / 1000.0
        )
        self.stale_s = stale_s
        # Lockstep busy-polling (listeners.LOCKSTEP_SPIN_S): one robot only, each robot thread
        # holds the GIL while it polls.
        self.lockstep_spin_s = lockstep_spin_s if allow_lockstep and robots == 1 else 0.0
        wm = scenario_map(scenario, world_map)  # a malformed file: ConfigError naming file and line
        self.world: World | None = None if wm is None else World(wm)
        compiled = self.world is not None and self.world.compiled  # loaded now, not in a first SIP
        if robots > 1 or self.world is not None or allow_lockstep:
            # the compiled driving loop, where it pays (a fleet, a map, lockstep's pace): loaded
            # now (numba's cache read, ~0.3 s, or a first compile), not in a robot's first drive
            fast_plant.kernel()
        if (self.world is not None and not compiled and self.fleet_size >= LARGE_FLEET
                and self.first_robot == 1):  # (once for a fleet over several processes)
            log.warning("%d robots in a map with the sonar cast in numpy (%s): each SIP costs about "
                        "5x the CPU it would compiled", self.fleet_size, fast.why_not())
        self._emulators: list[RobotEmulator] = []
        self._endpoints: list[Endpoint] = []
        self._threads: list[RobotThread] = []

    # ---- lifecycle -----------------------------------------------------------------------

    def start(self) -> EmulatorServer:
        """Bind every endpoint first (all or nothing), then start the robot threads."""
        if self._threads:
            return self
        now = time.monotonic()
        try:
            for i in range(1, self.robots + 1):
                index = self.first_robot + i - 1  # in the whole fleet
                rid, p = robot_identity(self.models[i - 1], index, self.fleet_size)
                emu = RobotEmulator(
                    p, self.scenario, robot_id=rid, seed=self.seed + index - 1, speed=self.speed,
                    allow_lockstep=self.allow_lockstep, serial_line=self.pty, real_now=now,
                    world=self.world,
                )
                self._emulators.append(emu)
                self._endpoints.append(self._endpoint(emu, i))
        except BaseException:
            self._close_endpoints()
            raise
        for ep in self._endpoints:
            t = RobotThread(ep, spin_s=self.lockstep_spin_s)
            self._threads.append(t)
            t.start()
        return self

    def _endpoint(self, emu: RobotEmulator, i: int) -> Endpoint:
        link = self.link_factory(emu)
        if self.pty:
            try:
                return PtyEndpoint(emu, link)
            except OSError as exc:
                raise UnavailableError(f"cannot create a pseudo-terminal: {exc.strerror}") from None
        port = self.port + i - 1 if self.port else 0
        try:
            return TcpEndpoint(
                emu, link, self.host, port, preempt_idle_s=self.preempt_idle_s, stale_s=self.stale_s,
            )
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise UnavailableError(f"{self.host}:{port} is already in use") from None
            raise UnavailableError(f"cannot listen on {self.host}:{port}: {exc.strerror or exc}") from None

    def stop(self, timeout: float = 5.0) -> None:
        """Stop every thread, join it, close every descriptor. Safe to call twice."""
        for t in self._threads:
            t.stop()
        for t in self._threads:
            t.join(timeout)
            if t.is_alive():
                log.warning("%s did not stop within %.1f s", t.name, timeout)
        if not self._threads:
            self._close_endpoints()
        self._threads.clear()

    def _close_endpoints(self) -> None:
        for ep in self._endpoints:
            ep.close()

    def __enter__(self) -> EmulatorServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ---- inspection ----------------------------------------------------------------------

    @property
    def endpoints(self) -> list[dict]:
        """One dict per robot: {"robot": id, "tcp": "host:port"} or {"robot": id, "pty": path}."""
        return [ep.describe() for ep in self._endpoints]

    def robot(self, i: int) -> RobotEmulator:
        """The emulator of robot i (0-based index; robot ids are 1-based)."""
        return self._emulators[i]

    def endpoint(self, i: int) -> Endpoint:
        return self._endpoints[i]

    @property
    def running(self) -> bool:
        return any(t.is_alive() for t in self._threads)
