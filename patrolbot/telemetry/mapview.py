"""The map as telemetry: the scene's viz/map and viz/map_points, and state/map_tf (map -> odom).

    viz/map         foxglove.SceneUpdate  entity `map` in frame `map`: the walls (one line list) and
                                          the boxes (cubes); the metadata says the map's source, scan
                                          resolution, bounds and sizes
    viz/map_points  foxglove.PointCloud   the scan points (DATA) in frame `map`, when the map has any
    state/map_tf    foxglove.FrameTransforms  map -> odom, with every state while the map pose is known

The map records are built once (`map_records`) and published once per process (they are latched:
the Foxglove live view re-sends them to each subscriber, the Zenoh sink answers a `get` on their
key with the latest, and an MCAP log holds them from its start).

`map -> odom` is the robot's map pose composed with the inverse of its odometry pose at the same
instant (REP 105: map -> odom -> base_link). `MapLocator` knows the map pose either from the
emulator's ground truth (SimTruth in the map frame, flagged `in_map`, when the emulator runs in a
map: a new transform every state, which shows the odometry's drift) or from a pose given once for
the first state (a real robot put at a known place: one transform for the whole run).

`WorldTelemetry` joins them with the sensors' records (`sensors.SensorRecords`) for a driver-side
publisher: the run's loop and the service each call `start` once and `state` with every state.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from . import records as rec
from .records import Record
from .sensors import point_cloud

if TYPE_CHECKING:
    from ..world import WorldMap

MAP_FRAME = "map"
WALL_THICKNESS_M = 0.04  # the walls' line width in the 3D scene
BOX_HEIGHT_M = 0.5  # boxes are drawn this tall (a map gives no height)
WALL_RGBA = (0.85, 0.85, 0.85, 1.0)  # light grey: readable on the viewer's dark and light backgrounds
BOX_RGBA = (0.63, 0.45, 0.3, 0.8)
_IDENT = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ORIGIN = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENT}

Pose2 = tuple[float, float, float]


def compose(a: Pose2, b: Pose2) -> Pose2:
    """a ∘ b: pose b (given in a's frame) in the frame a is given in."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], math.remainder(a[2] + b[2], math.tau)


def inverse(a: Pose2) -> Pose2:
    """The pose of a's outer frame seen from a."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return -c * a[0] - s * a[1], s * a[0] - c * a[1], math.remainder(-a[2], math.tau)


def map_to_odom(map_pose: Pose2, odom_pose: Pose2) -> Pose2:
    """The transform map -> odom: the robot's map pose ∘ the inverse of its odometry pose (same instant)."""
    return compose(map_pose, inverse(odom_pose))


class MapLocator:
    """map -> odom for each state: from the ground truth (`truth=True`: SimTruth in the map frame) or
    from `start` (the map pose at the first state); None while neither is known."""

    def __init__(self, *, truth: bool = False, start: Pose2 | None = None) -> None:
        self.truth = truth
        self.start = start
        self.fixed: Pose2 | None = None

    @property
    def active(self) -> bool:
        return self.truth or self.start is not None

    def transform(self, odom: Pose2, truth: Pose2 | None = None) -> Pose2 | None:
        """map -> odom at a state whose odometry pose is `odom` and ground truth `truth` (if any)."""
        if self.truth and truth is not None:
            return map_to_odom(truth, odom)
        if self.start is not None:
            if self.fixed is None:
                self.fixed = map_to_odom(self.start, odom)
            return self.fixed
        return None

    def record(self, robot_id: str, t_ns: int, odom: Pose2, truth: Pose2 | None = None,
               odom_frame: str = "odom") -> Record | None:
        """state/map_tf at this state, or None."""
        tf = self.transform(odom, truth)
        if tf is None:
            return None
        return rec.make_record(robot_id, "state/map_tf",
                               rec.transforms(t_ns, tf[0], tf[1], tf[2], parent=MAP_FRAME, child=odom_frame),
                               t_ns)


def _rgba(c: tuple[float, float, float, float]) -> dict[str, float]:
    return rec.color(*c)


def map_scene(t_ns: int, worldmap: WorldMap) -> dict[str, Any]:
    """foxglove.SceneUpdate of the map: walls as one LINE_LIST, boxes as cubes, in frame `map`."""
    wall_pts = []
    for x1, y1, x2, y2 in worldmap.lines.tolist():
        wall_pts += [{"x": x1, "y": y1, "z": 0.0}, {"x": x2, "y": y2, "z": 0.0}]
    lines = ([{"type": 2, "pose": _ORIGIN, "thickness": WALL_THICKNESS_M, "scale_invariant": False,
               "points": wall_pts, "color": _rgba(WALL_RGBA), "colors": [], "indices": []}]
             if wall_pts else [])
    cubes = []
    for box in worldmap.boxes:
        (x0, y0), (x1, y1), _, (x3, y3) = box.corners
        yaw = math.atan2(y1 - y0, x1 - x0)
        cx = sum(c[0] for c in box.corners) / 4.0
        cy = sum(c[1] for c in box.corners) / 4.0
        cubes.append({"pose": {"position": {"x": cx, "y": cy, "z": BOX_HEIGHT_M / 2},
                               "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2),
                                               "w": math.cos(yaw / 2)}},
                      "size": {"x": math.hypot(x1 - x0, y1 - y0), "y": math.hypot(x3 - x0, y3 - y0),
                               "z": BOX_HEIGHT_M}, "color": _rgba(BOX_RGBA)})
    bounds = worldmap.bounds()
    meta = {"source": str(worldmap.source).rsplit("/", 1)[-1], "resolution_m": f"{worldmap.resolution_m:g}",
            "lines": str(len(worldmap.lines)), "points": str(len(worldmap.points)),
            "boxes": str(len(worldmap.boxes))}
    if bounds is not None:
        meta["bounds_m"] = " ".join(f"{v:g}" for v in bounds)
    entity = {"timestamp": rec.stamp(t_ns), "frame_id": MAP_FRAME, "id": "map",
              "lifetime": {"sec": 0, "nsec": 0},
              "frame_locked": True, "metadata": [{"key": k, "value": v} for k, v in meta.items()],
              "arrows": [], "cubes": cubes, "spheres": [], "cylinders": [], "lines": lines, "triangles": [],
              "texts": [], "models": []}
    return {"deletions": [], "entities": [entity]}


