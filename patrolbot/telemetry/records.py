"""Telemetry records: one JSON payload, its schema name and topic, identical on Zenoh and in MCAP.

Builders take plain values (floats, ints, dicts) and return payload dicts; `make_record` turns a
payload into the bytes that every sink writes. Units are SI (m, rad, s, m/s, rad/s, V). A value
that is unknown (None) is left out of the payload rather than written as null: the schemas give
every field one type, which is what Foxglove-compatible viewers can read.

The bytes are compact JSON from orjson (about ten times the standard library's speed on these
payloads: patrolbot bench codec); what orjson does not take (int keys, ints past 64 bits, numpy
scalars) goes through the standard encoder. Either way NaN and infinities are refused, as JSON
has no spelling for them (orjson alone would write null).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import time
from dataclasses import dataclass
from typing import Any

import orjson

from ..params import Body, Identity

ROOT = "patrolbot"
ROBOT_ID_RE = re.compile(r"^[a-z0-9_-]+$")

# stream (key suffix after patrolbot/<robot>/) -> schema name
STREAMS: dict[str, str] = {
    "state/pose": "foxglove.PoseInFrame",
    "state/odom": "patrolbot.Odometry",
    "state/wheels": "patrolbot.Wheels",
    "state/battery": "patrolbot.Battery",
    "state/sip": "patrolbot.Sip",
    "state/link": "patrolbot.LinkHealth",
    "state/info": "patrolbot.RobotInfo",
    "state/tf": "foxglove.FrameTransforms",
    "state/sonar": "patrolbot.Sonar",  # every SIP with sonar readings (telemetry.sensors)
    "state/map_tf": "foxglove.FrameTransforms",  # map -> odom, where the robot's map pose is known
    "control/reference": "patrolbot.Reference",
    "control/error": "patrolbot.TrackingError",
    "control/surfaces": "patrolbot.SlidingSurfaces",
    "control/command": "patrolbot.ControlCommand",
    "control/timing": "patrolbot.LoopTiming",
    "control/summary": "patrolbot.RunSummary",  # once, at the end of a run: the run --json object
    "control/trajectory": "patrolbot.TrajectoryProgress",  # 1 Hz during a run: what is tracked, how far
    "sim/truth": "patrolbot.SimTruth",
    "log": "foxglove.Log",
    # the 3D scene (telemetry.viz derives them from the streams above; in MCAP and on Zenoh too)
    "viz/reference_path": "foxglove.PosesInFrame",
    "viz/actual_path": "foxglove.PosesInFrame",
    "viz/truth_path": "foxglove.PosesInFrame",
    "viz/reference_point": "foxglove.PoseInFrame",
    "viz/truth": "foxglove.PoseInFrame",
    "viz/robot": "foxglove.SceneUpdate",
    # the robot's world (telemetry.sensors, telemetry.mapview): built with the records they show
    "viz/sonar": "foxglove.PointCloud",
    "viz/bumpers": "foxglove.SceneUpdate",
    "viz/map": "foxglove.SceneUpdate",
    "viz/map_points": "foxglove.PointCloud",
}
COMMAND_SCHEMA = "patrolbot.Command"  # every cmd/<name> stream
_DUMPS = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


@dataclass(frozen=True, slots=True)
class Record:
    """One telemetry message: the same bytes go to every sink, on the same topic."""

    topic: str
    schema_name: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int

    def payload(self) -> Any:
        """The decoded JSON payload (for tests and tools; sinks use `data`)."""
        return orjson.loads(self.data)


# Record's frozen __init__ stores each field through object.__setattr__; the hot path (a dozen
# records per control cycle) builds a twin with the same slots and re-classes it (same object).
_RecordSlots = dataclasses.make_dataclass(
    "_RecordSlots", [f.name for f in dataclasses.fields(Record)], slots=True, eq=False, repr=False,
    match_args=False)
assert _RecordSlots.__slots__ == Record.__slots__  # type: ignore[attr-defined]


def new_record(topic: str, schema_name: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> Record:
    """Record(topic, schema_name, data, log_time_ns, publish_time_ns), built faster."""
    r = _RecordSlots(topic, schema_name, data, log_time_ns, publish_time_ns)
    r.__class__ = Record
    return r


def check_robot_id(robot_id: str) -> str:
    """Robot ids become key-expression chunks: lower-case letters, digits, '_' and '-' only."""
    if not ROBOT_ID_RE.match(robot_id):
        raise ValueError(f"robot id {robot_id!r} must match [a-z0-9_-]+")
    return robot_id


def topic(robot_id: str, stream: str) -> str:
    """`patrolbot/<robot>/<stream>`: the Zenoh key and the MCAP topic."""
    return f"{ROOT}/{robot_id}/{stream}"


def schema_for_stream(stream: str) -> str:
    """Schema name of a stream (ValueError for a stream nobody declared)."""
    name = STREAMS.get(stream)
    if name is not None:
        return name
    if stream.startswith("cmd/") and len(stream) > 4:
        return COMMAND_SCHEMA
    raise ValueError(f"unknown telemetry stream {stream!r}")


def is_command_topic(topic_name: str) -> bool:
    """True for `<root>/<robot>/cmd/**` and `srv/**`: audit only, never replayed."""
    parts = topic_name.split("/", 3)
    return len(parts) >= 3 and parts[2] in ("cmd", "srv")


def encode(payload: dict[str, Any]) -> bytes:
    """Compact JSON bytes (NaN/inf are refused with a ValueError: they are not JSON)."""
    try:
        data = orjson.dumps(payload)
    except TypeError:  # (orjson.JSONEncodeError) a value orjson does not take: the standard rules
        return _DUMPS(payload).encode()
    if b"null" in data and _non_finite(payload):  # orjson writes NaN and infinities as null
        raise ValueError("Out of range float values are not JSON compliant")
    return data


def _non_finite(obj: Any) -> bool:
    """True if a float in `obj` (dicts, lists, tuples, nested) is NaN or infinite."""
    t = type(obj)
    if t is float:
        return not math.isfinite(obj)
    if t is dict:
        return any(_non_finite(v) for v in obj.values() if type(v) is not int and type(v) is not str)
    if t is list or t is tuple:
        return any(_non_finite(v) for v in obj)
    return False


def make_record(robot_id: str, stream: str, payload: dict[str, Any], t_ns: int | None = None,
                publish_time_ns: int | None = None) -> Record:
    """Build a record once; `t_ns` is the log (host) time, default now."""
    if t_ns is None:
        t_ns = time.time_ns()
    return Record(topic(robot_id, stream), schema_for_stream(stream), encode(payload), t_ns,
                  t_ns if publish_time_ns is None else publish_time_ns)


# ---- builders: plain values in, payload dicts out --------------------------------------------

def stamp(t_ns: int) -> dict[str, int]:
    """Foxglove time `{sec, nsec}` from nanoseconds."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _quat(theta: float) -> dict[str, float]:
    # planar rotation about z
    h = 0.5 * theta
    return {"x": 0.0, "y": 0.0, "z": math.sin(h), "w": math.cos(h)}


