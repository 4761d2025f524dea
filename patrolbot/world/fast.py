"""Compiled inner loops for the world (numba), used when the `fast` extra is installed.

Why: a sonar ring is 16 rays, and in a building each ray meets a few dozen walls and scanned points
near it. In numpy that is some eighty array operations of a few hundred elements, a fixed cost of
about 0.2-0.5 ms a SIP whatever the rays meet, and an emulator of a large fleet spends half its CPU
there. The same walk compiled visits one ray's cells in order and stops at the first cell beyond
the nearest hit: a few microseconds a ray, without holding the interpreter lock (the robots of one
emulator process cast at once on several cores).

The answers are the numpy code's, bit for bit: the same cells sampled (every half cell along the
ray, the grid's filing guarantees the cell of the sample nearest any hit holds the item), the same
arithmetic per item in the same order, and the same minimum (tests/test_world_fast.py compares
them on every bundled map and a generated building). Without numba, or with PATROLBOT_NUMBA=0 in
the environment, everything runs in numpy (`available()` is False, `why_not()` says why).

Compiled code is cached beside this file (numba's cache, or its user-wide cache where the package
is read-only), so only the first process on a machine pays the compilation (a second or two).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from .geometry import Array

cast_single: Callable[..., Array] | None = None
WHY_NOT = ""  # why the compiled path is off ("" when it is on)


def _compile(njit: Any) -> Callable[..., Array]:
    @njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
    def cast(rays: Array, max_range: float, cell: float, x0: float, y0: float, nx: int, ny: int,
             seg_start: Any, seg_ae: Array, pt_start: Any, pt_xy: Array, radius: float) -> Array:
        """First hit of each ray (rows ox, oy, dx, dy) within max_range: `World.cast` without detail."""
        nr = rays.shape[0]
        step = cell / 2.0
        k = int(math.ceil(max_range / step)) + 1
        out = np.empty(nr)
        rr = radius * radius
        for i in range(nr):
            ox, oy, dx, dy = rays[i, 0], rays[i, 1], rays[i, 2], rays[i, 3]
            gx0, gy0 = (ox - x0) / cell, (oy - y0) / cell
            best = max_range
            prev = -1
            for j in range(k):
                if j * step > best + step / 2.0:
                    break  # no nearer hit is filed under a cell sampled this far out
                t = j * 0.5
                ix, iy = int(gx0 + dx * t), int(gy0 + dy * t)  # truncation, as the numpy code
                c = iy * nx + ix
                if c == prev:  # a cell sampled twice in a row is looked at once
                    continue
                prev = c
                if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                    continue
                for q in range(seg_start[c], seg_start[c + 1]):
                    fx, fy = seg_ae[q, 0] - ox, seg_ae[q, 1] - oy
                    ex, ey = seg_ae[q, 2], seg_ae[q, 3]
                    den = dx * ey - dy * ex
                    sg = 1.0 if den > 0 else (-1.0 if den < 0 else 0.0)
                    tn = (fx * ey - fy * ex) * sg
                    un = (fx * dy - fy * dx) * sg
                    aden = abs(den)
                    if tn >= 0.0 and un >= 0.0 and un <= aden and aden > 1e-12:
                        d = tn / aden
                        if d < best:
                            best = d
                for q in range(pt_start[c], pt_start[c + 1]):
                    gx, gy = pt_xy[q, 0] - ox, pt_xy[q, 1] - oy
                    along = gx * dx + gy * dy
                    perp = gx * dy - gy * dx
                    h2 = rr - perp * perp
                    if h2 >= 0.0:
                        sq = math.sqrt(h2)
                        if along + sq >= 0.0:
                            d = max(along - sq, 0.0)
                            if d < best:
                                best = d
            out[i] = best
        return out

    return cast  # type: ignore[no-any-return]


_loaded = False


def single_ray_cast() -> Callable[..., Array] | None:
    """The compiled single-ray cast, or None (see `why_not`). numba is imported on the first call,
    not with the package: a command that never builds a world does not pay for it."""
    global cast_single, WHY_NOT, _loaded
    if _loaded:
        return cast_single
    _loaded = True
    if os.environ.get("PATROLBOT_NUMBA", "").strip() == "0":
        WHY_NOT = "PATROLBOT_NUMBA=0"
        return None
    try:
        from numba import njit
    except ImportError:
        WHY_NOT = "numba is not installed (pip install 'patrolbot[fast]')"
        return None
    except Exception as exc:  # noqa: BLE001 - a broken numba install: numpy still works
        WHY_NOT = f"numba failed to load: {exc}"
        return None
    cast_single = _compile(njit)
    return cast_single


def available() -> bool:
    """Whether worlds cast compiled (numba importable and not switched off)."""
    return single_ray_cast() is not None


def why_not() -> str:
    """Why worlds cast in numpy ('' when they cast compiled)."""
    single_ray_cast()
    return WHY_NOT


__all__ = ["available", "single_ray_cast", "why_not"]
