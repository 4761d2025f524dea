"""Clearance: does a planned path keep the body away from the map, and what is in the way right now?

`path_clearance` is for a check before anything moves: the body swept along a path (poses in the
map frame) against the map, the first place where it comes closer than a clearance. The path is
filled in between the poses given (straight lines, the shorter way round in heading) so that no
point of the body moves more than `step_m` between two placements; the distance found is then
within about step_m / 2 of the swept body's true distance.

`nearest_in_path` needs no map: from the sonar ranges and the transducer poses alone, the nearest
echo inside the corridor the body sweeps driving straight ahead (or back), and the gap to it. This
is what a protective layer in the driver can compute on a real robot.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .body import Body
from .contact import nearest_obstacle
from .geometry import Array, Pose, point_segment_distance, points_in_polygon, segments_cross, wrap_angle
from .grid import World
from .sonar import SONAR_MAX_M, SonarLayout


@dataclass(frozen=True)
class PathClearance:
    """The outcome of a swept-body check: ok, and the smallest distance found (m; inf when nothing is
    within a metre of the clearance). When not ok, where the first stretch of the path that comes
    closer than the clearance is closest: that distance, the index of the pose it starts from, the
    body's pose, the obstacle's point (map frame) and its kind."""

    ok: bool
    clearance_m: float
    min_distance_m: float
    index: int
    pose: Pose | None
    point: tuple[float, float] | None
    kind: str | None

    def describe(self) -> str:
        """One line for a user: where the path meets the obstacle."""
        if self.ok or self.pose is None or self.point is None:
            closest = f" (closest {self.min_distance_m:.2f} m)" if math.isfinite(self.min_distance_m) else ""
            return f"the path keeps {self.clearance_m:.2f} m from the map{closest}"
        p = self.pose
        how = "runs into" if self.min_distance_m <= 1e-6 else f"passes {self.min_distance_m:.2f} m from"
        return (
            f"the body {how} a {self.kind} at ({self.point[0]:.2f}, {self.point[1]:.2f}) m with the robot "
            f"at ({p.x:.2f}, {p.y:.2f}) m, {math.degrees(p.theta):.0f} deg (path pose {self.index}); "
            f"the clearance is {self.clearance_m:.2f} m"
        )


def _as_array(poses: Sequence[Pose] | Array) -> Array:
    if isinstance(poses, np.ndarray):
        a = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    else:
        a = np.array([(p.x, p.y, p.theta) for p in poses], dtype=np.float64).reshape(-1, 3)
    if not np.isfinite(a).all():
        raise ValueError("path poses must be finite")
    return a


def densify(poses: Array, body: Body, step_m: float) -> tuple[Array, Array]:
    """Placements (M, 3) so that no body point moves more than step_m between two, and for each the
    index of the given pose it starts from."""
    if len(poses) < 2:
        return poses.copy(), np.zeros(len(poses), np.int64)
    d = np.diff(poses, axis=0)
    dth = wrap_angle(d[:, 2])
    move = np.hypot(d[:, 0], d[:, 1]) + np.abs(dth) * body.radius
    n = np.maximum(np.ceil(move / step_m).astype(np.int64), 1)
    src = np.repeat(np.arange(len(d)), n)
    start = np.cumsum(n) - n
    u = (np.arange(int(n.sum())) - np.repeat(start, n)) / np.repeat(n, n)
    out = np.column_stack(
        (poses[src, 0] + u * d[src, 0], poses[src, 1] + u * d[src, 1], poses[src, 2] + u * dth[src])
    )
    return np.vstack([out, poses[-1:]]), np.concatenate([src, [len(poses) - 1]])


def _distances(world: World, body: Body, place: Array, limit: float) -> Array:
    """Distance (m) from the body at each placement to the nearest obstacle, inf beyond `limit`."""
    out = np.full(len(place), np.inf)
    v = body.points
    reach = body.radius + limit + world.point_radius
    for lo in range(0, len(place), 256):
        chunk = place[lo : lo + 256]
        segs, ptsi = world.query(
            float(chunk[:, 0].min() - reach),
            float(chunk[:, 1].min() - reach),
            float(chunk[:, 0].max() + reach),
            float(chunk[:, 1].max() + reach),
        )
        if not len(segs) and not len(ptsi):
            continue
        c, s = np.cos(chunk[:, 2])[:, None], np.sin(chunk[:, 2])[:, None]
        polys = np.stack(
            (chunk[:, 0:1] + c * v[:, 0] - s * v[:, 1], chunk[:, 1:2] + s * v[:, 0] + c * v[:, 1]), axis=-1
        )  # (B, V, 2)
        res = np.full(len(chunk), np.inf)
        if len(segs):
            sg = world.segments[segs]
            near = point_segment_distance(
                chunk[:, 0:1], chunk[:, 1:2], sg[:, 0], sg[:, 1], sg[:, 2], sg[:, 3]
            )
            b, j = np.nonzero(near <= reach)
            if len(b):
                p, e = polys[b], sg[j]  # (K, V, 2), (K, 4)
                px, py = p[..., 0], p[..., 1]
                qx, qy = np.roll(px, -1, axis=1), np.roll(py, -1, axis=1)
                ax, ay, bx, by = (e[:, k : k + 1] for k in range(4))
                d = np.minimum(
                    point_segment_distance(px, py, ax, ay, bx, by).min(axis=1),
                    np.minimum(
                        point_segment_distance(ax, ay, px, py, qx, qy),
                        point_segment_distance(bx, by, px, py, qx, qy),
                    ).min(axis=1),
                )
                hit = segments_cross(px, py, qx, qy, ax, ay, bx, by).any(axis=1) | points_in_polygon(
                    e[:, 0], e[:, 1], p
                )
                np.minimum.at(res, b, np.where(hit, 0.0, d))
        if len(ptsi):
            pt = world.points[ptsi]
            near = np.hypot(chunk[:, 0:1] - pt[:, 0], chunk[:, 1:2] - pt[:, 1])
            b, j = np.nonzero(near <= reach)
            if len(b):
                p, q = polys[b], pt[j]
                px, py = p[..., 0], p[..., 1]
                d = (
                    point_segment_distance(
                        q[:, 0:1], q[:, 1:2], px, py, np.roll(px, -1, axis=1), np.roll(py, -1, axis=1)
                    ).min(axis=1)
                    - world.point_radius
                )
                d = np.where(points_in_polygon(q[:, 0], q[:, 1], p), 0.0, np.maximum(d, 0.0))
                np.minimum.at(res, b, d)
        out[lo : lo + len(chunk)] = np.where(res <= limit, res, np.inf)
    return out


def path_clearance(
    world: World, body: Body, poses: Sequence[Pose] | Array, clearance_m: float, step_m: float = 0.01
) -> PathClearance:
    """Check the body swept along `poses` (map frame) against the map with a clearance (m)."""
    if not (clearance_m >= 0 and step_m > 0):
        raise ValueError("clearance_m must be >= 0 and step_m > 0")
    given = _as_array(poses)
    if len(given) == 0:
        return PathClearance(True, clearance_m, math.inf, -1, None, None, None)
    place, src = densify(given, body, step_m)
    dist = _distances(world, body, place, max(clearance_m, 0.0) + 1.0)
    bad = dist < clearance_m
    if not bad.any():
        return PathClearance(True, clearance_m, float(dist.min()), int(np.argmin(dist)), None, None, None)
    first = int(np.argmax(bad))
    end = first + (int(np.argmin(bad[first:])) if not bad[first:].all() else len(bad) - first)
    k = first + int(np.argmin(dist[first:end]))  # the closest place of the first stretch too close
    at = Pose(float(place[k, 0]), float(place[k, 1]), float(place[k, 2]))
    found = nearest_obstacle(world, body, at, float(dist[k]) + 1e-6)
    return PathClearance(
        False,
        clearance_m,
        float(dist[k]),
        int(src[k]),
        at,
        found.point if found else None,
        found.kind if found else None,
    )


@dataclass(frozen=True)
class PathObstacle:
    """The nearest echo in the body's straight path: the gap to it (m, from the body's front or rear
    outline), the transducers that see it there (those within tie_m of the nearest), the echo point
    (robot frame)."""

    distance_m: float
    sonar: tuple[int, ...]
    point: tuple[float, float]


def nearest_in_path(
    readings: Mapping[int, float],
    layout: SonarLayout,
    body: Body,
    direction: int = 1,
    margin_m: float = 0.0,
    max_range: float = SONAR_MAX_M,
    cone_deg: float = 30.0,
    tie_m: float = 0.01,
) -> PathObstacle | None:
    """The nearest sonar echo within the body's swept width (plus margin_m each side) ahead
    (direction +1) or behind (-1), from ranges (transducer -> m) and the transducer poses alone.

    A reading of max_range or more is no echo. A sonar cannot tell where in its beam the echo came
    from: it may be anywhere on the arc of cone_deg (the beam, 30 degrees) at that range, and the
    nearest place in the path counts. cone_deg=0 puts it on the transducer's axis (ARIA's convention),
    which misses a wall straight ahead of a ring whose front transducers look 10 degrees aside."""
    sign = 1.0 if direction >= 0 else -1.0
    idx = [
        i for i, r in readings.items() if 0 <= i < len(layout) and math.isfinite(r) and r < max_range - 1e-9
    ]
    if not idx:
        return None
    ts = [layout.transducers[i] for i in idx]
    rng = np.array([readings[i] for i in idx], dtype=np.float64)[:, None]
    offs = np.radians(np.linspace(-cone_deg / 2.0, cone_deg / 2.0, 7)) if cone_deg > 0 else np.zeros(1)
    h = np.array([t.heading for t in ts])[:, None] + offs[None, :]
    px = np.array([t.x for t in ts])[:, None] + rng * np.cos(h)
    py = np.array([t.y for t in ts])[:, None] + rng * np.sin(h)
    v = body.points
    inside = (py >= v[:, 1].min() - margin_m) & (py <= v[:, 1].max() + margin_m) & (sign * px > 0)
    gap = np.maximum(sign * (px - body.extent(py, int(sign))), 0.0)
    gap = np.where(inside, gap, np.inf)
    per = gap.min(axis=1)
    if not np.isfinite(per).any():
        return None
    best = float(per.min())
    j = int(np.argmin(per))
    k = int(np.argmin(gap[j]))
    who = tuple(sorted(idx[i] for i in np.flatnonzero(per <= best + tie_m)))
    return PathObstacle(best, who, (float(px[j, k]), float(py[j, k])))


_Table = tuple[list[float], list[tuple[tuple[float, float, int], ...]]]  # stretch starts, their lines
_TABLES: dict[tuple[object, ...], dict[int, list[_Table | None]]] = {}  # PathWatch's, by what they depend on


class PathWatch:
    """`nearest_in_path` for one robot, called again and again (a protective layer, every SIP): the
    same answers as `nearest_in_path` with the same arguments, at a few microseconds an echo.

    Why it can be that cheap: for one transducer and one direction of travel, the gap from the
    body's outline to an echo at range r is a fixed function of r alone (the transducer's pose, the
    beam's arc and the body do not change), and an exactly piecewise-linear one: each of the beam's
    arc points moves on a straight line as r grows, and the body's extent is piecewise linear in y
    between its vertices (a table with a step of 1e-7 m where an edge runs along x). So the ranges
    where an arc point enters or leaves the corridor, or crosses a vertex's y, are worked out once,
    and for each stretch between them the few lines (gap = a + b r, the others dropped where
    one lies below them at both ends) that can be the nearest. A call is then, per echo, a bisection
    and one or two multiply-adds in plain Python, instead of some thirty array operations."""

    def __init__(self, layout: SonarLayout, body: Body, margin_m: float = 0.0, max_range: float = SONAR_MAX_M,
                 cone_deg: float = 30.0, tie_m: float = 0.01) -> None:
        self.layout, self.body = layout, body
        self.margin_m, self.max_range, self.tie_m = margin_m, max_range, tie_m
        ts = layout.transducers
        offs = np.radians(np.linspace(-cone_deg / 2.0, cone_deg / 2.0, 7)) if cone_deg > 0 else np.zeros(1)
        h = np.array([t.heading for t in ts], dtype=np.float64).reshape(-1, 1) + offs[None, :]
        self._tx = [float(t.x) for t in ts]
        self._ty = [float(t.y) for t in ts]
        self._c, self._s = np.cos(h), np.sin(h)
        v = body.points
        self._ylo, self._yhi = float(v[:, 1].min()), float(v[:, 1].max())
        knots = np.unique(np.concatenate([v[:, 1], v[:, 1] - 1e-7, v[:, 1] + 1e-7]))
        self._ky = knots[(knots >= self._ylo) & (knots <= self._yhi)]
        self._kx = {d: body.extent(self._ky, d) for d in (1, -1)}
        # per direction, per transducer: (stretch starts, lines of each stretch) or None (never in the
        # path); the same for every robot of one model (a fleet in one process works them out once)
        key = (tuple((t.x, t.y, t.heading) for t in ts), body.vertices, margin_m, max_range, cone_deg)
        tables = _TABLES.get(key)
        if tables is None:
            tables = {d: [self._table(i, d) for i in range(len(ts))] for d in (1, -1)}
            if len(_TABLES) >= 64:
                _TABLES.clear()
            _TABLES[key] = tables
        self._tables = tables
        self._last_in: list[tuple[int, float]] | None = None  # the last call's echoes and its answer
        self._last_out: tuple[PathObstacle | None, PathObstacle | None] = (None, None)

    def _table(self, i: int, sign: int) -> _Table | None:
        """Transducer i, direction sign: the stretches of range [bounds[j], bounds[j + 1]) and on
        each the lines (a, b, arc point) whose smallest a + b r, floored at 0, is the gap; an empty
        stretch has no arc point in the corridor. None when no range puts one there."""
        tx, ty, c, s = self._tx[i], self._ty[i], self._c[i], self._s[i]
        m, top = self.margin_m, self.max_range
        ky, kx = self._ky, self._kx[sign]
        ylo, yhi = self._ylo - m, self._yhi + m
        cuts = [0.0, top]
        for k in range(len(c)):
            if abs(s[k]) > 1e-15:
                r = (np.concatenate([[ylo, yhi], ky]) - ty) / s[k]
                cuts += [float(x) for x in r if 0.0 < x < top]
            if abs(c[k]) > 1e-15 and 0.0 < -tx / c[k] < top:
                cuts.append(-tx / c[k])
        bounds = sorted(set(cuts))
        lo = np.array(bounds[:-1])
        mid = (lo + np.array(bounds[1:])) / 2.0
        px = tx + mid[:, None] * c[None, :]  # (stretches, arc points) at each stretch's middle
        py = ty + mid[:, None] * s[None, :]
        inside = (py >= ylo) & (py <= yhi) & (sign * px > 0)
        yc = np.clip(py, self._ylo, self._yhi)
        j = np.clip(np.searchsorted(ky, yc, side="right") - 1, 0, len(ky) - 2)
        slope = np.where(py == yc, (kx[j + 1] - kx[j]) / (ky[j + 1] - ky[j]), 0.0)  # d ext / d y
        ext0 = kx[j] + slope * (ty - ky[j])  # ext = ext0 + slope * s * r on the stretch
        ext0 = np.where(py == yc, ext0, np.interp(yc, ky, kx))
        a = sign * (tx - ext0)
        b = sign * (c[None, :] - slope * s[None, :])
        if not inside.any():
            return None
        hi = np.array(bounds[1:])
        pieces: list[tuple[tuple[float, float, int], ...]] = []
        for q in range(len(lo)):
            ks = np.flatnonzero(inside[q])
            at_lo = a[q, ks] + b[q, ks] * lo[q]
            at_hi = a[q, ks] + b[q, ks] * hi[q]
            keep = []
            for u, arc in enumerate(ks.tolist()):  # a line below or on another at both ends hides it
                hidden = any(
                    (at_lo[w] <= at_lo[u] and at_hi[w] <= at_hi[u])
                    and (at_lo[w] < at_lo[u] or at_hi[w] < at_hi[u] or w < u)
                    for w in range(len(ks)) if w != u
                )
                if not hidden:
                    keep.append((float(a[q, arc]), float(b[q, arc]), arc))
            pieces.append(tuple(keep))
        return bounds, pieces

    def _at(self, i: int, r: float, sign: int) -> tuple[float, int]:
        """The smallest gap of transducer i's arc points at range r and its arc point (inf, -1: none
        in the corridor), worked out point by point."""
        m = self.margin_m
        g, kk = math.inf, -1
        for k in range(self._c.shape[1]):
            px = self._tx[i] + r * float(self._c[i, k])
            py = self._ty[i] + r * float(self._s[i, k])
            if not (self._ylo - m <= py <= self._yhi + m and sign * px > 0):
                continue
            ext = float(np.interp(min(max(py, self._ylo), self._yhi), self._ky, self._kx[sign]))
            x = sign * (px - ext)
            if x < g:
                g, kk = x, k
        return g, kk

    def nearest(self, readings: Mapping[int, float], direction: int = 1) -> PathObstacle | None:
        """As `nearest_in_path(readings, layout, body, direction, margin_m, max_range, cone_deg, tie_m)`."""
        return self.both(readings)[0 if direction >= 0 else 1]

    def both(self, readings: Mapping[int, float]) -> tuple[PathObstacle | None, PathObstacle | None]:
        """The nearest echo in the path ahead and the one behind, from one pass over the readings.
        The same readings as the last call (a robot at rest) get the last answer without the work."""
        n = len(self.layout)
        top = self.max_range - 1e-9
        isfinite = math.isfinite
        echoes = sorted((i, v) for i, v in readings.items() if 0 <= i < n and isfinite(v) and v < top)
        if echoes == self._last_in:
            return self._last_out
        self._last_in = echoes
        self._last_out = self._both(echoes) if echoes else (None, None)
        return self._last_out

    def _both(self, echoes: list[tuple[int, float]]) -> tuple[PathObstacle | None, PathObstacle | None]:
        out: list[PathObstacle | None] = []
        for sign in (1, -1):
            tables = self._tables[sign]
            best, bi, bk, br = math.inf, -1, 0, 0.0
            seen: list[tuple[float, int]] = []
            for i, r in echoes:
                table = tables[i]
                if table is None:
                    continue
                bounds, pieces = table
                q = bisect_right(bounds, r) - 1
                if q < 0 or q >= len(pieces):
                    continue
                if r == bounds[q]:  # on a stretch's end (a range of 0, say): the arc points one by one
                    g, kk = self._at(i, r, sign)
                    if kk < 0:
                        continue
                else:
                    if not pieces[q]:
                        continue
                    g, kk = math.inf, 0
                    for a, b, k in pieces[q]:
                        x = a + b * r
                        if x < g:
                            g, kk = x, k
                if g < 0.0:
                    g = 0.0
                seen.append((g, i))
                if g < best:
                    best, bi, bk, br = g, i, kk, r
            if bi < 0:
                out.append(None)
                continue
            cut = best + self.tie_m
            who = tuple(i for g, i in seen if g <= cut)
            point = (self._tx[bi] + br * float(self._c[bi, bk]), self._ty[bi] + br * float(self._s[bi, bk]))
            out.append(PathObstacle(best, who, point))
        return out[0], out[1]