def _pose2d(p: tuple[float, float, float]) -> dict[str, float]:
    return {"x": float(p[0]), "y": float(p[1]), "theta": float(p[2])}


def pose(t_ns: int, x: float, y: float, theta: float, frame_id: str = "odom",
         z: float = 0.0) -> dict[str, Any]:
    """foxglove.PoseInFrame of the robot in `frame_id` (`z` lifts a marker drawn in the 3D scene)."""
    return {
        "timestamp": stamp(t_ns),
        "frame_id": frame_id,
        "pose": {"position": {"x": float(x), "y": float(y), "z": float(z)}, "orientation": _quat(theta)},
    }


def transforms(t_ns: int, x: float, y: float, theta: float, parent: str = "odom",
               child: str = "base_link") -> dict[str, Any]:
    """foxglove.FrameTransforms with the single transform parent -> child."""
    return {"transforms": [{
        "timestamp": stamp(t_ns), "parent_frame_id": parent, "child_frame_id": child,
        "translation": {"x": float(x), "y": float(y), "z": 0.0}, "rotation": _quat(theta),
    }]}


def odometry(t_ns: int, x: float, y: float, theta: float, v: float, omega: float,
             pose_source: str = "sip", encoder_pose: tuple[float, float, float] | None = None,
             frame_id: str = "odom", body_frame_id: str = "base_link") -> dict[str, Any]:
    """patrolbot.Odometry: pose, velocities, which pose is used and the encoder-integrated pose
    (left out when there is none)."""
    out = {
        "timestamp": stamp(t_ns), "frame_id": frame_id, "body_frame_id": body_frame_id,
        "pose": {"x": float(x), "y": float(y), "theta": float(theta)},
        "v": float(v), "omega": float(omega), "pose_source": pose_source,
    }
    if encoder_pose is not None:
        out["encoder_pose"] = _pose2d(encoder_pose)
    return out


