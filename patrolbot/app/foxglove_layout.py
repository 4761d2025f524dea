"""The Foxglove layout for one robot: the 3D scene, the map, the tracking plots, battery, link, the run.

`layout(robot_id)` returns the document in the app's *exported* format (`configById` + `layout`
tree), the one Layouts → "Import from file…" loads in Foxglove and in Lichtblick;
`configs/foxglove/patrolbot.json` is `layout("emu0001")` and `patrolbot-live.json` is
`layout("emu0001", follow_s=LIVE_FOLLOW_S)` (a test keeps them equal). Topic names are baked in, so a robot
with another id needs its own file: `patrolbot foxglove-layout --robot ID --out FILE`.

The default layout works on a live view (`--foxglove`) and on an MCAP log alike, since both
carry the same topics and fields; its plots span everything received. `follow_s` makes the
plots follow the last seconds instead, for a live view only: a viewer that keeps such a sliding
x-axis where the panel was first drawn (Lichtblick 1.28 does, on a file) plots nothing from a
log. `layout_reads(doc)` lists every topic and field path a layout reads (for tests).
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

from ..telemetry.records import ROOT, check_robot_id

DEFAULT_ROBOT = "emu0001"  # the emulator's first robot; `patrolbot foxglove-layout --robot ID` for others
LIVE_FOLLOW_S = 30.0  # the shipped live-only layout's plot window (configs/foxglove/patrolbot-live.json)
_PLAIN_TOPIC = re.compile(r"^[A-Za-z0-9_/]+$")

# colours (RGB hex) per series
GREEN, ORANGE, GREY, RED, BLUE, PURPLE, TEAL, YELLOW = ("#2ecc71", "#e67e22", "#95a5a6", "#e74c3c",
                                                        "#3498db", "#9b59b6", "#1abc9c", "#f1c40f")


def _topic(robot_id: str, stream: str) -> str:
    return f"{ROOT}/{robot_id}/{stream}"


def message_path(topic: str, field: str) -> str:
    """`topic.field` in Foxglove's message-path syntax (a topic with other characters is quoted)."""
    t = topic if _PLAIN_TOPIC.match(topic) else json.dumps(topic)
    return f"{t}.{field}"


def _series(robot_id: str, stream: str, field: str, label: str, color: str) -> dict[str, Any]:
    return {"value": message_path(_topic(robot_id, stream), field), "label": label, "color": color,
            "enabled": True, "timestampMethod": "receiveTime"}


def _title(text: str) -> dict[str, str]:
    # the panel-title key: Foxglove and earlier Lichtblick releases read the first, later ones the second
    return {"foxglovePanelTitle": text, "lichtblickPanelTitle": text}


def _plot(title: str, series: list[dict[str, Any]], follow_s: float | None) -> dict[str, Any]:
    cfg = {**_title(title), "paths": series, "showLegend": True, "legendDisplay": "floating",
           "xAxisVal": "timestamp", "isSynced": True}
    if follow_s is not None:
        cfg["followingViewWidth"] = follow_s
    return cfg


def _raw(title: str, topic: str) -> dict[str, Any]:
    path = topic if _PLAIN_TOPIC.match(topic) else json.dumps(topic)
    return {**_title(title), "topicPath": path, "expansion": "all"}


def _split(first: Any, second: Any, direction: str, percent: float) -> dict[str, Any]:
    return {"first": first, "second": second, "direction": direction, "splitPercentage": percent}


