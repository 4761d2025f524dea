"""The emulated robot in a map: what its sonar reads, where it starts.

A map (`patrolbot.world.WorldMap`) is indexed once per emulator process (`World`) and shared by
every robot; each robot gets its own `Surroundings` from its parameter file (the body polygon,
the sonar transducers) and the scenario's `world` settings. The firmware asks it for the SIP's
sonar readings. Without a map there are no `Surroundings` at all, and the emulator is what it was.
"""

from __future__ import annotations

import math

import numpy as np

from patrolbot.errors import ConfigError
from patrolbot.params import RobotParams, point_in_polygon
from patrolbot.world import (
    BeamOptions,
    BeamSonar,
    Body,
    Pose,
    SonarLayout,
    World,
    WorldMap,
    nearest_obstacle,
    overlaps,
    read_map,
    sonar_ranges,
)

from .scenario import Scenario

Reading = tuple[int, int]  # (transducer number, range in RangeConvFactor units), as a SIP carries it


def scenario_map(scenario: Scenario | None, given: WorldMap | None = None) -> WorldMap | None:
    """The map the emulator runs in: `given` (a map loaded by the caller, e.g. from --map), else the
    one the scenario's world.map names (ConfigError naming the file and line if it is malformed)."""
    if given is not None:
        return given
    path = scenario.map_path() if scenario is not None else None
    return None if path is None else read_map(path)


def start_pose(scenario: Scenario | None, worldmap: WorldMap | None) -> tuple[float, float, float]:
    """The true start (x m, y m, heading deg): the scenario's world.start (or start_pose), else the
    map's RobotHome, else the origin."""
    asked = scenario.start if scenario is not None else None
    if asked is not None:
        return asked
    if worldmap is not None and worldmap.home is not None:
        h = worldmap.home
        return h.x, h.y, math.degrees(h.theta)
    return 0.0, 0.0, 0.0


class Surroundings:
    """One robot in a shared `World`: its sonar readings and where it starts."""

    def __init__(self, world: World, params: RobotParams, scenario: Scenario | None = None,
                 seed: int = 0) -> None:
        sc = scenario or Scenario()
        self.world = world
        settings = sc.world
        where = f"robot {params.identity.subclass!r}"
        self.body = Body.from_points(params.body.polygon_m, f"{where}: body.polygon_mm")
        units = params.sonar.units
        self.layout = SonarLayout.from_degrees([(x / 1000.0, y / 1000.0, th) for x, y, th in units],
                                               f"{where}: sonar.units")
        absent = set(params.sonar.absent)
        self.fitted = [i for i in range(len(units)) if i not in absent]
        self.min_m = params.sonar.min_range_mm / 1000.0
        self.max_m = params.sonar.max_range_mm / 1000.0
        self.units_per_m = 1000.0 / params.client.range_conv  # SIP range units (RangeConvFactor mm)
        so = settings.sonar
        self.model = so.model if self.fitted else "none"
        self.noise_m = so.noise_m
        self.per_sip = so.per_sip
        self._cursor = 0  # the next transducer of a SIP capped at per_sip readings
        self.beam: BeamSonar | None = None
        if self.model == "beam":
            order = None if so.order is None else tuple(tuple(g) for g in so.order)
            try:
                self.beam = BeamSonar(self.layout, BeamOptions(
                    beam_deg=so.beam_deg, rays=so.rays, max_incidence_deg=so.max_incidence_deg,
                    cycle_s=so.cycle_ms / 1000.0, order=order, min_range=self.min_m, max_range=self.max_m))
            except ConfigError as exc:
                raise ConfigError(f"{sc.source or 'scenario'}: world.sonar: {exc}") from None
        self.start = start_pose(sc, world.map)
        self._seed = seed
        self.reseed("")
        self._check_start(sc, params)

    def _check_start(self, sc: Scenario, params: RobotParams) -> None:
        """A start pose whose body overlaps a wall, a point or a box (or lies inside a box) is refused."""
        x, y, deg = self.start
        pose = Pose(x, y, math.radians(deg))
        inside = [b for b in self.world.map.boxes if point_in_polygon((x, y), b.corners)]
        if not inside and not overlaps(self.world, self.body, pose):
            return
        near = nearest_obstacle(self.world, self.body, pose, 1e-6)
        if inside:
            cx = sum(c[0] for c in inside[0].corners) / 4.0
            cy = sum(c[1] for c in inside[0].corners) / 4.0
            what = f"a box at ({cx:.3f}, {cy:.3f}) m"
        elif near is not None:
            what = f"a {near.kind} at ({near.point[0]:.3f}, {near.point[1]:.3f}) m"
        else:
            what = "an obstacle"
        asked = "the start" if sc.start is not None else "the map's RobotHome"
        raise ConfigError(f"{self.world.map.source}: {asked} ({x:.3f}, {y:.3f}) m, {deg:.1f} deg puts the "
                          f"{params.identity.subclass} body into {what}: give another start")

    def reseed(self, tag: str) -> None:
        """Restart the sonar noise (named by `tag`), as the firmware's other random streams."""
        self._rng = np.random.default_rng([self._seed, len(tag), *tag.encode()])
        if self.beam is not None:
            self.beam.reset(0.0)
            self._beam_started = False

    def reset(self) -> None:
        """Power-on: the firing sequence and the per-SIP cursor start again."""
        self._cursor = 0
        if self.beam is not None:
            self._beam_started = False

    # ------------------------------------------------------------------------------- sonar
    def sonar(self, x: float, y: float, th: float, now: float) -> tuple[Reading, ...]:
        """The SIP's sonar readings at the true pose (m, rad) and firmware time `now` (s)."""
        pose = Pose(x, y, th)
        if self.model == "single":
            d = sonar_ranges(self.world, pose, self.layout, min_range=self.min_m, max_range=self.max_m,
                             noise_m=self.noise_m, rng=self._rng)
            index = self._take(self.fitted)
            ranges = d[index] if len(index) != len(d) else d
        elif self.beam is not None:
            if not self._beam_started:  # the sequence starts with the first SIP that carries sonar
                self.beam.reset(now)
                self._beam_started = True
            fired = self.beam.fire(self.world, pose, now)
            index = self._take([i for i in sorted(fired) if i in self.fitted])
            ranges = np.array([fired[i] for i in index])
        else:
            return ()
        units = np.rint(np.asarray(ranges) * self.units_per_m).astype(np.int64)
        return tuple(zip(index, np.clip(units, 0, 0xFFFF).tolist(), strict=True))

    def _take(self, index: list[int]) -> list[int]:
        """All of `index`, or the next per_sip of them in turn (AMRISim's readings-per-packet cap)."""
        cap = self.per_sip
        if cap is None or cap >= len(index) or not index:
            return index
        start = self._cursor % len(index)
        out = (index[start:] + index[:start])[:cap]
        self._cursor = start + cap
        return out
