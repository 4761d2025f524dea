"""The obstacles of a map in a uniform grid, so that a ray or a body looks only at what is near it.

`World(worldmap)` holds every wall and box edge as a segment and every scanned point as a disc, and
files each under the grid cells it may be found from (compressed rows: one sorted array of item
numbers and one start offset per cell, built once with numpy). Why a uniform grid: a building's
obstacles are spread evenly at wall density, so a cell of 0.4 m holds a few dozen items anywhere;
lookups are then arithmetic on arrays (no tree to walk in Python), and a whole batch of rays is
answered with a fixed number of numpy calls. The figures are `patrolbot bench world`.

A ray is sampled every half cell; an item is filed under every cell within half a cell of it (a
point: within its radius plus a quarter cell), so the cell of the sample nearest any hit holds the
item: no hit is ever missed, whatever the ray's angle (tests/test_world_geometry.py checks the index
against a loop over every item). Rays look at segments first, and at points only in the cells
before the nearest wall they hit, since a point beyond it cannot be the first echo.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..errors import ConfigError
from . import fast
from .geometry import Array
from .mapfile import WorldMap

Index = npt.NDArray[np.int64]

KIND_LINE, KIND_BOX, KIND_POINT = 0, 1, 2
KIND_NAMES = ("line", "box", "point")
DEFAULT_CELL_M = 0.4  # the fastest of 0.25..1 m on a building (patrolbot bench world)
MAX_CELLS = 4_000_000  # a larger map gets larger cells (a 100 km map would need 6e10 at 0.4 m)


_NO_KIND: npt.NDArray[np.int8] = np.zeros(0, np.int8)  # RayHits without detail: kind and normal empty
_NO_NORMAL: Array = np.zeros((0, 2))
_NO_KIND.setflags(write=False)
_NO_NORMAL.setflags(write=False)


def _ray_seg(r4: Array, seg: Array) -> Array:
    """Distance along rays (last axis: ox, oy, dx, dy) to segments (last axis: ax, ay, ex, ey, i.e. a and
    b - a), broadcasting; inf on a miss; a ray parallel to its segment misses it. In as few array
    operations as it takes: it is the sonar's inner loop, and each operation costs about a microsecond."""
    fx, fy = seg[..., 0] - r4[..., 0], seg[..., 1] - r4[..., 1]
    ex, ey, dx, dy = seg[..., 2], seg[..., 3], r4[..., 2], r4[..., 3]
    den = dx * ey - dy * ex
    sg = np.sign(den)
    tn = (fx * ey - fy * ex) * sg
    un = (fx * dy - fy * dx) * sg
    aden = np.abs(den)
    hit = (tn >= 0.0) & (un >= 0.0) & (un <= aden) & (aden > 1e-12)
    return np.where(hit, tn / np.where(hit, aden, 1.0), np.inf)


def _ray_disc(r4: Array, pts: Array, r: float) -> Array:
    """Distance along rays (rows ox, oy, dx, dy) to where they enter discs of radius r (rows x, y); 0 from
    inside one, inf on a miss."""
    gx, gy = pts[:, 0] - r4[:, 0], pts[:, 1] - r4[:, 1]
    dx, dy = r4[:, 2], r4[:, 3]
    along = gx * dx + gy * dy
    perp = gx * dy - gy * dx
    h2 = r * r - perp * perp
    sq = np.sqrt(np.maximum(h2, 0.0))
    hit = (h2 >= 0.0) & (along + sq >= 0.0)
    return np.where(hit, np.maximum(along - sq, 0.0), np.inf)


