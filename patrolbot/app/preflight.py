"""Checks before a robot moves: plausibility bounds that name the likely unit mistake, the
trajectory summary printed before a run, the dry run (everything checked, nothing moved), and
with a map and the robot's map pose, whether the planned path clears the map (`check_path`).

The unit conventions these checks enforce (README, "Units"): data (Zenoh payloads, MCAP
records, JSON output, trajectory files) is SI -- m, s, rad, m/s, rad/s -- unless a key names its
unit (`max_theta_e_deg`); command-line speeds are ARCOS's own mm/s and deg/s (what the firmware,
`patrolbot info` and ARIA use), with the unit in every flag's metavar and help line; angles a
person types are degrees. A value that is plausible only in another unit is refused with a line
that says which unit the flag takes and what the value would be in it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError, PathBlocked, UsageError

if TYPE_CHECKING:
    from controller.trajectory import Reference

    from ..driver.robot import Robot
    from ..world import WorldMap

RESOLUTION_MM_S = 1.0  # VEL carries whole mm/s: anything smaller is sent as 0
RESOLUTION_DEG_S = 1.0  # RVEL carries whole deg/s
MAX_INITIAL_ERROR_M = 2.0  # the same bound as the service's cmd/run
MAX_INITIAL_ERROR_DEG = 180.0
MAX_EXTENT_M = 50.0  # a trajectory larger than this in x or y is refused unless --max-extent says so
MAX_DURATION_S = 900.0  # ... and one longer than 15 minutes unless --max-duration says so


def _g(v: float) -> str:
    return f"{v:.4g}"


def check_speed_mm_s(flag: str, value: float, limit_mm_s: float | None = None, *,
                     resolution_mm_s: float = RESOLUTION_MM_S, what: str = "VEL") -> None:
    """A translational speed typed in mm/s: 0 is fine; below the firmware's resolution is a
    value typed in m/s; above the robot's limit is refused rather than clipped."""
    if not math.isfinite(value):
        raise UsageError(f"{flag} {value}: expected a finite number of mm/s")
    if value == 0:
        return
    if abs(value) < resolution_mm_s:
        hint = (f"for {_g(value)} m/s give {flag} {_g(value * 1000)}" if abs(value) < 1.0
                else f"give at least {_g(resolution_mm_s)}, or 0")
        raise UsageError(f"{flag} {_g(value)} mm/s is below the {_g(resolution_mm_s)} mm/s resolution of "
                         f"{what}, so the robot would not move: {flag} is in mm/s; {hint}")
    if limit_mm_s is not None and abs(value) > limit_mm_s:
        raise UsageError(f"{flag} {_g(value)} mm/s is above the robot's limit of {_g(limit_mm_s)} mm/s "
                         "(refused, not clipped)")


def check_rotvel_deg_s(flag: str, value: float, limit_deg_s: float | None = None) -> None:
    """A rotational speed typed in deg/s (see check_speed_mm_s)."""
    if not math.isfinite(value):
        raise UsageError(f"{flag} {value}: expected a finite number of deg/s")
    if value == 0:
        return
    if abs(value) < RESOLUTION_DEG_S:
        raise UsageError(f"{flag} {_g(value)} deg/s is below the {_g(RESOLUTION_DEG_S)} deg/s resolution of "
                         f"RVEL, so the robot would not turn: {flag} is in deg/s; for {_g(value)} rad/s "
                         f"give {flag} {_g(math.degrees(value))}")
    if limit_deg_s is not None and abs(value) > limit_deg_s:
        raise UsageError(f"{flag} {_g(value)} deg/s is above the robot's limit of {_g(limit_deg_s)} deg/s "
                         "(refused, not clipped)")


def check_limit_mm_s(flag: str, value: float | None) -> None:
    """A speed limit typed in mm/s (`serve --max-vel`, `teleop --max-vel`): a value below the
    firmware's resolution is a limit typed in m/s."""
    if value is not None and 0 < value < RESOLUTION_MM_S:
        raise UsageError(f"{flag} {_g(value)} mm/s would stop every motion (the resolution is "
                         f"{_g(RESOLUTION_MM_S)} mm/s): {flag} is in mm/s; for {_g(value)} m/s give "
                         f"{flag} {_g(value * 1000)}")


