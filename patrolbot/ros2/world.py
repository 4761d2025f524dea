"""The robot's world in ROS 2 terms: the sonar as a point cloud, the map as an occupancy grid, the
bumpers as a diagnostics status (from the records state/sonar, viz/map, viz/map_points, state/wheels).

* sonar: `sensor_msgs/PointCloud2` in the sonar frame, one point per transducer at its latest
  reading (x, y, z float32, 12 bytes a point), as RosAria publishes its sonar: a reading at the
  maximum range is a point at that range, as there;
* map: `nav_msgs/OccupancyGrid` (`grid.rasterise`), built once both map records are in;
* bumpers: a DiagnosticStatus, ERROR while a segment is pressed, with each ring's segments.
"""

from __future__ import annotations

import base64
import math
from typing import Any

import numpy as np

from . import messages as m
from .grid import Grid, rasterise


def sonar_cloud(t_ns: int, frame_id: str, payload: dict[str, Any]) -> Any:
    """PointCloud2 of a state/sonar payload: each reading's point, from its transducer along its heading."""
    pts = [(r["x"] + r["range_m"] * math.cos(r["heading"]), r["y"] + r["range_m"] * math.sin(r["heading"]),
            0.0) for r in payload.get("readings", ())]
    return m.point_cloud_xyz(t_ns, frame_id, pts)


class MapGrid:
    """The occupancy grid of the map records: viz/map (walls, boxes, resolution, bounds) and
    viz/map_points (the scan points, when the map says it has any), in either order."""

    def __init__(self) -> None:
        self.entity: dict[str, Any] | None = None
        self.points: np.ndarray | None = None
        self.grid: Grid | None = None
        self.stamp_ns = 0

    def scene(self, payload: dict[str, Any], t_ns: int) -> Grid | None:
        ents = [e for e in payload.get("entities", ()) if e.get("id") == "map"]
        if not ents:
            return None
        self.entity, self.stamp_ns = ents[0], t_ns
        return self._build()

    def cloud(self, payload: dict[str, Any]) -> Grid | None:
        raw = base64.b64decode(payload.get("data", ""))
        offsets = {f["name"]: int(f["offset"]) // 4 for f in payload.get("fields", ())}
        per = max(int(payload.get("point_stride", 12)) // 4, 1)  # float32 values a point
        vals = np.frombuffer(raw[: len(raw) // (4 * per) * 4 * per], dtype="<f4").reshape(-1, per)
        self.points = vals[:, [offsets.get("x", 0), offsets.get("y", 1)]].astype(np.float64)
        return self._build() if self.entity is not None else None

    def _build(self) -> Grid | None:
        e = self.entity
        assert e is not None
        meta = {x["key"]: x["value"] for x in e.get("metadata", ())}
        want_points = int(meta.get("points", "0") or 0)
        if want_points and (self.points is None or len(self.points) != want_points):
            return None  # the scan points are still to come
        if "bounds_m" not in meta:
            return None  # an empty map: no grid
        bounds = tuple(float(v) for v in meta["bounds_m"].split())
        lines = []
        for prim in e.get("lines", ()):
            p = prim.get("points", [])
            lines += [(a["x"], a["y"], b["x"], b["y"]) for a, b in zip(p[0::2], p[1::2])]
        boxes = [_box_corners(c) for c in e.get("cubes", ())]
        pts = self.points if want_points and self.points is not None else np.zeros((0, 2))
        self.grid = rasterise(lines, boxes, pts, float(meta.get("resolution_m", "0.05")),
                              (bounds[0], bounds[1], bounds[2], bounds[3]))
        return self.grid


def _box_corners(cube: dict[str, Any]) -> list[tuple[float, float]]:
    """The four corners (m) of a box drawn as a cube: its centre, size and yaw."""
    pos, q, size = cube["pose"]["position"], cube["pose"]["orientation"], cube["size"]
    yaw = math.atan2(2.0 * (q["w"] * q["z"] + q["x"] * q["y"]), 1.0 - 2.0 * (q["y"] ** 2 + q["z"] ** 2))
    c, s = math.cos(yaw), math.sin(yaw)
    hx, hy = size["x"] / 2.0, size["y"] / 2.0
    return [(pos["x"] + c * dx - s * dy, pos["y"] + s * dx + c * dy)
            for dx, dy in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]


def grid_message(t_ns: int, frame_id: str, grid: Grid) -> Any:
    return m.occupancy_grid(t_ns, frame_id, grid.resolution_m, grid.width, grid.height, grid.origin,
                            grid.cells)


def bumper_status(wheels: dict[str, Any] | None, name: str, hardware_id: str) -> Any:
    """The `bumpers` status: ERROR while a segment is pressed, with each ring's segments (1 pressed)."""
    w = wheels or {}
    front, rear = list(w.get("front_bumpers") or []), list(w.get("rear_bumpers") or [])
    pressed = [f"{ring} {i}" for ring, bits in (("front", front), ("rear", rear))
               for i, b in enumerate(bits) if b]
    values = {"front": "".join("1" if b else "0" for b in front),
              "rear": "".join("1" if b else "0" for b in rear), "pressed": ", ".join(pressed)}
    if "front_bumpers" not in w:
        return m.diagnostic_status(m.OK, f"{name}: bumpers", "not reported", hardware_id, values)
    message = f"pressed: {', '.join(pressed)}" if pressed else "released"
    return m.diagnostic_status(m.ERROR if pressed else m.OK, f"{name}: bumpers", message, hardware_id, values)


__all__ = ["MapGrid", "bumper_status", "grid_message", "sonar_cloud"]
