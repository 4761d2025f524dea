"""The robot's world: maps, sonar, the body against walls, and clearance (pure; SI units).

One library for the emulator (what the robot senses and touches), the driver's protective layer
(what its own sonar says is in the way) and the preflight (does a planned path clear the map).
It knows no robot model: the body polygon, the transducer poses and the bump rings are plain values
that come from a robot's parameter file.

* maps: `load_map(name_or_path)` / `read_map(path)` / `parse_map(text, source)` -> `WorldMap`
  (ARIA `.map` files, see `mapfile`); `make_map(...)` builds one from values, `format_map` writes one.
* the index: `World(worldmap)` files walls, boxes and points in a uniform grid; `World.raycast`.
* sonar: `SonarLayout`, `sonar_ranges` (single ray, as the independent simulator), `BeamSonar`
  (beam, incidence and firing sequence).
* contact: `Body`, `travel_limit` (how long a motion can go on before contact), `touching`,
  `nearest_obstacle`, `overlaps`; `BumperLayout` / `Bump` (which segment a contact presses).
* clearance: `path_clearance` (swept body against the map), `nearest_in_path` (from sonar alone;
  `PathWatch` the same for one robot called every SIP).
"""

from .body import Body, Bump, BumperLayout
from .clearance import PathClearance, PathObstacle, PathWatch, nearest_in_path, path_clearance
from .contact import Contact, Nearest, Travel, nearest_obstacle, overlaps, touching, travel_limit
from .geometry import Pose
from .grid import RayHits, World
from .mapfile import Box, Cairn, WorldMap, format_map, load_map, make_map, parse_map, read_map
from .sonar import SONAR_MAX_M, SONAR_MIN_M, BeamOptions, BeamSonar, SonarLayout, Transducer, sonar_ranges

__all__ = [
    "SONAR_MAX_M", "SONAR_MIN_M", "BeamOptions", "BeamSonar", "Body", "Box", "Bump", "BumperLayout", "Cairn",
    "Contact", "Nearest", "PathClearance", "PathObstacle", "PathWatch", "Pose", "RayHits", "SonarLayout",
    "Transducer", "Travel", "World", "WorldMap", "format_map", "load_map", "make_map", "nearest_in_path",
    "nearest_obstacle", "overlaps", "parse_map", "path_clearance", "read_map", "sonar_ranges", "touching",
    "travel_limit",
]