def wheels(t_ns: int, left_vel: float, right_vel: float, left_ticks: int | None = None,
           right_ticks: int | None = None, left_stall: bool = False,
           right_stall: bool = False, front_bumpers: tuple[bool, ...] | list[bool] = (),
           rear_bumpers: tuple[bool, ...] | list[bool] = ()) -> dict[str, Any]:
    """patrolbot.Wheels: measured wheel speeds (m/s), encoder ticks (when known), stall flags, and
    the bump rings' segments (True: pressed; front segment 0 is the leftmost, rear 0 the right-hand
    end)."""
    out: dict[str, Any] = {"timestamp": stamp(t_ns), "left_vel": float(left_vel),
                           "right_vel": float(right_vel)}
    if left_ticks is not None:
        out["left_ticks"] = int(left_ticks)
    if right_ticks is not None:
        out["right_ticks"] = int(right_ticks)
    out["left_stall"], out["right_stall"] = bool(left_stall), bool(right_stall)
    out["front_bumpers"] = [bool(b) for b in front_bumpers]
    out["rear_bumpers"] = [bool(b) for b in rear_bumpers]
    return out


def battery(t_ns: int, voltage: float, state_of_charge: float | None = None,
            charge_state: int | None = None) -> dict[str, Any]:
    """patrolbot.Battery (state of charge and charge state when the robot reports them)."""
    out: dict[str, Any] = {"timestamp": stamp(t_ns), "voltage": float(voltage)}
    if state_of_charge is not None:
        out["state_of_charge"] = float(state_of_charge)
    if charge_state is not None:
        out["charge_state"] = int(charge_state)
    return out


def sip(t_ns: int, ptype: int, fields: dict[str, Any], raw: bytes) -> dict[str, Any]:
    """patrolbot.Sip: the decoded fields and the raw packet body as hex."""
    return {"timestamp": stamp(t_ns), "ptype": int(ptype), "fields": fields, "hex": raw.hex()}


def link(t_ns: int, state: str, counters: dict[str, float],
         protection: dict[str, Any] | None = None) -> dict[str, Any]:
    """patrolbot.LinkHealth: link state and numeric health counters; with `protection`, what the
    driver's protective layer sees and decided (`ProtectStatus.as_dict()`)."""
    out: dict[str, Any] = {"timestamp": stamp(t_ns), "state": state, "counters": counters}
    if protection is not None:
        out["protection"] = protection
    return out


def info(t_ns: int, robot_id: str, identity: dict[str, Any], params: dict[str, Any],
         config: dict[str, Any] | None = None, versions: dict[str, str] | None = None) -> dict[str, Any]:
    """patrolbot.RobotInfo: identity, CONFIG packet fields (when there are), parameters, versions."""
    out = {"timestamp": stamp(t_ns), "robot_id": robot_id, "identity": identity, "params": params,
           "versions": versions or {}}
    if config is not None:
        out["config"] = config
    return out


def reference(t_ns: int, t: float, x: float, y: float, theta: float, v: float,
              omega: float) -> dict[str, Any]:
    """patrolbot.Reference: the desired pose and velocities at trajectory time t (s)."""
    return {"timestamp": stamp(t_ns), "t": float(t), "x": float(x), "y": float(y), "theta": float(theta),
            "v": float(v), "omega": float(omega)}