def check_initial_error(initial_error: tuple[float, float, float], flag: str = "--initial-error") -> None:
    """(xe m, ye m, theta_e rad): farther than 2 m off, or more than 180 degrees, is a unit mistake."""
    x, y, th = initial_error
    deg = math.degrees(th)
    shown = f"{_g(x)},{_g(y)},{_g(deg)}"
    dist = math.hypot(x, y)
    if dist > MAX_INITIAL_ERROR_M:
        cm = f"{_g(x / 100)},{_g(y / 100)},{_g(deg)}"
        mm = f"{_g(x / 1000)},{_g(y / 1000)},{_g(deg)}"
        raise UsageError(f"{flag} {shown} starts the robot {dist:.3g} m off the reference (at most "
                         f"{_g(MAX_INITIAL_ERROR_M)} m is plausible): X and Y are metres; in centimetres "
                         f"that is {cm}, in millimetres {mm}")
    if abs(deg) > MAX_INITIAL_ERROR_DEG:
        raise UsageError(f"{flag} {shown}: THETA is degrees within -180..180, got {_g(deg)}")


@dataclass(frozen=True)
class Bounds:
    """How large and how long a trajectory may be before it is taken for a unit mistake."""

    max_extent_m: float = MAX_EXTENT_M
    max_duration_s: float = MAX_DURATION_S


def extent(ref: Reference) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of the reference path, m."""
    return float(ref.x.min()), float(ref.x.max()), float(ref.y.min()), float(ref.y.max())


def check_reference(ref: Reference, where: str, bounds: Bounds = Bounds()) -> None:
    """A trajectory larger or longer than the bounds is refused (ConfigError naming the file):
    waypoints in millimetres or centimetres instead of metres give kilometres and hours."""
    x0, x1, y0, y1 = extent(ref)
    w, h = x1 - x0, y1 - y0
    if max(w, h) > bounds.max_extent_m:
        raise ConfigError(f"{where}: the trajectory spans {w:.4g} x {h:.4g} m (at most "
                          f"{_g(bounds.max_extent_m)} m is plausible; --max-extent M allows more): "
                          f"waypoints and sizes are metres: written in millimetres this path is "
                          f"{w / 1000:.3g} x {h / 1000:.3g} m (divide by 1000), in centimetres "
                          f"{w / 100:.3g} x {h / 100:.3g} m (divide by 100)")
    if ref.duration > bounds.max_duration_s:
        raise ConfigError(f"{where}: the trajectory takes {ref.duration:.0f} s ({ref.length:.4g} m; at most "
                          f"{_g(bounds.max_duration_s)} s is plausible; --max-duration S allows more): "
                          "sizes are metres and speeds m/s")


def summary(ref: Reference, initial_error: tuple[float, float, float] = (0.0, 0.0, 0.0),
            settle_s: float = 0.0) -> dict[str, Any]:
    """The figures of a run before it starts (the `trajectory` object of `run --json`/--dry-run)."""
    x0, x1, y0, y1 = extent(ref)
    peaks = ref.summary()
    return {
        "name": ref.name, "label": ref.label, "length_m": round(ref.length, 3),
        "duration_s": round(ref.duration, 2), "settle_s": settle_s,
        "extent_m": [round(x1 - x0, 3), round(y1 - y0, 3)],
        "x_range_m": [round(x0, 3), round(x1, 3)], "y_range_m": [round(y0, 3), round(y1, 3)],
        "peak_v_m_s": round(peaks["peak_v"], 3), "peak_w_rad_s": round(peaks["peak_w"], 3),
        "peak_a_lat_m_s2": round(peaks["peak_a_lat"], 3),
        "initial_error": {"xe_m": initial_error[0], "ye_m": initial_error[1],
                          "theta_e_deg": round(math.degrees(initial_error[2]), 3)},
    }


def format_summary(s: dict[str, Any]) -> str:
    """One line: what the robot is about to do."""
    ie = s["initial_error"]
    start = ("" if not any((ie["xe_m"], ie["ye_m"], ie["theta_e_deg"])) else
             f"; starting {_g(ie['xe_m'])} m ahead, {_g(ie['ye_m'])} m left, {_g(ie['theta_e_deg'])} deg off")
    return (f"trajectory {s['name']}: {s['length_m']:.2f} m in {s['duration_s']:.1f} s "
            f"(+ {s['settle_s']:g} s settle), extent {s['extent_m'][0]:.2f} x {s['extent_m'][1]:.2f} m, "
            f"peak {s['peak_v_m_s']:.2f} m/s ({s['peak_v_m_s'] * 1000:.0f} mm/s) and "
            f"{s['peak_w_rad_s']:.2f} rad/s ({math.degrees(s['peak_w_rad_s']):.0f} deg/s){start}")


def robot_check(robot: Robot, ref: Reference, timeout_s: float = 2.0) -> dict[str, Any]:
    """What a dry run learns from a connected robot (motors left off): identity, battery,
    motors and e-stop, and whether the trajectory's peaks fit the limits the robot reports."""
    info = robot.info
    assert info is not None
    try:
        st = robot.next_state(timeout=timeout_s)
    except Exception:  # a dry run reports what it could not read; it never fails on it
        st = None
    lim = robot.limits
    peaks = ref.summary()
    problems: list[str] = []
    if peaks["peak_v"] * 1000 > lim.trans_max * (1 + 1e-9):
        problems.append(f"peak speed {peaks['peak_v'] * 1000:.0f} mm/s is above the robot's "
                        f"{lim.trans_max:g} mm/s")
    if math.degrees(peaks["peak_w"]) > lim.rot_max * (1 + 1e-9):
        problems.append(f"peak turn rate {math.degrees(peaks['peak_w']):.0f} deg/s is above the robot's "
                        f"{lim.rot_max:g} deg/s")
    if st is not None and st.estop_pressed:
        problems.append("the e-stop is pressed")
    return {
        "robot": info.robot, "robot_id": info.robot_id, "name": info.name, "subclass": info.subclass,
        "battery_v": None if st is None else st.battery_v,
        "motors_enabled": None if st is None else st.motors_enabled,
        "estop_pressed": None if st is None else st.estop_pressed,
        "limits_mm_s_deg_s": [lim.trans_max, lim.rot_max], "problems": problems,
    }


