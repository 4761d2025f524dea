"""Trajectory generators: spline through waypoints, circle, figure-eight, rounded square."""

from __future__ import annotations

import math

import numpy as np

from .planner import DS, curvature_path, phase_reference_arrays, plan_reference_arrays, spline_path
from .reference import TS_DEFAULT, Reference, TrajLimits


def _ref(arrays: dict, **meta) -> Reference:
    return Reference(
        arrays["t"], arrays["x"], arrays["y"], arrays["theta"], arrays["v"], arrays["w"],
        arrays["dv"], arrays["dw"], **meta,
    )


def spline(
    waypoints, limits: TrajLimits, ts: float = TS_DEFAULT, name: str = "spline", label: str = ""
) -> Reference:
    """Rest-to-rest trajectory through waypoints [(x, y), ...] (m) within `limits`."""
    path = spline_path(np.asarray(waypoints, dtype=float))
    arrays = plan_reference_arrays(path, limits, ts)
    return _ref(arrays, name=name, label=label, kind="spline", limits=limits, ts=ts, rest_to_rest=True)


def circle(
    radius: float, speed: float, laps: float = 1.0, direction: str = "ccw", ramp_time: float = 0.0,
    limits: TrajLimits | None = None, ts: float = TS_DEFAULT, name: str = "circle", label: str = "",
) -> Reference:
    """Circle from (0, 0) heading +x at constant speed (optionally ramped over ramp_time s)."""
    d = 1.0 if direction == "ccw" else -1.0

    def curve(phi):
        c, s = np.cos(phi), np.sin(phi)
        return radius * s, d * radius * (1 - c), radius * c, d * radius * s, -radius * s, d * radius * c

    arrays = phase_reference_arrays(curve, 2 * math.pi * laps, speed / radius, ramp_time, ts)
    return _ref(arrays, name=name, label=label, kind="circle", limits=limits or TrajLimits(), ts=ts,
                rest_to_rest=ramp_time > 0)


def figure8(
    amplitude: float, period: float, laps: float = 1.0, ramp_time: float = 0.0,
    limits: TrajLimits | None = None, ts: float = TS_DEFAULT, name: str = "figure8", label: str = "",
) -> Reference:
    """x = A sin(Wt), y = (A/2) sin(2Wt), W = 2 pi / period; starts at the crossing, moving."""
    a = amplitude

    def curve(phi):
        return (a * np.sin(phi), 0.5 * a * np.sin(2 * phi), a * np.cos(phi), a * np.cos(2 * phi),
                -a * np.sin(phi), -2 * a * np.sin(2 * phi))

    arrays = phase_reference_arrays(curve, 2 * math.pi * laps, 2 * math.pi / period, ramp_time, ts)
    return _ref(arrays, name=name, label=label, kind="figure8", limits=limits or TrajLimits(), ts=ts,
                rest_to_rest=ramp_time > 0)


def rounded_square(
    side: float, corner_radius: float, smoothing: float, limits: TrajLimits, laps: int = 1,
    direction: str = "ccw", ts: float = TS_DEFAULT, name: str = "rounded_square", label: str = "",
) -> Reference:
    """Square of `side` m with corner arcs whose curvature steps are box-smoothed over `smoothing` m.

    A box-smoothed curvature step is a linear curvature ramp (a clothoid). Starts at the middle
    of the bottom side heading +x, so the smoothing never wraps around.
    """
    d = 1.0 if direction == "ccw" else -1.0
    straight = side - 2 * corner_radius
    arc = 0.5 * math.pi * corner_radius
    pieces = [(straight / 2, 0.0)]
    for i in range(4 * laps):
        pieces.append((arc, d / corner_radius))
        pieces.append((straight if i < 4 * laps - 1 else straight / 2, 0.0))
    ends = np.cumsum([length for length, _ in pieces])
    s = np.linspace(0.0, ends[-1], int(round(ends[-1] / DS)) + 1)
    # Cell averages of the exact piecewise curvature, so each corner turns exactly 90 degrees.
    knots = np.concatenate([[0.0], ends])
    turn = np.concatenate([[0.0], np.cumsum([length * k for length, k in pieces])])
    ds = float(s[1] - s[0])
    kappa = (np.interp(s + ds / 2, knots, turn) - np.interp(s - ds / 2, knots, turn)) / ds
    nw = int(round(smoothing / DS))
    if nw > 1:
        kappa = np.convolve(np.pad(kappa, nw, mode="edge"), np.ones(nw) / nw, mode="same")[nw:-nw]
    path = curvature_path(kappa, ds)
    arrays = plan_reference_arrays(path, limits, ts)
    return _ref(
        arrays, name=name, label=label, kind="rounded_square", limits=limits, ts=ts, rest_to_rest=True
    )


def transform(ref: Reference, start_pose: tuple[float, float, float]) -> Reference:
    """Move `ref` rigidly so that its first pose is start_pose (x m, y m, theta rad)."""
    x0, y0, th0 = ref.start_pose
    rot = start_pose[2] - th0
    c, s = math.cos(rot), math.sin(rot)
    dx, dy = ref.x - x0, ref.y - y0
    return Reference(
        ref.t.copy(), start_pose[0] + c * dx - s * dy, start_pose[1] + s * dx + c * dy, ref.theta + rot,
        ref.v.copy(), ref.w.copy(), ref.dv.copy(), ref.dw.copy(), name=ref.name, label=ref.label,
        kind=ref.kind, limits=ref.limits, ts=ref.ts, rest_to_rest=ref.rest_to_rest,
    )