def tracking_error(t_ns: int, xe: float, ye: float, theta_e: float) -> dict[str, Any]:
    """patrolbot.TrackingError in the robot frame."""
    return {"timestamp": stamp(t_ns), "xe": float(xe), "ye": float(ye), "theta_e": float(theta_e)}


def surfaces(t_ns: int, s1: float, s2: float) -> dict[str, Any]:
    """patrolbot.SlidingSurfaces."""
    return {"timestamp": stamp(t_ns), "s1": float(s1), "s2": float(s2)}


def command(t_ns: int, v: float, omega: float, left_vel: float, right_vel: float,
            a_v: float = 0.0, a_omega: float = 0.0, limit: str = "none", limit_cause: str = "",
            v_sent: float | None = None) -> dict[str, Any]:
    """patrolbot.ControlCommand: what the controller asked for, and what the protective layer let
    out: `limit` (none, slow, stop, bumper, off), its cause, and the forward speed sent (m/s)."""
    return {"timestamp": stamp(t_ns), "v": float(v), "omega": float(omega), "left_vel": float(left_vel),
            "right_vel": float(right_vel), "a_v": float(a_v), "a_omega": float(a_omega), "limit": limit,
            "limit_cause": limit_cause, "v_sent": float(v if v_sent is None else v_sent)}


def timing(t_ns: int, period_s: float, late: int = 0, missed: int = 0,
           sip_to_command_s: float | None = None) -> dict[str, Any]:
    """patrolbot.LoopTiming (`sip_to_command_s` when known)."""
    out = {"timestamp": stamp(t_ns), "period_s": float(period_s), "late": int(late), "missed": int(missed)}
    if sip_to_command_s is not None:
        out["sip_to_command_s"] = float(sip_to_command_s)
    return out


def table2(metrics: dict[str, Any]) -> dict[str, Any]:
    """A Table II metrics dict as the schemas have it: unknown figures (None) left out."""
    return {k: v for k, v in metrics.items() if v is not None}


def run_summary(t_ns: int, result: dict[str, Any]) -> dict[str, Any]:
    """patrolbot.RunSummary: the `patrolbot run --json` object, once at the end of a run; of the
    fields the schema declares, the unknown ones (truth_metrics, reason, convergence_s) are left out."""
    out = {"timestamp": stamp(t_ns), **result}
    for key in ("metrics", "truth_metrics"):
        if isinstance(out.get(key), dict):
            out[key] = table2(out[key])
    for key in ("truth_metrics", "reason"):
        if key in out and out[key] is None:
            del out[key]
    return out


def sim_truth(t_ns: int, sim_time_s: float, x: float, y: float, theta: float, v: float,
              omega: float, map_pose: tuple[float, float, float] | None = None) -> dict[str, Any]:
    """patrolbot.SimTruth: the emulator's ground-truth pose; `map` (the pose in the emulator's map)
    only when it runs in one."""
    out = {"timestamp": stamp(t_ns), "sim_time_s": float(sim_time_s), "x": float(x), "y": float(y),
           "theta": float(theta), "v": float(v), "omega": float(omega)}
    if map_pose is not None:
        out["map"] = {"x": float(map_pose[0]), "y": float(map_pose[1]), "theta": float(map_pose[2])}
    return out


