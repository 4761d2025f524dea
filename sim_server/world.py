"""The emulated robot in a map: what its sonar reads, what its bump ring feels, where it starts.

A map (`patrolbot.world.WorldMap`) is indexed once per emulator process (`World`) and shared by
every robot; each robot gets its own `Surroundings` from its parameter file (the body polygon,
the sonar transducers, the bump rings) and the scenario's `world` settings. The firmware asks it
for the SIP's sonar readings and bumper bits; the plant's `ContactGuard` keeps the body out of
the walls. Without a map there are no `Surroundings` at all, and the emulator is what it was.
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
    BumperLayout,
    Pose,
    SonarLayout,
    World,
    WorldMap,
    nearest_obstacle,
    overlaps,
    read_map,
    sonar_ranges,
    touching,
)

from .contact import ContactGuard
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
    """One robot in a shared `World`: its sonar readings, bumper bits and contact guard."""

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
        b, c = params.bumpers, params.client
        self.bumpers = BumperLayout(front=c.front_bumpers if b.front_ring else 0,
                                    rear=c.rear_bumpers if b.rear_ring else 0,
                                    angle_range_deg=min(b.arc_deg, 180.0)) if settings.bumpers else None
        self.contact = ContactGuard(world, self.body)
        # how far the transducers stand out of the body polygon (AMRISim's PatrolBot: 2.5 mm at the
        # front): a transducer pressed past a wall reads the minimum range, not what lies beyond it
        self._reach_out = self._protrusion()
        # at rest against something the answers repeat: (pose, transducers) -> buried, pose -> touching
        self._buried_at: tuple[tuple[float, float, float, tuple[int, ...]], np.ndarray] | None = None
        self._touching_at: tuple[tuple[float, float, float], list[tuple[float, float]]] | None = None
        self._last: tuple[tuple[float, float, float], tuple[Reading, ...]] | None = None  # pose, readings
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
        exact = self.model == "single" and not self.noise_m and self.per_sip is None
        if exact and self._last is not None and self._last[0] == (x, y, th):
            return self._last[1]  # a robot at rest reads what it read (one ray per transducer, no noise)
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
        buried = self._buried(pose, index) if index else None
        if buried is not None and buried.any():
            ranges = np.where(buried, self.min_m, ranges)
        units = np.rint(np.asarray(ranges) * self.units_per_m).astype(np.int64)
        out = tuple(zip(index, np.clip(units, 0, 0xFFFF).tolist(), strict=True))
        if exact:
            self._last = ((x, y, th), out)
        return out

    def _protrusion(self) -> float:
        """The farthest any transducer lies outside the body polygon (m; 0 when all are inside)."""
        poly = self.body.vertices
        out = 0.0
        for t in self.layout.transducers:
            if point_in_polygon((t.x, t.y), poly):
                continue
            n = len(poly)
            d = min(math.hypot(*_foot(t.x, t.y, poly[i], poly[(i + 1) % n])) for i in range(n))
            out = max(out, d)
        return out

    def _buried(self, pose: Pose, index: list[int]) -> np.ndarray | None:
        """Which of these transducers stand inside or beyond an obstacle (the body touching it); None
        when none can (the body is farther from everything than any transducer stands out)."""
        c = self.contact
        if self._reach_out <= 0.0 or (c.touch is None and c.budget >= self._reach_out):
            return None
        key = (pose.x, pose.y, pose.theta, tuple(index))
        if self._buried_at is not None and self._buried_at[0] == key:
            return self._buried_at[1]
        rows = self.layout.ray_rows(pose, index)
        dx, dy = rows[:, 0] - pose.x, rows[:, 1] - pose.y
        length = np.hypot(dx, dy)
        safe = np.maximum(length, 1e-9)
        n = len(index)
        rays = np.column_stack((np.full(n, pose.x), np.full(n, pose.y), dx / safe, dy / safe))
        hit = self.world.cast(rays, float(length.max()) + 1e-6).distance
        buried = hit < length - 1e-9
        self._buried_at = (key, buried)
        return buried

    def _take(self, index: list[int]) -> list[int]:
        """All of `index`, or the next per_sip of them in turn (AMRISim's readings-per-packet cap)."""
        cap = self.per_sip
        if cap is None or cap >= len(index) or not index:
            return index
        start = self._cursor % len(index)
        out = (index[start:] + index[:start])[:cap]
        self._cursor = start + cap
        return out

    # ------------------------------------------------------------------------------- bumpers
    def bumper_bits(self, x: float, y: float, th: float) -> int:
        """The bump ring's bits of the SIP's stall/bumper word: every segment touched since the last
        SIP, and every one still against something now (0 without a ring, or with bumpers off)."""
        points = self.contact.take_contacts()
        if self.bumpers is None:
            return 0
        if self.contact.touch is not None:
            if self._touching_at is None or self._touching_at[0] != (x, y, th):
                self._touching_at = ((x, y, th), [c.body for c in touching(self.world, self.body,
                                                                           Pose(x, y, th))])
            now = self._touching_at[1]
            if now:
                points += now
            else:
                self.contact.touch = None
        return self.bumpers.bits(points) if points else 0


def _foot(x: float, y: float, a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    """The vector from (x, y) to the nearest point of segment a-b."""
    ex, ey = b[0] - a[0], b[1] - a[1]
    ll = ex * ex + ey * ey
    u = 0.0 if ll <= 0 else max(0.0, min(1.0, ((x - a[0]) * ex + (y - a[1]) * ey) / ll))
    return a[0] + u * ex - x, a[1] + u * ey - y
