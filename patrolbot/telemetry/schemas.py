"""JSON schemas (draft 2020-12) for every telemetry record, keyed by schema name.

Foxglove well-known names copy the field layout Foxglove documents for its JSON schemas, so a
log opens in Foxglove as is; everything else is `patrolbot.*`.

The schemas keep to what Foxglove-compatible viewers can read (Lichtblick, Foxglove Studio):
one `type` per field (no `anyOf`, no type lists, no `null`), arrays with an `items` schema, and
`properties` on every object, even a free-form one. A field that may be unknown is optional and
left out of the payload when it is unknown; no declared field carries null.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Any

DRAFT = "https://json-schema.org/draft/2020-12/schema"

NUM: dict[str, Any] = {"type": "number"}
INT: dict[str, Any] = {"type": "integer"}
STR: dict[str, Any] = {"type": "string"}
BOOL: dict[str, Any] = {"type": "boolean"}
FREE_OBJ: dict[str, Any] = {"type": "object", "properties": {}}  # any keys; `properties` for the viewers
HEX: dict[str, Any] = {"type": "string", "pattern": "^[0-9a-f]*$"}


_TABLE2_KEYS = ("max_xe_m", "rms_xe_m", "max_ye_m", "rms_ye_m", "max_theta_e_deg", "rms_theta_e_rad",
                "convergence_s")


def _obj(props: dict[str, Any], optional: tuple[str, ...] = (), extra: bool = False) -> dict[str, Any]:
    return {
        "type": "object",
        "properties": props,
        "required": [k for k in props if k not in optional],
        "additionalProperties": extra,
    }


TIME = _obj({
    "sec": {"type": "integer", "minimum": 0},
    "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
})
VEC3 = _obj({"x": NUM, "y": NUM, "z": NUM})
QUAT = _obj({"x": NUM, "y": NUM, "z": NUM, "w": NUM})
POSE = _obj({"position": VEC3, "orientation": QUAT})
POSE2D = _obj({"x": NUM, "y": NUM, "theta": NUM})
FRAME_TRANSFORM = _obj(
    {"timestamp": TIME, "parent_frame_id": STR, "child_frame_id": STR, "translation": VEC3, "rotation": QUAT}
)

# the paper's Table II set; convergence_s is left out while the errors have not converged
TABLE2 = _obj({k: NUM for k in _TABLE2_KEYS}, optional=("convergence_s",))

COLOR = _obj({"r": NUM, "g": NUM, "b": NUM, "a": NUM})
DURATION = _obj({"sec": INT, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
ANY_LIST: dict[str, Any] = {"type": "array", "items": FREE_OBJ}
SCENE_ENTITY = _obj({
    "timestamp": TIME,
    "frame_id": STR,
    "id": STR,
    "lifetime": DURATION,  # 0 = until replaced
    "frame_locked": BOOL,
    "metadata": {"type": "array", "items": _obj({"key": STR, "value": STR})},
    "arrows": {"type": "array", "items": _obj({
        "pose": POSE, "shaft_length": NUM, "shaft_diameter": NUM, "head_length": NUM, "head_diameter": NUM,
        "color": COLOR})},
    "cubes": {"type": "array", "items": _obj({"pose": POSE, "size": VEC3, "color": COLOR})},
    "spheres": ANY_LIST,
    "cylinders": ANY_LIST,
    "lines": {"type": "array", "items": _obj({
        # Foxglove's LineType enum: 0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST
        "type": {"type": "integer", "enum": [0, 1, 2]}, "pose": POSE, "thickness": NUM,
        "scale_invariant": BOOL, "points": {"type": "array", "items": VEC3}, "color": COLOR,
        "colors": {"type": "array", "items": COLOR}, "indices": {"type": "array", "items": INT}})},
    "triangles": ANY_LIST,
    "texts": {"type": "array", "items": _obj({
        "pose": POSE, "billboard": BOOL, "font_size": NUM, "scale_invariant": BOOL, "color": COLOR,
        "text": STR})},
    "models": ANY_LIST,
})

# foxglove.PointCloud: points packed little-endian in `data` (base64 in JSON), one PackedElementField
# per value of a point; the type is Foxglove's NumericType enum (7 FLOAT32, 8 FLOAT64, ...)
PACKED_FIELD = _obj({"name": STR, "offset": {"type": "integer", "minimum": 0},
                     "type": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5, 6, 7, 8]}})
SONAR_READING = _obj({"index": {"type": "integer", "minimum": 0}, "range_m": NUM, "echo": BOOL,
                      "age_s": NUM, "x": NUM, "y": NUM, "heading": NUM})
# The driver's protective layer: what limited the speed (ProtectStatus.limit), and what it sees.
LIMIT: dict[str, Any] = {"type": "string", "enum": ["none", "slow", "stop", "bumper", "off"]}
_INTS: dict[str, Any] = {"type": "array", "items": INT}
PROTECTION = _obj(
    {"enabled": BOOL, "limit": LIMIT, "cause": STR, "latched": BOOL, "clearance_m": NUM, "wanted_m_s": NUM,
     "allowed_m_s": NUM, "ahead_m": NUM, "ahead_sonar": _INTS, "behind_m": NUM, "behind_sonar": _INTS},
    optional=("ahead_m", "ahead_sonar", "behind_m", "behind_sonar"),  # no echo that way: left out
)
RUN_PROTECTION = _obj(
    {"enabled": BOOL, "clearance_m": NUM, "limited_cycles": INT, "stopped_cycles": INT, "closest_m": NUM,
     "first": STR, "last": STR, "waits": INT, "waited_s": NUM},
    optional=("closest_m", "first", "last"),  # nothing seen / nothing limited: left out
)

_BODIES: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": _obj({"timestamp": TIME, "frame_id": STR, "pose": POSE}),
    "foxglove.FrameTransforms": _obj({"transforms": {"type": "array", "items": FRAME_TRANSFORM}}),
    "foxglove.PosesInFrame": _obj({"timestamp": TIME, "frame_id": STR, "poses": {"type": "array",
                                                                                "items": POSE}}),
    "foxglove.SceneUpdate": _obj({
        # deletion type: Foxglove's enum, 0 MATCHING_ID, 1 ALL
        "deletions": {"type": "array", "items": _obj({"timestamp": TIME, "type": {"type": "integer",
                                                                                 "enum": [0, 1]},
                                                      "id": STR})},
        "entities": {"type": "array", "items": SCENE_ENTITY},
    }),
    "foxglove.PointCloud": _obj({
        "timestamp": TIME, "frame_id": STR, "pose": POSE, "point_stride": {"type": "integer", "minimum": 0},
        "fields": {"type": "array", "items": PACKED_FIELD},
        "data": {"type": "string", "contentEncoding": "base64"},
    }),
    "foxglove.Log": _obj(
        {
            "timestamp": TIME,
            # Foxglove's LogLevel enum: 0 UNKNOWN, 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL
            "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5]},
            "message": STR,
            "name": STR,
            "file": STR,
            "line": {"type": "integer", "minimum": 0},
        }
    ),
    "patrolbot.Odometry": _obj(
        {
            "timestamp": TIME,
            "frame_id": STR,
            "body_frame_id": STR,
            "pose": POSE2D,
            "v": NUM,
            "omega": NUM,
            "pose_source": STR,
            "encoder_pose": POSE2D,
        },
        optional=("encoder_pose",),
    ),
    "patrolbot.Wheels": _obj(
        {
            "timestamp": TIME,
            "left_vel": NUM,
            "right_vel": NUM,
            "left_ticks": INT,
            "right_ticks": INT,
            "left_stall": BOOL,
            "right_stall": BOOL,
            "front_bumpers": {"type": "array", "items": BOOL},
            "rear_bumpers": {"type": "array", "items": BOOL},
        },
        optional=("left_ticks", "right_ticks"),
    ),
    "patrolbot.Battery": _obj(
        {"timestamp": TIME, "voltage": NUM, "state_of_charge": NUM, "charge_state": INT},
        optional=("state_of_charge", "charge_state"),
    ),
    "patrolbot.Sonar": _obj(
        {"timestamp": TIME, "frame_id": STR, "min_range_m": NUM, "max_range_m": NUM,
         "readings": {"type": "array", "items": SONAR_READING}}
    ),
    "patrolbot.Sip": _obj(
        {"timestamp": TIME, "ptype": INT, "fields": FREE_OBJ, "hex": HEX}
    ),
    "patrolbot.LinkHealth": _obj(
        {"timestamp": TIME, "state": STR, "counters": {"type": "object", "properties": {},
                                                         "additionalProperties": NUM},
         "protection": PROTECTION},
        optional=("protection",),
    ),
    "patrolbot.RobotInfo": _obj(
        {
            "timestamp": TIME,
            "robot_id": STR,
            "identity": FREE_OBJ,
            "config": FREE_OBJ,
            "params": FREE_OBJ,
            "versions": {"type": "object", "properties": {}, "additionalProperties": STR},
        },
        optional=("config",),  # left out when the robot sent no CONFIG packet
    ),
    "patrolbot.Reference": _obj(
        {"timestamp": TIME, "t": NUM, "x": NUM, "y": NUM, "theta": NUM, "v": NUM, "omega": NUM}
    ),
    "patrolbot.TrackingError": _obj({"timestamp": TIME, "xe": NUM, "ye": NUM, "theta_e": NUM}),
    "patrolbot.SlidingSurfaces": _obj({"timestamp": TIME, "s1": NUM, "s2": NUM}),
    "patrolbot.ControlCommand": _obj(
        {
            "timestamp": TIME,
            "v": NUM,
            "omega": NUM,
            "left_vel": NUM,
            "right_vel": NUM,
            "a_v": NUM,
            "a_omega": NUM,
            "limit": LIMIT,
            "limit_cause": STR,
            "v_sent": NUM,
        }
    ),
    "patrolbot.LoopTiming": _obj(
        {
            "timestamp": TIME,
            "period_s": NUM,
            "late": {"type": "integer", "minimum": 0},
            "missed": {"type": "integer", "minimum": 0},
            "sip_to_command_s": NUM,
        },
        optional=("sip_to_command_s",),
    ),
    "patrolbot.TrajectoryProgress": _obj(
        {
            "timestamp": TIME,
            "name": STR,
            "label": STR,
            "controller": STR,
            "duration_s": NUM,
            "settle_s": NUM,
            "length_m": NUM,
            "t": NUM,
            "percent": NUM,
            "reference_distance_m": NUM,
            "distance_m": NUM,
            "state": {"type": "string", "enum": ["running", "settling", "finished"]},
            "metrics": TABLE2,  # the errors so far; at the end, the run's own figures
            "truth_metrics": TABLE2,  # at the end, on the emulator
            "aborted": BOOL,  # at the end
            "reason": STR,  # at the end, when there is one
        },
        optional=("metrics", "truth_metrics", "aborted", "reason"),
    ),
    "patrolbot.SimTruth": _obj(
        {"timestamp": TIME, "sim_time_s": NUM, "x": NUM, "y": NUM, "theta": NUM, "v": NUM, "omega": NUM,
         "map": _obj({"x": NUM, "y": NUM, "theta": NUM})},
        optional=("map",),
    ),
    "patrolbot.RunSummary": _obj(
        {
            "timestamp": TIME,
            "metrics": TABLE2,
            "truth_metrics": TABLE2,
            "aborted": BOOL,
            "reason": STR,
            "protection": RUN_PROTECTION,
        },
        optional=("truth_metrics", "reason", "protection"),  # protection: not in older logs
        extra=True,  # the rest of `patrolbot run --json` (cycles, timing, controller, ...), as it is
    ),
    "patrolbot.Command": _obj(
        {
            "timestamp": TIME,
            "name": STR,
            "payload": STR,  # what the sender put, as JSON text, kept for audit
            "accepted": BOOL,
            "reason": STR,
        },
        optional=("reason",),
    ),
}


def schema(name: str) -> dict[str, Any]:
    """The full JSON schema for `name` (KeyError if unknown)."""
    body = _BODIES[name]
    return {"$schema": DRAFT, "title": name, **body}


@cache
def schema_bytes(name: str) -> bytes:
    """The schema as the bytes stored in MCAP schema records."""
    return json.dumps(schema(name), separators=(",", ":"), sort_keys=True).encode()


SCHEMA_NAMES: tuple[str, ...] = tuple(_BODIES)