LOG_LEVELS = {"DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "CRITICAL": 5, "FATAL": 5}


def log(t_ns: int, level: int | str, message: str, name: str = "patrolbot", file: str = "",
        line: int = 0) -> dict[str, Any]:
    """foxglove.Log; `level` is Foxglove's int or a logging level name."""
    lvl = LOG_LEVELS.get(level.upper(), 0) if isinstance(level, str) else int(level)
    return {"timestamp": stamp(t_ns), "level": lvl, "message": message, "name": name, "file": file,
            "line": int(line)}


def command_received(t_ns: int, name: str, payload: Any, accepted: bool,
                     reason: str | None = None) -> dict[str, Any]:
    """patrolbot.Command: a command as received, for the audit trail (stream `cmd/<name>`); the
    payload (any JSON value, or the text that was not JSON) is kept as compact JSON text."""
    text = json.dumps(payload, separators=(",", ":"), ensure_ascii=False, default=str)
    out = {"timestamp": stamp(t_ns), "name": name, "payload": text, "accepted": bool(accepted)}
    if reason is not None:
        out["reason"] = reason
    return out


# ---- the 3D scene (foxglove.PosesInFrame, foxglove.SceneUpdate) and run progress ------------

@dataclass(frozen=True)
class RobotBody:
    """The body the 3D scene draws, m, about the centre of rotation (x forward): a box of the model's
    RobotLength x RobotWidth x height, `x_offset` ahead of the centre (front and rear differ), its
    footprint polygon, and the model's name."""

    length: float
    width: float
    height: float
    x_offset: float = 0.0
    footprint: tuple[tuple[float, float], ...] = ()
    model: str = ""

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> RobotBody | None:
        """From a parameter set as state/info carries it (`params`: body, identity); None when it
        carries no usable body."""
        body, ident = params.get("body"), params.get("identity") or {}
        if not isinstance(body, dict) or not isinstance(ident, dict):
            return None
        try:
            length, width = float(body["length_mm"]) / 1000.0, float(body["width_mm"]) / 1000.0
            height = float(body.get("height_mm") or ROBOT_BODY.height * 1000.0) / 1000.0
            front, rear = float(body["length_front_mm"]), float(body["length_rear_mm"])
            poly = tuple((float(x) / 1000.0, float(y) / 1000.0) for x, y in body.get("polygon_mm") or ())
        except (KeyError, TypeError, ValueError):
            return None
        if not all(math.isfinite(v) and v > 0 for v in (length, width, height)):
            return None
        model = f"{ident.get('name')} ({ident.get('subclass')})" if ident.get("name") else ""
        return cls(length, width, height, (front - rear) / 2000.0, poly, model)


def _default_body() -> RobotBody:
    b, ident = Body(), Identity()
    return RobotBody(b.length_mm / 1000.0, b.width_mm / 1000.0, b.height_mm / 1000.0,
                     (b.length_front_mm - b.length_rear_mm) / 2000.0, b.polygon_m,
                     f"{ident.name} ({ident.subclass})")


# The PatrolBot's (the parameter defaults: ARIA's 510 x 425 mm, AMRISim's 0.38 m and octagon),
# until the robot's state/info names its own.
ROBOT_BODY = _default_body()
ROBOT_BODY_M = (ROBOT_BODY.length, ROBOT_BODY.width, ROBOT_BODY.height)  # length x width x height (m)

# The scene seen from above (the layout's top-down camera): every marker is drawn above the
# translucent body, the higher ones shorter so that coinciding arrows all show.
HEADING_LIFT_M = 0.02  # the body's heading arrow (the measured pose), this far above its top
HEADING_BEYOND_M = 0.25  # ... and reaching this far past its front
LABEL_SIDE_M = 0.25  # the robot id, this far left of the body (clear of the arrows ahead of it)
DRIVEN_RGB = (0.902, 0.494, 0.133)  # the driven path's orange (the layout's #e67e22)
LABEL_RGB = (0.204, 0.596, 0.859)  # a mid blue: readable on the viewer's dark and light backgrounds


def pose3d(x: float, y: float, theta: float) -> dict[str, Any]:
    """A foxglove Pose (position + orientation) of a planar pose."""
    return {"position": {"x": float(x), "y": float(y), "z": 0.0}, "orientation": _quat(theta)}


def poses_in_frame(t_ns: int, poses: list[dict[str, Any]], frame_id: str = "odom") -> dict[str, Any]:
    """foxglove.PosesInFrame: `poses` are `pose3d(...)` dicts (a path the 3D panel draws as a line)."""
    return {"timestamp": stamp(t_ns), "frame_id": frame_id, "poses": poses}


def color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    """A foxglove Color, channels 0..1."""
    return {"r": float(r), "g": float(g), "b": float(b), "a": float(a)}


def robot_scene(t_ns: int, body: RobotBody | tuple[float, float, float] = ROBOT_BODY,
                frame_id: str = "base_link", label: str = "") -> dict[str, Any]:
    """foxglove.SceneUpdate: entity `body` locked to base_link: the model's box to scale (ahead of the
    centre of rotation by its front/rear split), its footprint outlined on the floor, a heading arrow
    on top (the measured pose) and the robot id beside it."""
    b = body if isinstance(body, RobotBody) else RobotBody(float(body[0]), float(body[1]), float(body[2]))
    length, width, height = b.length, b.width, b.height
    ident = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    head, above = 0.12, height + HEADING_LIFT_M
    meta = [{"key": "size_m", "value": f"{length} x {width} x {height}"}]
    if b.model:
        meta.append({"key": "model", "value": b.model})
    lines = ([{"type": 1, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.005}, "orientation": ident},
               "thickness": 0.02, "scale_invariant": False,
               "points": [{"x": x, "y": y, "z": 0.0} for x, y in b.footprint],
               "color": color(1.0, 1.0, 1.0, 0.9), "colors": [], "indices": []}] if b.footprint else [])
    entity = {
        "timestamp": stamp(t_ns), "frame_id": frame_id, "id": "body", "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": True, "metadata": meta,
        "arrows": [{"pose": {"position": {"x": 0.0, "y": 0.0, "z": above}, "orientation": ident},
                    "shaft_length": b.x_offset + length / 2 + HEADING_BEYOND_M - head, "shaft_diameter": 0.05,
                    "head_length": head, "head_diameter": 0.12, "color": color(*DRIVEN_RGB, 1.0)}],
        "cubes": [{"pose": {"position": {"x": b.x_offset, "y": 0.0, "z": height / 2}, "orientation": ident},
                   "size": {"x": length, "y": width, "z": height}, "color": color(0.16, 0.5, 0.73, 0.8)}],
        "spheres": [], "cylinders": [], "lines": lines, "triangles": [],
        "texts": ([{"pose": {"position": {"x": 0.0, "y": width / 2 + LABEL_SIDE_M, "z": above},
                             "orientation": ident},
                    "billboard": True, "font_size": 16.0, "scale_invariant": True,
                    "color": color(*LABEL_RGB, 1.0), "text": label}] if label else []),
        "models": [],
    }
    return {"deletions": [], "entities": [entity]}


