"""The robot's sonar and bumpers as telemetry: state/sonar, and viz/sonar and viz/bumpers for the scene.

`SensorRecords(robot_id, params)` is set up once per robot from its parameter file (the transducer
poses `params.sonar.units`, the bump rings `params.bumpers` on `params.body.radius_mm`) and turns
each RobotState into the records of its sensors, built once beside the cycle's other records:

    state/sonar   patrolbot.Sonar       every SIP that carries sonar readings: each transducer's latest
                                        range (kept SONAR_KEEP_S), its pose on the robot and its age
    viz/sonar     foxglove.PointCloud   with state/sonar: the echoes as points in base_link
    viz/bumpers   foxglove.SceneUpdate  first state, on a change, then 1 Hz: the bump rings (red: pressed)

A real ring fires in sequence, so a SIP carries only the readings fired since the last one; the
latest of every transducer is kept, with its age, until it is SONAR_KEEP_S old. Times are the
records' log times, so a lockstep run writes what a real-time one does.
"""

from __future__ import annotations

import base64
import math
import struct
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import orjson

from ..params import RobotParams
from . import records as rec
from .records import Record, check_robot_id, new_record

if TYPE_CHECKING:  # types only: the telemetry does not load the driver
    from ..driver.state import RobotState

SONAR_KEEP_S = 1.0  # a transducer's reading is shown this long after it was fired
BUMPER_PERIOD_S = 1.0  # viz/bumpers re-sent this often (record time) besides every change
SONAR_FIELDS = ("x", "y", "z", "range")  # viz/sonar: float32 each, 16 bytes a point
FLOAT32 = 7  # Foxglove's NumericType
_IDENT = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ORIGIN = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENT}
ARC_POINTS = 5  # a bumper segment is drawn as an arc of this many points
BUMPER_OUT_M = 0.03  # drawn this far outside RobotRadius ...
BUMPER_LIFT_M = 0.01  # ... and this far above the body, so that the top-down view shows them


def point_cloud(t_ns: int, frame_id: str, names: tuple[str, ...],
                rows: Sequence[Sequence[float]] | bytes) -> dict[str, Any]:
    """foxglove.PointCloud: `rows` of len(names) values each packed as float32, little-endian (or
    `rows` already packed so)."""
    n = len(names)
    if isinstance(rows, bytes):
        data = rows
    else:
        flat = [v for row in rows for v in row]
        data = struct.pack(f"<{len(flat)}f", *flat) if flat else b""
    fields = _FIELDS.get(names)
    if fields is None:  # the same few layouts again and again: built once each (never changed)
        fields = _FIELDS[names] = [{"name": name, "offset": 4 * i, "type": FLOAT32}
                                   for i, name in enumerate(names)]
    return {"timestamp": rec.stamp(t_ns), "frame_id": frame_id, "pose": _ORIGIN, "point_stride": 4 * n,
            "fields": fields, "data": base64.b64encode(data).decode("ascii")}


_FIELDS: dict[tuple[str, ...], list[dict[str, Any]]] = {}


def unpack_points(payload: dict[str, Any]) -> list[dict[str, float]]:
    """The points of a foxglove.PointCloud payload as {field: value} (float32 fields; tests, tools)."""
    data = base64.b64decode(payload.get("data", ""))
    stride = int(payload["point_stride"])
    fields = [(f["name"], int(f["offset"])) for f in payload["fields"]]
    return [{name: struct.unpack_from("<f", data, k + off)[0] for name, off in fields}
            for k in range(0, len(data) - stride + 1, stride)] if stride else []


