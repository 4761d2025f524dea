"""Telemetry records -> ROS 2 messages: which topic, which type, which QoS, and the conversion.

`Translator.feed(record)` takes the JSON records every sink gets (`patrolbot/<robot>/<stream>`)
and returns `[(endpoint id, message), ...]`. It is shared by the live node (`node.Ros2Node`) and
the ROS 2 MCAP writer (`mcap_ros2.Ros2McapLogger`), so both carry exactly the same messages.
Units are REP 103 (m, rad, s, V) and frames REP 105 (odom -> base_link), as the records are.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from . import messages as m
from . import world
from .names import (
    PUBLISHER,
    QOS_CLOCK,
    QOS_DEFAULT,
    QOS_LATCHED,
    QOS_SENSOR_DATA,
    QOS_TF,
    SUBSCRIPTION,
    Qos,
    resolve,
)
from .options import Ros2Options


@dataclass(frozen=True)
class Endpoint:
    """One ROS 2 publisher or subscription of the node."""

    id: str
    name: str  # relative names go under the namespace
    type: str
    qos: Qos
    kind: str = PUBLISHER

    def fqn(self, namespace: str) -> str:
        return resolve(namespace, self.name)


ENDPOINTS: dict[str, Endpoint] = {e.id: e for e in (
    Endpoint("odom", "odom", m.ODOMETRY, QOS_DEFAULT),
    Endpoint("tf", "/tf", m.TF_MESSAGE, QOS_TF),
    Endpoint("tf_static", "/tf_static", m.TF_MESSAGE, QOS_LATCHED),
    Endpoint("battery_state", "battery_state", m.BATTERY_STATE, QOS_SENSOR_DATA),
    Endpoint("joint_states", "joint_states", m.JOINT_STATE, QOS_SENSOR_DATA),
    Endpoint("diagnostics", "/diagnostics", m.DIAGNOSTIC_ARRAY, QOS_DEFAULT),
    Endpoint("reference_path", "reference_path", m.PATH, QOS_LATCHED),
    Endpoint("tracking_error", "tracking_error", m.POSE_STAMPED, QOS_DEFAULT),
    Endpoint("ground_truth", "ground_truth", m.ODOMETRY, QOS_DEFAULT),
    Endpoint("clock", "/clock", m.CLOCK, QOS_CLOCK),  # replays only: the log's time
    Endpoint("footprint", "footprint", m.POLYGON_STAMPED, QOS_LATCHED),  # the model's, in base_link
    Endpoint("sonar", "sonar", m.POINT_CLOUD2, QOS_SENSOR_DATA),
    Endpoint("map", "/map", m.OCCUPANCY_GRID, QOS_LATCHED),  # as a map server's: latched, global
)}
DRIVER = ("odom", "tf", "tf_static", "battery_state", "joint_states", "diagnostics", "footprint", "sonar")
MAP = ("map",)  # where the robot is in a map (its records: viz/map, viz/map_points)
TRACKING = ("reference_path", "tracking_error")
TRUTH = ("ground_truth",)

# which records feed which endpoints (replay declares only what its log can fill)
STREAM_ENDPOINTS: dict[str, tuple[str, ...]] = {
    "state/odom": ("odom",), "state/tf": ("tf", "tf_static"), "state/wheels": ("joint_states",),
    "state/battery": ("battery_state",), "state/link": ("diagnostics",),
    "control/reference": ("reference_path", "tf"), "control/error": ("tracking_error",),
    "viz/reference_path": ("reference_path",), "sim/truth": ("ground_truth",), "state/info": ("footprint",),
    "state/sonar": ("sonar",), "state/map_tf": ("tf",), "viz/map": ("map",), "viz/map_points": ("map",),
}

CLOCK_PERIOD_NS = 10_000_000  # /clock at most every 10 ms of log time (100 Hz, as `ros2 bag play --clock`)
PATH_MIN_STEP_M = 0.05  # reference_path keeps a pose when it moved this far ...
PATH_MIN_TURN_RAD = math.radians(3.0)  # ... or turned this much since the last one kept
PATH_MAX_POSES = 20000  # beyond: every other pose is dropped (a 30-minute run at 10 Hz fits)
MAX_INTEGRATION_DT_S = 1.0

# ARCOS CHARGESTATE (arcos-protocol.md): 0 not charging, 1 bulk, 2 overcharge, 3 float, 4 balance
_CHARGE_STATUS = {0: m.BatteryState.POWER_SUPPLY_STATUS_DISCHARGING,
                  1: m.BatteryState.POWER_SUPPLY_STATUS_CHARGING,
                  2: m.BatteryState.POWER_SUPPLY_STATUS_CHARGING,
                  3: m.BatteryState.POWER_SUPPLY_STATUS_FULL,
                  4: m.BatteryState.POWER_SUPPLY_STATUS_CHARGING}
_LINK_LEVEL = {"connected": m.OK, "connecting": m.WARN, "lost": m.ERROR, "closed": m.ERROR}


def cmd_vel_endpoint(kind: str = "twist") -> Endpoint:
    """The cmd_vel subscription: geometry_msgs/Twist, or TwistStamped (`cmd_vel_type`)."""
    return Endpoint("cmd_vel", "cmd_vel", m.TWIST_STAMPED if kind == "twist_stamped" else m.TWIST,
                    QOS_DEFAULT, SUBSCRIPTION)


def endpoints_for_streams(streams: Iterable[str]) -> list[str]:
    """The publishers a set of record streams fills (in ENDPOINTS order)."""
    wanted = {e for s in streams for e in STREAM_ENDPOINTS.get(s, ())}
    return [e for e in ENDPOINTS if e in wanted]


def _stamp_ns(payload: dict[str, Any], fallback: int) -> int:
    ts = payload.get("timestamp")
    if isinstance(ts, dict) and "sec" in ts:
        return int(ts["sec"]) * 1_000_000_000 + int(ts.get("nsec", 0))
    return fallback


def _f(v: Any, default: float = float("nan")) -> float:
    return default if v is None else float(v)


class Translator:
    """Stateful record -> message conversion for one robot (one instance per sink)."""

    def __init__(self, options: Ros2Options, robot_id: str, *, endpoints: Iterable[str] = DRIVER,
                 truth_frame: str | None = None,
                 extra_status: Callable[[], dict[str, Any] | None] | None = None) -> None:
        self.o = options
        self.robot_id = robot_id
        self.namespace = options.namespace_for(robot_id)
        self.endpoints = [ENDPOINTS[e] for e in endpoints]
        self._on = {e.id for e in self.endpoints}
        self.truth_frame = truth_frame or options.truth_frame
        self.extra_status = extra_status  # e.g. the node's cmd_vel counters, in diagnostics
        self.diag_prefix = f"{self.namespace.strip('/')}/{options.node_name}".lstrip("/")
        self._pose_cov = m.covariance(options.pose_covariance)
        self._twist_cov = m.covariance(options.twist_covariance)
        self._truth_cov = m.covariance((0.0,) * 6)
        # what the robot info tells (defaults: the bundled PatrolBot parameters)
        self.wheel_radius_m = 0.095
        self.ticks_mm = 134.0
        self.battery_low_v: float | None = None
        self.hardware_id = robot_id
        self.model: dict[str, str] | None = None  # the model and its parameter file, for diagnostics
        # latest values, for diagnostics and integration
        self._sip_raw: bytes | None = None
        self._wheels: dict[str, Any] | None = None
        self._battery: dict[str, Any] | None = None
        self._last_diag_ns: int | None = None
        self._wheel_pos = [0.0, 0.0]
        self._wheel_t: int | None = None
        # the reference path of the current tracking run
        self._path: list[Any] = []
        self._path_last: tuple[float, float, float] | None = None
        self._path_tail: Any = None
        self._path_t: float | None = None
        self._last_path_pub_ns: int | None = None
        self._plan = False  # the whole planned path arrives as viz/reference_path (then it is used)
        self._clock_ns: int | None = None  # the last /clock sent (replays)
        self._map = world.MapGrid()

    # ---- the one entry point ----------------------------------------------------------------

    def feed(self, record: Any) -> list[tuple[str, Any]]:
        if "clock" in self._on:
            tick = self._tick(record.log_time_ns)
            out = self._feed(record)
            return tick + out if tick else out
        return self._feed(record)

    def _tick(self, t: int) -> list[tuple[str, Any]]:
        """/clock before the messages of a record when the log's time moved on (or jumped back: a
        replay loops)."""
        last = self._clock_ns
        if last is not None and 0 <= t - last < CLOCK_PERIOD_NS:
            return []
        self._clock_ns = t
        return [("clock", m.clock(t))]

    def _feed(self, record: Any) -> list[tuple[str, Any]]:
        parts = record.topic.split("/", 2)
        if len(parts) < 3:
            return []
        stream = parts[2]
        if stream == "state/sip":  # only diagnostics read it (its flags): decoded when they are due
            self._sip_raw = record.data
            return []
        if stream == "state/link":  # diagnostics at most once per period (record time)
            if not self._diagnostics_due(record.log_time_ns):
                return []
            self._last_diag_ns = record.log_time_ns
        handler = self._HANDLERS.get(stream)
        if handler is None:
            return []
        payload = json.loads(record.data)
        return handler(self, payload, _stamp_ns(payload, record.log_time_ns))

    def static_messages(self, t_ns: int) -> list[tuple[str, Any]]:
        """/tf_static: ONE message with every static transform (late joiners get it from the cache)."""
        if "tf_static" not in self._on or not (self.o.static_transforms or "sonar" in self._on):
            return []
        tfs = [m.transform(t_ns, s.parent, s.child, s.x, s.y, math.radians(s.yaw_deg), s.z)
               for s in self.o.static_transforms]
        sonar = self.o.sonar_frame
        if "sonar" in self._on and sonar != self.o.base_frame and \
                not any(s.child == sonar for s in self.o.static_transforms):
            # the sonar points are in the robot frame (as RosAria's): its frame is base_link's
            tfs.append(m.transform(t_ns, self.o.base_frame, sonar, 0.0, 0.0, 0.0))
        return [("tf_static", m.tf_message(tfs))] if tfs else []

    # ---- per stream -------------------------------------------------------------------------

    def _odom(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        if "odom" not in self._on:
            return []
        pose = p["pose"]
        return [("odom", m.odometry(t, self.o.odom_frame, self.o.base_frame, pose["x"], pose["y"],
                                    pose["theta"], p["v"], p["omega"], self._pose_cov, self._twist_cov))]

    def _tf(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        if "tf" not in self._on or not p.get("transforms"):
            return []
        tr = p["transforms"][0]
        q = tr["rotation"]
        theta = 2.0 * math.atan2(q["z"], q["w"])
        return [("tf", m.tf_message([m.transform(t, self.o.odom_frame, self.o.base_frame,
                                                 tr["translation"]["x"], tr["translation"]["y"], theta)]))]

    def _wheel_msg(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        self._wheels = p
        if "joint_states" not in self._on:
            return []
        r = self.wheel_radius_m
        vel = [p["left_vel"] / r, p["right_vel"] / r]
        lt, rt = p.get("left_ticks"), p.get("right_ticks")
        if lt is not None and rt is not None:  # encoder counts: the wheel angles themselves
            per_rad = self.ticks_mm * 1000.0 * r
            self._wheel_pos = [lt / per_rad, rt / per_rad]
        elif self._wheel_t is not None:  # no encoder packets: integrate the measured speeds
            dt = min(max((t - self._wheel_t) / 1e9, 0.0), MAX_INTEGRATION_DT_S)
            self._wheel_pos = [a + w * dt for a, w in zip(self._wheel_pos, vel)]
        self._wheel_t = t
        return [("joint_states", m.joint_state(t, self.o.base_frame, list(self.o.wheel_joints),
                                               list(self._wheel_pos), vel))]

    def _battery_msg(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        self._battery = p
        if "battery_state" not in self._on:
            return []
        soc = p.get("state_of_charge")
        charge = p.get("charge_state")
        status = _CHARGE_STATUS.get(charge, m.BatteryState.POWER_SUPPLY_STATUS_UNKNOWN) \
            if isinstance(charge, int) else m.BatteryState.POWER_SUPPLY_STATUS_UNKNOWN
        return [("battery_state", m.battery_state(
            t, self.o.base_frame, p["voltage"], float("nan") if soc is None else float(soc) / 100.0, status,
            m.BatteryState.POWER_SUPPLY_TECHNOLOGY_UNKNOWN, self.hardware_id))]

    def _info(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        ident = p.get("identity") or {}
        params = p.get("params") or {}
        radius = (params.get("physical") or {}).get("wheel_radius_m")
        if isinstance(radius, int | float) and radius > 0:
            self.wheel_radius_m = float(radius)
        ticks = ident.get("ticks_mm")
        if isinstance(ticks, int | float) and ticks > 0:
            self.ticks_mm = float(ticks)
        low = (params.get("firmware") or {}).get("battery_low_v")
        if isinstance(low, int | float):
            self.battery_low_v = float(low)
        serial = ident.get("serial")
        if isinstance(serial, str) and serial:
            self.hardware_id = serial
        who = params.get("identity") or {}
        src = params.get("sources") or {}
        body = params.get("body") or {}
        if who.get("name") and who.get("subclass"):
            self.model = {"model": f"{who['name']} ({who['subclass']})", "subclass": str(who["subclass"]),
                          "parameter_file": str(src.get("file") or src.get("generic") or "-")}
            if body.get("length_mm") and body.get("width_mm"):
                self.model["body_mm"] = f"{body['length_mm']:g} x {body['width_mm']:g}"
        poly = body.get("polygon_mm")
        if "footprint" not in self._on or not poly:
            return []
        try:
            points = [(float(x) / 1000.0, float(y) / 1000.0) for x, y in poly]
        except (TypeError, ValueError):
            return []
        return [("footprint", m.polygon_stamped(t, self.o.base_frame, points))]

    def _diagnostics_due(self, t: int) -> bool:
        if "diagnostics" not in self._on:
            return False
        last = self._last_diag_ns
        return last is None or not 0 <= t - last < int(self.o.diagnostics_period_s * 1e9)

    def _link(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        return [("diagnostics", m.diagnostic_array(t, self.diagnostics(p)))]

    def diagnostics(self, link: dict[str, Any]) -> list[Any]:
        """DiagnosticStatus list: link health, motors, e-stop, wheels, battery (+ the node's own)."""
        name, hw = self.diag_prefix, self.hardware_id
        state = str(link.get("state", "?"))
        counters = link.get("counters") or {}
        out = [m.diagnostic_status(_LINK_LEVEL.get(state, m.WARN), f"{name}: link", state, hw,
                                   {"state": state, **counters})]
        if self.model is not None:
            out.append(m.diagnostic_status(m.OK, f"{name}: robot", self.model["model"], hw, self.model))
        sip = (json.loads(self._sip_raw).get("fields") or None) if self._sip_raw is not None else None
        if sip is None or state != "connected":
            why = "no SIP yet" if sip is None else f"link {state}"
            for task in ("motors", "e-stop", "bumpers", "wheels"):
                out.append(m.diagnostic_status(m.STALE, f"{name}: {task}", why, hw, {}))
        else:
            flags = int(sip.get("flags") or 0)
            enabled, estop = bool(flags & 0x0001), bool(flags & 0x0020)
            out.append(m.diagnostic_status(m.OK if enabled else m.WARN, f"{name}: motors",
                                           "enabled" if enabled else "disabled", hw,
                                           {"motors_enabled": enabled, "flags": flags}))
            out.append(m.diagnostic_status(m.ERROR if estop else m.OK, f"{name}: e-stop",
                                           "pressed" if estop else "released", hw, {"estop_pressed": estop}))
            w = self._wheels or {}
            stalled = [side for side in ("left", "right") if w.get(f"{side}_stall")]
            out.append(world.bumper_status(w, name, hw))
            out.append(m.diagnostic_status(
                m.ERROR if stalled else m.OK, f"{name}: wheels",
                f"{' and '.join(stalled)} wheel stalled" if stalled else "turning freely", hw,
                {"left_stall": bool(w.get("left_stall")), "right_stall": bool(w.get("right_stall")),
                 "left_vel_m_s": _f(w.get("left_vel")), "right_vel_m_s": _f(w.get("right_vel"))}))
        b = self._battery
        if b is not None:
            v = float(b["voltage"])
            low = self.battery_low_v is not None and v < self.battery_low_v
            values = {"voltage_v": v, "state_of_charge_pct": b.get("state_of_charge"),
                      "charge_state": b.get("charge_state")}
            if self.battery_low_v is not None:
                values["low_v"] = self.battery_low_v
            out.append(m.diagnostic_status(m.WARN if low else m.OK, f"{name}: battery",
                                           f"{v:.1f} V{' (low)' if low else ''}", hw, values))
        extra = self.extra_status() if self.extra_status is not None else None
        if extra:
            level = m.WARN if extra.get("refused") or extra.get("malformed") else m.OK
            out.append(m.diagnostic_status(level, f"{name}: cmd_vel", "ROS 2 cmd_vel subscription", hw,
                                           extra))
        return out

    def _reference(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        out: list[tuple[str, Any]] = []
        x, y, th, tr = p["x"], p["y"], p["theta"], p["t"]
        if "tf" in self._on:
            out.append(("tf", m.tf_message([m.transform(t, self.o.odom_frame, self.o.reference_frame,
                                                        x, y, th)])))
        if "reference_path" not in self._on or self._plan:
            return out
        new_run = self._path_t is None or tr < self._path_t - 1e-9
        if new_run:  # first published a period in, so that a plan sent on this cycle comes first
            self._path, self._path_last, self._path_tail, self._last_path_pub_ns = [], None, None, t
        self._path_t = tr
        last = self._path_last
        self._path_tail = m.pose_stamped(t, self.o.odom_frame, x, y, th)
        if last is None or math.hypot(x - last[0], y - last[1]) >= PATH_MIN_STEP_M or \
                abs(math.remainder(th - last[2], math.tau)) >= PATH_MIN_TURN_RAD:
            self._path.append(self._path_tail)
            self._path_last = (x, y, th)
            if len(self._path) > PATH_MAX_POSES:
                self._path = self._path[::2]
        period = int(self.o.path_period_s * 1e9)
        if self._last_path_pub_ns is None or t - self._last_path_pub_ns >= period:
            out.append(self._path_message(t))
        return out

    def _path_message(self, t: int) -> tuple[str, Any]:
        """The poses kept so far, ending with the latest reference pose (kept or not)."""
        self._last_path_pub_ns = t
        poses = list(self._path)
        if self._path_tail is not None and (not poses or poses[-1] is not self._path_tail):
            poses.append(self._path_tail)
        return "reference_path", m.path(t, self.o.odom_frame, poses)

    def _planned_path(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        """The run's whole reference path (the scene's viz/reference_path, sent when a run starts and
        then at 1 Hz): from then on reference_path carries the plan, not the part already run."""
        if "reference_path" not in self._on:
            return []
        self._plan = True
        self._path, self._path_tail = [], None
        self._last_path_pub_ns = t
        poses = []
        for q in p.get("poses", ()):
            pos, o = q["position"], q["orientation"]
            yaw = math.atan2(2.0 * (o["w"] * o["z"] + o["x"] * o["y"]),
                             1.0 - 2.0 * (o["y"] ** 2 + o["z"] ** 2))
            poses.append(m.pose_stamped(t, self.o.odom_frame, pos["x"], pos["y"], yaw))
        return [("reference_path", m.path(t, self.o.odom_frame, poses))]

    def _summary(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:  # noqa: ARG002
        if "reference_path" in self._on and self._path:
            return [self._path_message(t)]
        return []

    def _error(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        if "tracking_error" not in self._on:
            return []
        # (17): the robot's pose in the desired (reference) frame
        return [("tracking_error", m.pose_stamped(t, self.o.reference_frame, p["xe"], p["ye"], p["theta_e"]))]

    def _truth(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        if "ground_truth" not in self._on:
            return []
        return [("ground_truth", m.odometry(t, self.truth_frame, self.o.base_frame, p["x"], p["y"],
                                            p["theta"], p["v"], p["omega"], self._truth_cov,
                                            self._truth_cov))]

    def _sonar(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        if "sonar" not in self._on:
            return []
        return [("sonar", world.sonar_cloud(t, self.o.sonar_frame, p))]

    def _map_tf(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        """map -> odom (a localiser's transform: the run's or the service's map pose) on /tf."""
        if "tf" not in self._on or not p.get("transforms"):
            return []
        tr = p["transforms"][0]
        q = tr["rotation"]
        pos = tr["translation"]
        return [("tf", m.tf_message([m.transform(t, self.o.map_frame, self.o.odom_frame, pos["x"], pos["y"],
                                                 2.0 * math.atan2(q["z"], q["w"]))]))]

    def _map_scene(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:
        if "map" not in self._on:
            return []
        return self._grid_out(self._map.scene(p, t))

    def _map_points(self, p: dict[str, Any], t: int) -> list[tuple[str, Any]]:  # noqa: ARG002
        if "map" not in self._on:
            return []
        return self._grid_out(self._map.cloud(p))

    def _grid_out(self, grid: Any) -> list[tuple[str, Any]]:
        if grid is None:
            return []
        return [("map", world.grid_message(self._map.stamp_ns, self.o.map_frame, grid))]

    _HANDLERS: dict[str, Callable[[Translator, dict[str, Any], int], list[tuple[str, Any]]]] = {
        "state/odom": _odom, "state/tf": _tf, "state/wheels": _wheel_msg, "state/battery": _battery_msg,
        "state/info": _info, "state/link": _link,
        "control/reference": _reference, "control/error": _error, "control/summary": _summary,
        "viz/reference_path": _planned_path, "sim/truth": _truth,
        "state/sonar": _sonar, "state/map_tf": _map_tf, "viz/map": _map_scene, "viz/map_points": _map_points,
    }