def trajectory_progress(t_ns: int, name: str, label: str, controller: str, duration_s: float,
                        settle_s: float, length_m: float, t: float, reference_distance_m: float,
                        distance_m: float, state: str = "running", *, metrics: dict[str, Any] | None = None,
                        truth_metrics: dict[str, Any] | None = None, aborted: bool | None = None,
                        reason: str | None = None) -> dict[str, Any]:
    """patrolbot.TrajectoryProgress: what is tracked, how far along it the run is, the errors so far.

    `percent` is of the reference's duration (100 once it ends; `state` is then "settling");
    `state`: running | settling | finished. `metrics` (Table II keys) are the errors so far, and in
    the last record the run's own figures, with `truth_metrics`, `aborted` and `reason` when known.
    """
    percent = 100.0 if duration_s <= 0 else max(0.0, min(100.0, 100.0 * t / duration_s))
    out: dict[str, Any] = {
        "timestamp": stamp(t_ns), "name": name, "label": label, "controller": controller,
        "duration_s": float(duration_s), "settle_s": float(settle_s), "length_m": float(length_m),
        "t": float(t), "percent": float(percent), "reference_distance_m": float(reference_distance_m),
        "distance_m": float(distance_m), "state": state}
    if metrics is not None:
        out["metrics"] = table2(metrics)
    if truth_metrics is not None:
        out["truth_metrics"] = table2(truth_metrics)
    if aborted is not None:
        out["aborted"] = bool(aborted)
    if reason is not None:
        out["reason"] = str(reason)
    return out