class SensorRecords:
    """The sensor records of one robot (see the module docstring); not thread-safe (one caller)."""

    def __init__(self, robot_id: str, params: RobotParams | None = None, *, frame_id: str = "base_link",
                 body_height_m: float = rec.ROBOT_BODY_M[2]) -> None:
        p = params or RobotParams()
        self.robot_id = check_robot_id(robot_id)
        self.frame_id = frame_id
        absent = set(p.sonar.absent)
        # transducer -> (x m, y m, heading rad) on the robot
        self.transducers = {i: (x / 1000.0, y / 1000.0, round(math.radians(th), 6))
                            for i, (x, y, th) in enumerate(p.sonar.units) if i not in absent}
        self._axes = {i: (x, y, th, math.cos(th), math.sin(th)) for i, (x, y, th) in self.transducers.items()}
        self.min_range_m = p.sonar.min_range_mm / 1000.0
        self.max_range_m = p.sonar.max_range_mm / 1000.0
        self._readings: dict[int, tuple[float, int]] = {}  # transducer -> (range m, log time ns)
        self._routes = {s: (rec.topic(self.robot_id, s), rec.schema_for_stream(s))
                        for s in ("state/sonar", "viz/sonar", "viz/bumpers")}
        self._rings = self._bumper_arcs(p, body_height_m + BUMPER_LIFT_M)
        self._bumped: tuple[tuple[bool, ...], tuple[bool, ...]] | None = None
        self._bumpers_t: int | None = None
        self.keep_ns = int(SONAR_KEEP_S * 1e9)
        self.period_ns = int(BUMPER_PERIOD_S * 1e9)

    # ---- the records of one state ------------------------------------------------------------

    def build(self, t_ns: int, st: RobotState) -> list[Record]:
        """The sensor records of this state (none when it has nothing new to show)."""
        out: list[Record] = []
        if st.sonar:
            out += self.sonar(t_ns, st.sonar)
        bumped = (tuple(st.bumpers_front), tuple(st.bumpers_rear))
        if (bumped != self._bumped or self._bumpers_t is None or t_ns - self._bumpers_t >= self.period_ns
                or t_ns < self._bumpers_t):
            out.append(self.bumpers(t_ns, *bumped))
        return out

    def sonar(self, t_ns: int, ranges: dict[int, float]) -> list[Record]:
        """state/sonar and viz/sonar after the readings `ranges` (transducer -> m) of one SIP."""
        kept, axes = self._readings, self._axes
        isfinite = math.isfinite
        fresh = 0
        for i, r in ranges.items():
            if i in axes and isfinite(r):
                kept[i] = (float(r), t_ns)
                fresh += 1
        if len(kept) > fresh:  # some were fired earlier: drop the ones too old to show
            keep = self.keep_ns
            for i in [i for i, (_, t) in kept.items() if not 0 <= t_ns - t <= keep]:
                del kept[i]
        top = self.max_range_m
        readings: list[dict[str, Any]] = []
        flat: list[float] = []  # the echoes' points, x y z range each (viz/sonar)
        for i in sorted(kept):
            r, t = kept[i]
            x, y, th, c, s = axes[i]
            echo = r < top
            readings.append({"index": i, "range_m": r, "echo": echo,
                             "age_s": 0.0 if t == t_ns else round((t_ns - t) / 1e9, 3),
                             "x": x, "y": y, "heading": th})
            if echo:
                flat += (x + r * c, y + r * s, 0.0, r)
        stamp = rec.stamp(t_ns)
        state = {"timestamp": stamp, "frame_id": self.frame_id, "min_range_m": self.min_range_m,
                 "max_range_m": top, "readings": readings}
        cloud = point_cloud(t_ns, self.frame_id, SONAR_FIELDS, struct.pack(f"<{len(flat)}f", *flat))
        return [new_record(*self._routes["state/sonar"], orjson.dumps(state), t_ns, t_ns),
                new_record(*self._routes["viz/sonar"], orjson.dumps(cloud), t_ns, t_ns)]

    def bumpers(self, t_ns: int, front: tuple[bool, ...], rear: tuple[bool, ...]) -> Record:
        """viz/bumpers: every segment of the rings as an arc, red when pressed, else green."""
        self._bumped, self._bumpers_t = (front, rear), t_ns
        lines = []
        for ring, pressed in (("front", front), ("rear", rear)):
            for i, pts in enumerate(self._rings[ring]):
                on = i < len(pressed) and pressed[i]
                lines.append({"type": 0, "pose": _ORIGIN, "thickness": 0.04, "scale_invariant": False,
                              "points": pts, "color": rec.color(0.91, 0.3, 0.24) if on
                              else rec.color(0.18, 0.8, 0.44, 0.9), "colors": [], "indices": []})
        entity = {"timestamp": rec.stamp(t_ns), "frame_id": self.frame_id, "id": "bumpers",
                  "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": True,
                  "metadata": [{"key": "pressed", "value": _pressed_text(front, rear)}],
                  "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": lines, "triangles": [],
                  "texts": [], "models": []}
        return new_record(*self._routes["viz/bumpers"], orjson.dumps({"deletions": [], "entities": [entity]}),
                          t_ns, t_ns)

    @staticmethod
    def _bumper_arcs(p: RobotParams, z: float) -> dict[str, list[list[dict[str, float]]]]:
        """Each ring's segments as arcs (points in base_link) around RobotRadius."""
        radius = p.body.radius_mm / 1000.0 + BUMPER_OUT_M
        out: dict[str, list[list[dict[str, float]]]] = {}
        for ring, rear in (("front", False), ("rear", True)):
            fitted = p.bumpers.rear_ring if rear else p.bumpers.front_ring
            count = p.client.rear_bumpers if rear else p.client.front_bumpers
            if not fitted or count <= 0:
                out[ring] = []
                continue
            span = p.bumpers.arc_deg / count
            arcs = []
            for centre in p.bumpers.angles_deg(count, rear):
                # a small gap between segments so that neighbours read as separate
                a0, a1 = math.radians(centre - 0.45 * span), math.radians(centre + 0.45 * span)
                angles = (a0 + (a1 - a0) * k / (ARC_POINTS - 1) for k in range(ARC_POINTS))
                arcs.append([{"x": round(radius * math.cos(a), 4), "y": round(radius * math.sin(a), 4),
                              "z": z} for a in angles])
            out[ring] = arcs
        return out


def _pressed_text(front: tuple[bool, ...], rear: tuple[bool, ...]) -> str:
    """'front 2, 3' / 'rear 0' / 'none': which segments are pressed."""
    parts = [f"{ring} {', '.join(str(i) for i, b in enumerate(bits) if b)}"
             for ring, bits in (("front", front), ("rear", rear)) if any(bits)]
    return "; ".join(parts) or "none"


__all__ = ["SONAR_KEEP_S", "SensorRecords", "point_cloud", "unpack_points"]