def layout(robot_id: str = DEFAULT_ROBOT, follow_s: float | None = None) -> dict[str, Any]:
    """The PatrolBot layout for `robot_id` in Foxglove's exported-layout format; `follow_s`: the
    plots show the last `follow_s` seconds (a live view only; see the module docstring)."""
    rid = check_robot_id(robot_id)
    if follow_s is not None and not (math.isfinite(follow_s) and follow_s > 0):
        raise ValueError(f"the plots' time window must be > 0 s, not {follow_s}")

    def line(color: str, width: float = 0.03) -> dict[str, Any]:
        return {"visible": True, "type": "line", "lineWidth": width, "gradient": [color + "ff", color + "ff"]}

    def arrow(color: str, length: float) -> dict[str, Any]:
        # the markers are drawn above the body (telemetry.viz); the higher one shorter, so that
        # the robot's own heading arrow (orange, on the body), the reference and the truth all show
        return {"visible": True, "type": "arrow", "color": color + "ff", "arrowScale": [length, 0.05, 0.05]}

    scene = {
        **_title(f"{rid}: odom, grid 1 m; green reference, orange driven (arrow: the robot), grey truth"),
        "followTf": "base_link",
        "fixedFrame": "odom",
        "followMode": "follow-position",
        "cameraState": {"perspective": False, "distance": 8, "phi": 0, "thetaOffset": 0,
                        "targetOffset": [0, 0, 0]},
        # no frame labels: base_link's would sit on the robot's own label, odom's on the start
        "scene": {"transforms": {"showLabel": False, "axisScale": 0.5, "axisSize": 0.5}},
        "topics": {
            _topic(rid, "viz/reference_path"): line(GREEN),
            _topic(rid, "viz/actual_path"): line(ORANGE),
            _topic(rid, "viz/truth_path"): line(GREY, 0.02),
            _topic(rid, "viz/robot"): {"visible": True},
            _topic(rid, "viz/reference_point"): arrow(GREEN, 0.45),
            _topic(rid, "viz/truth"): arrow(GREY, 0.35),
            **world_topics(rid),
        },
        "layers": {"grid": {"layerId": "foxglove.Grid", "visible": True, "frameId": "odom", "size": 20,
                            "divisions": 20}},
    }
    def plot(title: str, series: list[dict[str, Any]]) -> dict[str, Any]:
        return _plot(title, series, follow_s)

    panels: dict[str, Any] = {
        "3D!scene": scene,
        "3D!map": map_scene(rid),
        "Plot!errors": plot("tracking errors (robot frame)", [
            _series(rid, "control/error", "xe", "xe [m]", RED),
            _series(rid, "control/error", "ye", "ye [m]", BLUE),
            _series(rid, "control/error", "theta_e", "θe [rad]", PURPLE)]),
        "Plot!v": plot("v [m/s]: desired / commanded / measured", [
            _series(rid, "control/reference", "v", "v desired [m/s]", GREEN),
            _series(rid, "control/command", "v", "v commanded [m/s]", ORANGE),
            _series(rid, "state/odom", "v", "v measured [m/s]", BLUE)]),
        "Plot!omega": plot("ω [rad/s]: desired / commanded / measured", [
            _series(rid, "control/reference", "omega", "ω desired [rad/s]", GREEN),
            _series(rid, "control/command", "omega", "ω commanded [rad/s]", ORANGE),
            _series(rid, "state/odom", "omega", "ω measured [rad/s]", BLUE)]),
        "Plot!surfaces": plot("sliding surfaces", [
            _series(rid, "control/surfaces", "s1", "s1", TEAL),
            _series(rid, "control/surfaces", "s2", "s2", YELLOW)]),
        "Plot!health": plot("battery [V] and SIP rate [Hz]", [
            _series(rid, "state/battery", "voltage", "battery [V]", YELLOW),
            _series(rid, "state/link", "counters.sip_rate_hz", "SIP rate [Hz]", TEAL),
            _series(rid, "state/link", "counters.checksum_errors", "checksum errors", RED)]),
        "RawMessages!link": _raw("link health", _topic(rid, "state/link")),
        "RawMessages!run": _raw("run: progress and errors so far; the result when it ends",
                                _topic(rid, "control/trajectory")),
    }
    tree = _split(
        _split(_split("3D!scene", "3D!map", "row", 50),
               _split("RawMessages!run", "RawMessages!link", "row", 55), "column", 70),
        _split("Plot!errors", _split("Plot!v", _split("Plot!omega", _split("Plot!surfaces", "Plot!health",
                                                                           "column", 50),
                                                      "column", 33), "column", 25), "column", 20),
        "row", 55)
    return {"configById": panels, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1},
            "layout": tree}