def ragged_arange(starts: Index, counts: Index) -> Index:
    """Concatenation of arange(s, s + c) for every (s, c), without a Python loop."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets: Index = np.repeat(starts - (np.cumsum(counts) - counts), counts)
    return offsets + np.arange(total, dtype=np.int64)


@dataclass(frozen=True)
class RayHits:
    """What a batch of rays met: distance (m; max_range when nothing), the kind hit (KIND_*, -1 for
    nothing) and the unit surface normal at the hit (facing the ray; 0 when nothing)."""

    distance: Array
    kind: npt.NDArray[np.int8]
    normal: Array


class World:
    """Walls, box edges (segments) and scanned points (discs) of a map, indexed by a uniform grid.

    `indexed=False` puts everything in one cell: the same code then looks at every item, the
    brute-force reference of the benchmark."""

    def __init__(
        self,
        worldmap: WorldMap,
        cell_m: float = DEFAULT_CELL_M,
        point_radius_m: float | None = None,
        indexed: bool = True,
        compiled: bool | None = None,
    ) -> None:
        self.map = worldmap
        box_segs = [s for b in worldmap.boxes for s in b.segments()]
        self.segments: Array = np.vstack(
            [worldmap.lines, np.array(box_segs, dtype=np.float64).reshape(-1, 4)]
        )
        self.kinds: npt.NDArray[np.int8] = np.concatenate(
            [np.full(len(worldmap.lines), KIND_LINE, np.int8), np.full(len(box_segs), KIND_BOX, np.int8)]
        )
        self.points: Array = np.asarray(worldmap.points, dtype=np.float64)
        self.point_radius = worldmap.resolution_m / 2.0 if point_radius_m is None else float(point_radius_m)
        for a in (self.segments, self.kinds, self.points):
            a.setflags(write=False)
        self._layout(cell_m, indexed)
        self._seg_start, self._seg_items = self._file_segments()
        self._pt_start, self._pt_items = self._file_points()
        self._seg_count = np.diff(self._seg_start)
        self._pt_count = np.diff(self._pt_start)
        self._origin = np.array([[self.x0], [self.y0]])
        self._half_steps = np.arange(int(math.ceil(2 * 5.0 / self.cell)) + 2) * 0.5  # a 5 m ray's samples
        e = self.segments
        self._seg_ae = np.column_stack((e[:, 0], e[:, 1], e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]))  # a, b - a
        # the same rows in the order they are filed, cell by cell: a ray's candidates in one take
        self._seg_ae_filed = self._seg_ae[self._seg_items]
        self._pt_filed = self.points.reshape(-1, 2)[self._pt_items]
        self._clear = self._clear_cells()
        # the single-ray cast compiled (world.fast, the `fast` extra) unless compiled=False; the
        # same answers bit for bit. Loaded at the first cast or the first look at `compiled` (an
        # emulator looks at start-up), so a world built only for a path check never imports numba.
        self._want_fast = compiled is not False
        self._fast: Callable[..., Array] | None = None
        self._fast_ready = False
        if compiled and fast.single_ray_cast() is None:
            raise ConfigError(f"the compiled world is not available: {fast.why_not()}")

    def _compiled_cast(self) -> Callable[..., Array] | None:
        if not self._fast_ready:
            self._fast_ready = True
            self._fast = fast.single_ray_cast() if self._want_fast else None
            if self._fast is not None:  # numba's first call (its cache loaded): here, not in a SIP
                self.cast(np.array([[self.x0, self.y0, 1.0, 0.0]]), 1.0)
        return self._fast

    @property
    def compiled(self) -> bool:
        """Whether casts without detail run compiled (numba) rather than in numpy (loads it)."""
        return self._compiled_cast() is not None

    # ------------------------------------------------------------------------------- building

    def _layout(self, cell_m: float, indexed: bool) -> None:
        b = self.map.bounds()
        x0, y0, x1, y1 = b if b is not None else (0.0, 0.0, 1.0, 1.0)
        pad = self.point_radius + 1e-6
        x0, y0, x1, y1 = x0 - pad, y0 - pad, x1 + pad, y1 + pad
        w, h = max(x1 - x0, 1e-3), max(y1 - y0, 1e-3)
        if not indexed:
            cell = 2.0 * max(w, h) + 1.0  # one cell holds everything (and a ray's samples stay few)
        else:
            cell = max(float(cell_m), math.sqrt(w * h / MAX_CELLS))
        self.cell = cell
        self.x0, self.y0 = x0 - cell, y0 - cell  # a margin of one cell all round
        self.nx = int(math.ceil(w / cell)) + 2
        self.ny = int(math.ceil(h / cell)) + 2
        self.ncells = self.nx * self.ny
        self.indexed = indexed

    def _cell_range(self, lo: Array, hi: Array, origin: float, n: int) -> tuple[Index, Index]:
        a = np.clip(np.floor((lo - origin) / self.cell), 0, n - 1).astype(np.int64)
        b = np.clip(np.floor((hi - origin) / self.cell), 0, n - 1).astype(np.int64)
        return a, b

    def _file(self, x: Array, y: Array, half: float, items: Index, n_items: int) -> tuple[Index, Index]:
        """Compressed rows filing item[i] under every cell that the square of half-width `half`
        around (x[i], y[i]) overlaps."""
        lx, hx = self._cell_range(x - half, x + half, self.x0, self.nx)
        ly, hy = self._cell_range(y - half, y + half, self.y0, self.ny)
        wx, wy = hx - lx + 1, hy - ly + 1
        cnt = wx * wy
        local = ragged_arange(np.zeros(len(cnt), np.int64), cnt)
        rep = np.repeat(np.arange(len(cnt)), cnt)
        cell = (ly[rep] + local // wx[rep]) * self.nx + lx[rep] + local % wx[rep]
        key = np.unique(cell * max(n_items, 1) + items[rep])
        cells, its = key // max(n_items, 1), key % max(n_items, 1)
        start = np.searchsorted(cells, np.arange(self.ncells + 1)).astype(np.int64)
        return start, its.astype(np.int64)

    def _file_segments(self) -> tuple[Index, Index]:
        s = self.segments
        n = len(s)
        if n == 0:
            return np.zeros(self.ncells + 1, np.int64), np.zeros(0, np.int64)
        step = self.cell / 2.0
        length = np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])
        k = np.ceil(length / step).astype(np.int64) + 1  # samples per segment, at most `step` apart
        seg = np.repeat(np.arange(n, dtype=np.int64), k)
        j = ragged_arange(np.zeros(n, np.int64), k)
        u = j / np.maximum(k[seg] - 1, 1)
        x = s[seg, 0] + u * (s[seg, 2] - s[seg, 0])
        y = s[seg, 1] + u * (s[seg, 3] - s[seg, 1])
        # a hit lies within step/2 of a segment sample and within step/2 of a ray sample
        return self._file(x, y, step, seg, n)

    def _file_points(self) -> tuple[Index, Index]:
        p = self.points
        if len(p) == 0:
            return np.zeros(self.ncells + 1, np.int64), np.zeros(0, np.int64)
        half = self.point_radius + self.cell / 4.0  # the disc, plus half a ray sample step
        return self._file(p[:, 0], p[:, 1], half, np.arange(len(p), dtype=np.int64), len(p))

    def _clear_cells(self, most: int = 16) -> npt.NDArray[np.int16]:
        """For each cell, how many cells away (Chebyshev) the nearest cell with anything filed in it
        is, up to `most`: every item lies inside the cells it is filed under."""
        occupied = ((self._seg_count + self._pt_count) > 0).reshape(self.ny, self.nx)
        out = np.full(occupied.shape, most, dtype=np.int16)
        reached = occupied.copy()
        out[reached] = 0
        for k in range(1, most):
            grown = reached.copy()
            grown[1:] |= reached[:-1]
            grown[:-1] |= reached[1:]
            wide = grown.copy()
            wide[:, 1:] |= grown[:, :-1]
            wide[:, :-1] |= grown[:, 1:]
            out[wide & ~reached] = k
            reached = wide
            if reached.all():
                break
        return out.ravel()

    def free_radius(self, x: float, y: float) -> float:
        """A distance (m) from (x, y) within which there is surely nothing (0 when there may be):
        from the cell counts alone, so a robot far from everything is let go at once."""
        ix = int(math.floor((x - self.x0) / self.cell))
        iy = int(math.floor((y - self.y0) / self.cell))
        if not (0 <= ix < self.nx and 0 <= iy < self.ny):
            return 0.0  # outside the grid: everything is inside it, but say nothing clever here
        return max(int(self._clear[iy * self.nx + ix]) - 1, 0) * self.cell

    # ------------------------------------------------------------------------------- queries

    def query(self, xmin: float, ymin: float, xmax: float, ymax: float) -> tuple[Index, Index]:
        """Segment and point numbers that may lie in the rectangle (every one that does, each once)."""
        segs, pts = self.near(xmin, ymin, xmax, ymax)
        return np.unique(segs), np.unique(pts)

    def near(self, xmin: float, ymin: float, xmax: float, ymax: float) -> tuple[Index, Index]:
        """Like `query`, but an item filed under several of the cells may come more than once (faster)."""
        c = self.cell
        lx = min(max(int(math.floor((xmin - self.x0) / c)), 0), self.nx - 1)
        hx = min(max(int(math.floor((xmax - self.x0) / c)), 0), self.nx - 1)
        ly = min(max(int(math.floor((ymin - self.y0) / c)), 0), self.ny - 1)
        hy = min(max(int(math.floor((ymax - self.y0) / c)), 0), self.ny - 1)
        ss, si, ps, pi = self._seg_start, self._seg_items, self._pt_start, self._pt_items
        if (hx - lx + 1) * (hy - ly + 1) <= 64:  # a few cells: slices are cheaper than index arithmetic
            rows = [(iy * self.nx + lx, iy * self.nx + hx + 1) for iy in range(ly, hy + 1)]
            segs = [si[ss[a] : ss[b]] for a, b in rows]
            pts = [pi[ps[a] : ps[b]] for a, b in rows]
            return np.concatenate(segs), np.concatenate(pts)
        ix = np.arange(lx, hx + 1)
        iy = np.arange(ly, hy + 1)
        cells = (iy[:, None] * self.nx + ix[None, :]).ravel()
        return self._gather(ss, si, cells), self._gather(ps, pi, cells)

    @staticmethod
    def _gather(start: Index, items: Index, cells: Index) -> Index:
        s = start[cells]
        return items[ragged_arange(s, start[cells + 1] - s)]

    def raycast(
        self, ox: Array, oy: Array, dx: Array, dy: Array, max_range: float, detail: bool = False
    ) -> RayHits:
        """First hit of each ray (origin o, unit direction d) within max_range (m).

        Without `detail`, `kind` and `normal` are left empty (the faster call the single-ray sonar uses)."""
        rays = np.column_stack([np.asarray(a, dtype=np.float64).ravel() for a in (ox, oy, dx, dy)])
        return self.cast(rays, max_range, detail)

    def cast(self, rays: Array, max_range: float, detail: bool = False) -> RayHits:
        """`raycast` of rays given as rows (ox, oy, dx, dy), an (R, 4) array."""
        cast_single = None if detail else (self._fast if self._fast_ready else self._compiled_cast())
        if cast_single is not None:
            best = cast_single(np.ascontiguousarray(rays, dtype=np.float64), float(max_range), self.cell,
                              self.x0, self.y0, self.nx, self.ny, self._seg_start, self._seg_ae_filed,
                              self._pt_start, self._pt_filed, self.point_radius)
            return RayHits(best, _NO_KIND, _NO_NORMAL)
        nr = len(rays)
        c = self.cell
        step = c / 2.0
        k = int(math.ceil(max_range / step)) + 1
        # sample positions in cells, x and y together: (2, rays, samples). Truncation, not floor: a
        # sample less than a cell left of (or below) the grid lands in its first column (row), a cell
        # more looked at, never one fewer; one farther out stays outside
        t = self._half_steps[:k] if k <= len(self._half_steps) else np.arange(k) * 0.5
        o = (rays[:, 0:2].T - self._origin) / c
        ij = (o[:, :, None] + rays[:, 2:4].T[:, :, None] * t).astype(np.int64)
        ix, iy = ij[0], ij[1]
        cell = iy * self.nx + ix
        # a negative index is a huge unsigned one: one comparison a side keeps the grid's cells
        ok = (ix.view(np.uint64) < self.nx) & (iy.view(np.uint64) < self.ny)
        ok[:, 1:] &= cell[:, 1:] != cell[:, :-1]  # a cell sampled twice in a row is looked at once
        flat = np.flatnonzero(ok)  # ray by ray, each ray's samples in order
        pcell = cell.ravel()[flat]
        pray = flat // k

        best = np.full(nr, float(max_range))
        s0 = self._seg_start[pcell]
        cnt = self._seg_count[pcell]
        sray = np.repeat(pray, cnt)
        filed = ragged_arange(s0, cnt)
        sitem = self._seg_items[filed] if detail else filed
        # take: row indexing by an array is much slower; the rows filed cell by cell save a take
        sd = _ray_seg(np.take(rays, sray, axis=0), np.take(self._seg_ae_filed, filed, axis=0))
        np.minimum.at(best, sray, sd)

        keep = (flat - pray * k) * step <= best[pray] + step / 2.0  # a cell first sampled beyond the
        kcell = pcell[keep]  # nearest wall cannot hold a nearer point
        pcnt = self._pt_count[kcell]
        qray = np.repeat(pray[keep], pcnt)
        filed = ragged_arange(self._pt_start[kcell], pcnt)
        qitem = self._pt_items[filed] if detail else filed
        qd = _ray_disc(np.take(rays, qray, axis=0), np.take(self._pt_filed, filed, axis=0), self.point_radius)
        seg_best = best.copy() if detail else best
        np.minimum.at(best, qray, qd)
        if not detail:
            return RayHits(best, _NO_KIND, _NO_NORMAL)
        return self._detail(rays, best, seg_best, sray, sitem, sd, qray, qitem, qd, max_range)

    def _detail(
        self,
        rays: Array,
        best: Array,
        seg_best: Array,
        sray: Index,
        sitem: Index,
        sd: Array,
        qray: Index,
        qitem: Index,
        qd: Array,
        max_range: float,
    ) -> RayHits:
        nr = len(rays)
        ox, oy, dx, dy = rays[:, 0], rays[:, 1], rays[:, 2], rays[:, 3]
        kind = np.full(nr, -1, np.int8)
        normal = np.zeros((nr, 2))
        hit_seg = np.isfinite(sd) & (sd <= seg_best[sray]) & (sd < max_range)
        idx = np.flatnonzero(hit_seg)
        rr, pos = np.unique(sray[idx], return_index=True)
        if len(rr):
            it = sitem[idx[pos]]
            kind[rr] = self.kinds[it]
            e = self.segments[it]
            n = np.column_stack((-(e[:, 3] - e[:, 1]), e[:, 2] - e[:, 0]))
            n /= np.maximum(np.hypot(n[:, 0], n[:, 1]), 1e-12)[:, None]
            flip = (n[:, 0] * dx[rr] + n[:, 1] * dy[rr]) > 0  # face the ray
            n[flip] *= -1.0
            normal[rr] = n
        hit_pt = np.isfinite(qd) & (qd <= best[qray]) & (qd < seg_best[qray]) & (qd < max_range)
        idx = np.flatnonzero(hit_pt)
        rr, pos = np.unique(qray[idx], return_index=True)
        if len(rr):
            it = qitem[idx[pos]]
            hx = ox[rr] + dx[rr] * best[rr] - self.points[it, 0]
            hy = oy[rr] + dy[rr] * best[rr] - self.points[it, 1]
            nn = np.maximum(np.hypot(hx, hy), 1e-12)
            kind[rr] = KIND_POINT
            normal[rr] = np.column_stack((hx / nn, hy / nn))
        return RayHits(best, kind, normal)

    @property
    def filed(self) -> int:
        """How many (cell, item) entries the index holds: its size."""
        return int(len(self._seg_items) + len(self._pt_items))

    def __repr__(self) -> str:
        return (
            f"World({self.map.source!r}: {len(self.segments)} segments, {len(self.points)} points, "
            f"{self.nx}x{self.ny} cells of {self.cell:.2f} m)"
        )