__all__ = [
    "MAX_DURATION_S", "MAX_EXTENT_M", "MAX_INITIAL_ERROR_DEG", "MAX_INITIAL_ERROR_M", "RESOLUTION_DEG_S",
    "RESOLUTION_MM_S", "Bounds", "check_initial_error", "check_limit_mm_s", "check_reference",
    "check_rotvel_deg_s", "check_speed_mm_s", "extent", "format_summary", "robot_check", "summary",
]


def planned_path(ref: Reference, map_pose: tuple[float, float, float],
                 initial_error: tuple[float, float, float] = (0.0, 0.0, 0.0), anchor: bool = True) -> Any:
    """The poses (N+1, 3) the run plans to drive, in the map frame: the robot's map pose, then the
    reference placed as the run places it (anchored at the robot's start plus the initial error;
    with anchor False, as written in the odometry frame, the odometry at its origin at the start)."""
    import numpy as np

    from .timebase import anchor_reference

    if anchor:
        placed = anchor_reference(ref, map_pose, initial_error)
        x, y, th = placed.x, placed.y, placed.theta
    else:
        x0, y0, th0 = map_pose
        c, s = math.cos(th0), math.sin(th0)
        x, y, th = x0 + c * ref.x - s * ref.y, y0 + s * ref.x + c * ref.y, ref.theta + th0
    return np.vstack([np.array([map_pose]), np.column_stack((x, y, th))])


def check_path(ref: Reference, worldmap: WorldMap, map_pose: tuple[float, float, float],
               body_m: tuple[tuple[float, float], ...], clearance_m: float, *,
               initial_error: tuple[float, float, float] = (0.0, 0.0, 0.0), anchor: bool = True,
               where: str = "") -> None:
    """PathBlocked (exit 78, a plan refused) with one line naming where, unless the body swept along
    the planned path (`planned_path`) keeps `clearance_m` from every wall, box and point of the map."""
    from ..world import Body, World, path_clearance

    poses = planned_path(ref, map_pose, initial_error, anchor)
    found = path_clearance(World(worldmap), Body.from_points(body_m), poses, clearance_m)
    if found.ok:
        return
    x, y, th = map_pose
    k = found.index  # pose 0 is the robot's start, pose k the reference's sample k - 1
    t = float(ref.t[min(k - 1, len(ref.t) - 1)])
    when = "at the start" if k <= 0 else f"{t:.1f} s into the trajectory"
    raise PathBlocked(f"{where or ref.name}: refused before anything moved: {found.describe()}, {when} "
                      f"(map {worldmap.source}; the path placed at the robot's map pose ({x:.2f}, "
                      f"{y:.2f}) m, {math.degrees(th):.0f} deg)")