def world_topics(rid: str) -> dict[str, Any]:
    """The 3D settings of the robot's world: the map (walls, boxes, scan points), the sonar echoes
    coloured by range (red near, blue far), the bump rings."""
    return {
        _topic(rid, "viz/map"): {"visible": True},
        _topic(rid, "viz/map_points"): {"visible": True, "pointSize": 3, "pointShape": "square",
                                        "colorMode": "flat", "flatColor": "#bdc3c7ff"},
        _topic(rid, "viz/sonar"): {"visible": True, "pointSize": 8, "pointShape": "circle",
                                   "colorMode": "colormap", "colorField": "range", "colorMap": "turbo",
                                   "minValue": 0.1, "maxValue": 5.0},
        _topic(rid, "viz/bumpers"): {"visible": True},
    }


def map_scene(rid: str) -> dict[str, Any]:
    """A second 3D panel fixed in the frame `map`, seen from above: the map, the robot where its map
    pose puts it (state/map_tf), its sonar and bumpers, the path driven."""
    return {
        **_title(f"{rid}: map frame (grid 1 m): walls, scan points, sonar echoes, bumpers"),
        "followTf": "map",
        "fixedFrame": "map",
        "followMode": "follow-none",
        "cameraState": {"perspective": False, "distance": 25, "phi": 0, "thetaOffset": 0,
                        "targetOffset": [0, 0, 0]},
        "scene": {"transforms": {"showLabel": False, "axisScale": 0.5, "axisSize": 0.5}},
        "topics": {
            **world_topics(rid),
            _topic(rid, "viz/robot"): {"visible": True},
            _topic(rid, "viz/actual_path"): {"visible": True, "type": "line", "lineWidth": 0.03,
                                             "gradient": [ORANGE + "ff", ORANGE + "ff"]},
        },
        "layers": {"grid": {"layerId": "foxglove.Grid", "visible": True, "frameId": "map", "size": 40,
                            "divisions": 40}},
    }


def dumps(doc: dict[str, Any]) -> str:
    """The file's text (what `patrolbot foxglove-layout` writes and configs/foxglove/ ships)."""
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


# ---- reading a layout back (tests: every topic and field it names must be published) ----------

def split_path(path: str) -> tuple[str, list[str]]:
    """`topic.a.b` / `"quoted-topic".a.b` -> (topic, ["a", "b"])."""
    if path.startswith('"'):
        end = path.index('"', 1)
        topic, rest = json.loads(path[:end + 1]), path[end + 1:]
    else:
        topic, _, rest = path.partition(".")
        rest = "." + rest if rest else ""
    fields = [f for f in rest.split(".") if f] if rest else []
    return topic, fields


def _leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def layout_reads(doc: dict[str, Any]) -> dict[str, set[tuple[str, ...]]]:
    """{topic: {field path, ...}} for every panel in the tree (an empty tuple: the whole message)."""
    out: dict[str, set[tuple[str, ...]]] = {}
    for pid in _leaves(doc["layout"]):
        cfg = doc["configById"][pid]
        kind = pid.split("!", 1)[0]
        if kind == "3D":
            for topic, tcfg in cfg.get("topics", {}).items():
                if tcfg.get("visible"):
                    out.setdefault(topic, set()).add(())
        elif kind == "Plot":
            for s in cfg["paths"]:
                topic, fields = split_path(s["value"])
                out.setdefault(topic, set()).add(tuple(fields))
        elif kind in ("RawMessages", "Table"):
            topic, fields = split_path(cfg["topicPath"])
            out.setdefault(topic, set()).add(tuple(fields))
        else:
            raise ValueError(f"layout_reads: panel type {kind!r} is not known here")
    return out


__all__ = ["DEFAULT_ROBOT", "LIVE_FOLLOW_S", "dumps", "layout", "layout_reads", "message_path", "split_path"]
