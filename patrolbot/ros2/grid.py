"""The map as a ROS occupancy grid: walls, boxes and scan points rasterised (numpy, no loop per cell).

`rasterise(lines, boxes, points, resolution_m, bounds)` gives the cells of a `nav_msgs/OccupancyGrid`:
row-major from the origin cell, 100 where a wall, a box or a scan point is, 0 elsewhere (a line map
says where the obstacles are, not where nobody has looked, so the rest is free, as the emulator
treats it). The cell is the map's scan resolution; the origin is the corner of the map's bounds
less one and a half cells, so that walls on the edge lie inside and scan points (at multiples of
the resolution) in the middle of their cells. A map too large for MAX_CELLS gets cells of
twice (four times, ...) the resolution.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

MAX_CELLS = 4_000_000  # 2000 x 2000 cells: 4 MB a message
OCCUPIED, FREE = 100, 0


@dataclass(frozen=True, eq=False)
class Grid:
    """Cells (height, width) int8, the cell size (m) and the origin cell's corner (m, in the map)."""

    cells: npt.NDArray[np.int8]
    resolution_m: float
    origin: tuple[float, float]

    @property
    def width(self) -> int:
        return int(self.cells.shape[1])

    @property
    def height(self) -> int:
        return int(self.cells.shape[0])

    def cell(self, x: float, y: float) -> int:
        """The value of the cell holding map point (x, y) (tests, tools)."""
        i = int(math.floor((y - self.origin[1]) / self.resolution_m))
        j = int(math.floor((x - self.origin[0]) / self.resolution_m))
        return int(self.cells[i, j])


def rasterise(lines: npt.ArrayLike, boxes: Sequence[npt.ArrayLike], points: npt.ArrayLike,
              resolution_m: float, bounds: tuple[float, float, float, float]) -> Grid:
    """The grid of a map: `lines` (N, 4) segments, `boxes` as (4, 2) corners each, `points` (M, 2),
    all in metres; `bounds` (xmin, ymin, xmax, ymax) of all of them."""
    res = float(resolution_m) if resolution_m > 0 else 0.05
    xmin, ymin, xmax, ymax = bounds
    while True:
        w = int(math.ceil((xmax - xmin) / res)) + 3
        h = int(math.ceil((ymax - ymin) / res)) + 3
        if w * h <= MAX_CELLS:
            break
        res *= 2.0
    # half a cell more: points at multiples of the resolution (a scan's) fall in the middle of a cell
    ox, oy = xmin - 1.5 * res, ymin - 1.5 * res
    cells = np.zeros((h, w), dtype=np.int8)

    def mark(x: npt.NDArray[np.float64], y: npt.NDArray[np.float64]) -> None:
        j = np.floor((x - ox) / res).astype(np.int64)
        i = np.floor((y - oy) / res).astype(np.int64)
        ok = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        cells[i[ok], j[ok]] = OCCUPIED

    segs = [np.asarray(lines, dtype=np.float64).reshape(-1, 4)]
    for corners in boxes:
        c = np.asarray(corners, dtype=np.float64).reshape(4, 2)
        segs.append(np.hstack((c, np.roll(c, -1, axis=0))))
        _fill_polygon(cells, c, ox, oy, res)
    for x1, y1, x2, y2 in np.vstack(segs).tolist():
        # every cell the segment passes through: split it where it crosses a grid line; the middle
        # of each piece lies inside one cell (a sampled line would miss the cells it only clips)
        ts = [np.array([0.0, 1.0])]
        for a, b, o in ((x1, x2, ox), (y1, y2, oy)):
            if b != a:
                k = np.arange(math.ceil((min(a, b) - o) / res), math.floor((max(a, b) - o) / res) + 1)
                ts.append((o + k * res - a) / (b - a))
        t = np.unique(np.clip(np.concatenate(ts), 0.0, 1.0))
        t = np.concatenate((t, 0.5 * (t[:-1] + t[1:])))
        mark(x1 + t * (x2 - x1), y1 + t * (y2 - y1))
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts):
        mark(pts[:, 0], pts[:, 1])
    return Grid(cells, res, (ox, oy))


def _fill_polygon(cells: npt.NDArray[np.int8], poly: npt.NDArray[np.float64], ox: float, oy: float,
                  res: float) -> None:
    """Mark the cells whose centre lies inside the convex polygon `poly` (a box)."""
    h, w = cells.shape
    j0 = max(int(math.floor((poly[:, 0].min() - ox) / res)), 0)
    j1 = min(int(math.floor((poly[:, 0].max() - ox) / res)), w - 1)
    i0 = max(int(math.floor((poly[:, 1].min() - oy) / res)), 0)
    i1 = min(int(math.floor((poly[:, 1].max() - oy) / res)), h - 1)
    if j1 < j0 or i1 < i0:
        return
    jj, ii = np.meshgrid(np.arange(j0, j1 + 1), np.arange(i0, i1 + 1))
    x, y = ox + (jj + 0.5) * res, oy + (ii + 0.5) * res
    nxt = np.roll(poly, -1, axis=0)
    sign = 1.0 if float(np.sum(poly[:, 0] * nxt[:, 1] - nxt[:, 0] * poly[:, 1])) >= 0 else -1.0  # winding
    inside = np.ones(x.shape, dtype=bool)
    for (ax, ay), (bx, by) in zip(poly, nxt):
        inside &= sign * ((bx - ax) * (y - ay) - (by - ay) * (x - ax)) >= 0
    cells[ii[inside], jj[inside]] = OCCUPIED


__all__ = ["MAX_CELLS", "Grid", "rasterise"]