def map_records(robot_id: str, worldmap: WorldMap, t_ns: int) -> list[Record]:
    """The map's records for `robot_id`: viz/map_points (when the map has scan points), then viz/map."""
    out = []
    if len(worldmap.points):
        import numpy as np

        pts = np.asarray(worldmap.points, dtype=np.float64)
        rows = np.column_stack((pts, np.zeros(len(pts)))).astype("<f4").tobytes()
        out.append(rec.make_record(robot_id, "viz/map_points",
                                   point_cloud(t_ns, MAP_FRAME, ("x", "y", "z"), rows), t_ns))
    out.append(rec.make_record(robot_id, "viz/map", map_scene(t_ns, worldmap), t_ns))
    return out


def scene_metadata(entity: dict[str, Any]) -> dict[str, str]:
    """A scene entity's metadata as a dict."""
    return {m["key"]: m["value"] for m in entity.get("metadata", ())}




class WorldTelemetry:
    """What a driver-side publisher (a run's loop, the service) adds for the robot's world: the
    sensor records of each state (`sensors.SensorRecords`), map -> odom while the map pose is known,
    and the map's records once (`start`)."""

    def __init__(self, robot_id: str, params: Any = None, worldmap: WorldMap | None = None,
                 locator: MapLocator | None = None) -> None:
        from .sensors import SensorRecords

        self.robot_id = rec.check_robot_id(robot_id)
        self.sensors = SensorRecords(robot_id, params)
        self.map = worldmap
        self.locator = locator if locator is not None and locator.active else None

    def start(self, t_ns: int) -> list[Record]:
        """The map's records (none without a map)."""
        return [] if self.map is None else map_records(self.robot_id, self.map, t_ns)

    def state(self, t_ns: int, st: Any, pose: Pose2) -> list[Record]:
        """The records of one state whose odometry pose (the one published in `odom`) is `pose`."""
        out = self.sensors.build(t_ns, st)
        if self.locator is not None:
            tr = st.truth  # a pose in the map only when the emulator says so (SimTruth's in_map)
            truth = (tr.x, tr.y, tr.theta) if tr is not None and getattr(tr, "in_map", False) else None
            r = self.locator.record(self.robot_id, t_ns, pose, truth)
            if r is not None:
                out.append(r)
        return out


__all__ = ["MAP_FRAME", "MapLocator", "WorldTelemetry", "compose", "inverse", "map_records", "map_scene",
           "map_to_odom", "scene_metadata"]
